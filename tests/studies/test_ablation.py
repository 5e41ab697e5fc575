"""The ablation study: its cells, its store (one folder per cell, resumable) and its decisive-factor table."""
import json

from pbdpomdp.policy import registry as policy_registry
from pbdpomdp.studies import ablation
from pbdpomdp.studies.common.runner import Runner
from pbdpomdp.studies.common.search import RolloutSettings

STAND_INS = {"GMM": policy_registry.make("spiral"), "Q-EM": policy_registry.make("greedy")}


def test_decisive_factors_count_the_pairs_that_differ_in_one_factor_and_flip():
    verdicts = {("sticky", "ours", "rank"): "reproduced", ("centroid", "ours", "rank"): "not reproduced",
                ("sticky", "authors", "rank"): "reproduced", ("centroid", "authors", "rank"): "partly",
                ("sticky", "ours", "linear"): "not reproduced"}
    # mode flips one pair (sticky/ours/rank vs centroid/ours/rank; "partly" counts as neither);
    # noise none; rescaling one (sticky/ours/rank vs sticky/ours/linear).
    assert ablation.decisive_factors(verdicts) == {"mode": 1, "noise": 0, "rescaling": 1}


def test_every_cell_runs_into_its_own_store_folder_and_a_second_run_reads_them_back(tmp_path):
    config = ablation.Config(runs=1, trials_per_socket=1, settings=RolloutSettings(max_steps=300),
                             modes=("sticky", "centroid"), noises=("ours",), rescalings=("rank",))
    assert ablation.cells(config) == [("sticky", "ours", "rank"), ("centroid", "ours", "rank")]
    store = tmp_path / "rollouts"
    first = ablation.run(config, Runner(workers=1, store=store), learned=STAND_INS)
    for cell in ablation.cells(config):
        folder = store / f"ablation-{'-'.join(cell)}"
        manifest = json.loads((folder / "manifest.json").read_text())
        assert manifest["study"] == f"ablation-{'-'.join(cell)}"
        assert manifest["config"]["settings"]["belief_mode"] == cell[0]
        rollouts = [f for f in folder.iterdir() if f.suffix == ".json" and f.name != "manifest.json"]
        assert len(rollouts) == 12, folder  # 3 conditions × 4 policies × 1 run
    rows = first.extra["ablation"]
    assert rows and all(set(row) == {"finding", "sticky/ours/rank", "centroid/ours/rank", "flipped by"} for row in rows)
    assert sorted(first.grouped) == sorted(f"{'/'.join(c)}: {n}" for c in ablation.cells(config)
                                           for n in ("Center", "Left", "Right"))
    again = ablation.run(config, Runner(workers=1, store=store), learned=STAND_INS)
    assert again.table() == first.table() and again.extra["ablation"] == rows
