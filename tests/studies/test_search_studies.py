"""Search-phase studies: one rollout, a small exp1 end to end (locally, resumed, on a LocalCluster),
the report, and bad input. Policies are injected (Greedy/Spiral stand in for the learned ones) so the
machinery is tested without simulating the teachers."""
import dataclasses
import json

import numpy as np
import pytest

from pbdpomdp.cli import main
from pbdpomdp.envs.search import SearchConfig, SearchEnv
from pbdpomdp.estimation import PointMassFilter
from pbdpomdp.policy import registry as policy_registry
from pbdpomdp.studies import exp1, exp2, exp3, generalisation
from pbdpomdp.studies.common.runner import Runner
from pbdpomdp.studies.common.search import (Condition, RolloutSettings, search_grid, search_rollout, search_workspace,
                                     start)
from pbdpomdp.world import Box, World

SHORT = RolloutSettings(max_steps=1500, min_speed=0.05, max_speed=0.1)
STAND_INS = {"GMM": policy_registry.make("spiral"), "Q-EM": policy_registry.make("greedy")}


def small_config(**changes):
    return dataclasses.replace(exp1.Config(), runs=2, trials_per_socket=1, settings=SHORT, **changes)


def test_greedy_rollout_reaches_the_socket_from_the_center():
    result = search_rollout({"policy": policy_registry.make("greedy"), "condition": Condition("Center", start(0.0)),
                             "settings": SHORT}, np.random.default_rng(0))
    assert result["success"] and 0.43 < result["distance"] < 0.9
    assert result["first_contact"] is not None and abs(result["first_contact"][0]) < 0.02
    path = np.array(result["path"])
    assert path.shape[1] == 3 and np.linalg.norm(np.diff(path, axis=0), axis=1).sum() <= result["distance"] + 1e-9


def test_the_search_grid_is_the_workspace_and_stops_at_the_walls_back_face():
    grid = search_grid(0.01)
    assert grid.shape == (57, 90, 50) and grid.lower[0] == pytest.approx(-0.02)  # the wall is 2 cm thick
    assert search_grid(0.02).upper[0] >= 0.55 and search_grid(0.005).shape == (114, 180, 100)
    lower, upper = search_workspace(grid)
    assert np.all(np.array(lower) > grid.lower) and np.all(np.array(upper) < grid.upper)
    # A plug pressed onto the wall and pushed on along it past its left edge and over its top stays in
    # the grid's box: pressed behind the wall's plane by less than the wall's thickness, never behind it.
    env = SearchEnv(SearchConfig(start=(0.05, 0.3, 0.1), workspace=(lower, upper), max_steps=2000), seed=0)
    step, path = env.reset(), []
    while not step.last():
        step = env.step(np.array([-0.05, 0.1, 0.05]))
        path.append(step.observation["true_position"])
    path = np.array(path)
    assert path[:, 0].min() < -0.01 and path[:, 1].max() > 0.44 and path[:, 2].max() > 0.24
    assert np.all(path >= np.array(lower) - 1e-9) and np.all(path <= np.array(upper) + 1e-9)


def test_exp1_end_to_end_resumes_and_writes_its_report(tmp_path):
    config = small_config()
    results = exp1.run(config, Runner(workers=2, store=tmp_path / "rollouts"), learned=STAND_INS)
    assert set(results.grouped) == {"Center", "Left", "Right"}
    assert all(len(v) == 2 for g in results.grouped.values() for v in g.values())
    claims = [f.claim for f in results.findings]
    assert "Center: Q-EM travels less than GMM" in claims
    assert all(f.verdict in ("reproduced", "not reproduced", "partly") for f in results.findings)
    files = results.save(tmp_path / "out")
    report = (tmp_path / "out" / "report.md").read_text()
    assert "Q-EM travels less than GMM" in report and "exp1_distance.png" in report
    data = json.loads((tmp_path / "out" / "results.json").read_text())
    assert data["config"]["runs"] == 2 and len(data["distances"]) == 12
    assert all(f.exists() and f.stat().st_size > 0 for f in files)
    # Figures drawn in two worker processes are the same files.
    parallel = results.save(tmp_path / "parallel", n_jobs=2)
    pngs = [f for f in files if f.suffix == ".png"]
    assert len(pngs) >= 3 and [f.name for f in parallel] == [f.name for f in files]
    assert all(f.read_bytes() == g.read_bytes() for f, g in zip(files, parallel) if f.suffix == ".png")
    with pytest.raises(ValueError, match="n_jobs"):
        results.save(tmp_path / "bad", n_jobs=0)
    # A second run on the same store reads every rollout back: the same results.
    again = exp1.run(config, Runner(workers=1, store=tmp_path / "rollouts"), learned=STAND_INS)
    assert again.table() == results.table()


def test_a_small_study_on_a_dask_local_cluster_matches_the_local_run():
    from distributed import LocalCluster

    config = dataclasses.replace(small_config(), runs=1)
    local = exp2.run(config, Runner(workers=1), learned=STAND_INS)
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        remote = exp2.run(config, Runner(scheduler=cluster.scheduler_address), learned=STAND_INS)
    assert remote.table() == local.table()


def test_conditions_of_the_studies():
    names = [c.name for c in generalisation.conditions()]
    assert names == ["Center", "Left", "Right", "Fixed"]
    assert all(c.socket_position == generalisation.SOCKET_POSITION for c in generalisation.conditions())
    case1, case2 = exp2.conditions()
    assert case1.believed[1] > case1.start[1] and case2.believed[1] < case2.start[1]
    grid = search_grid()
    for condition in (case1, case2, generalisation.conditions()[-1]):
        # The believed start is the most likely state, and the truth lies in the prior's support.
        assert condition.prior.contains(np.array(condition.start))
        pmf = PointMassFilter(World.default("A"), grid, mode="centroid")
        pmf.reset(condition.prior_on(grid))
        assert np.allclose(pmf.belief().map_position, condition.believed, atol=0.006)
        # The sticky mode is drawn among the cells within 0.8 of the bump's peak: within its 1 cm width.
        sticky = PointMassFilter(World.default("A"), grid)
        sticky.reset(condition.prior_on(grid), np.random.default_rng(0))
        assert np.linalg.norm(sticky.belief().map_position - condition.believed) <= 0.0105 + grid.resolution
    assert isinstance(exp1.conditions()[0].prior_on(grid), Box)
    with pytest.raises(ValueError, match="believed start"):
        Condition("bad", start(0.0), believed=(0.2, 0.0, 0.1))
    starts = exp3.grid_starts(150)
    assert starts.shape == (150, 3) and len(np.unique(starts, axis=0)) == 150
    assert len(exp3.grid_starts(20)) == 20


def test_config_validation_and_scaling():
    with pytest.raises(ValueError, match="runs"):
        exp1.Config(runs=0)
    with pytest.raises(ValueError, match="max_steps"):
        RolloutSettings(max_steps=-1)
    with pytest.raises(ValueError, match="em_samples"):
        exp1.Config(em_samples=10)
    assert exp1.Config.quick().em_samples < exp1.Config().em_samples
    assert exp1.Config().scaled(0.2).runs == 5 and exp1.Config().scaled(0.001).runs == 1


def test_study_cli_bad_input(capsys, tmp_path):
    with pytest.raises(SystemExit):
        main(["study", "nonsense"])
    assert main(["study", "exp1", "--runs", "-1", "--out", str(tmp_path)]) == 2
    assert "--runs must be positive" in capsys.readouterr().err
    assert main(["study", "exp1", "--quick", "--scheduler", "localhost:1", "--out", str(tmp_path)]) == 2


def test_study_all_quick_writes_one_report_with_every_finding(tmp_path, monkeypatch):
    from pbdpomdp.studies import registry

    # Two small studies stand for "all" (the full list is exercised by each study's own tests).
    monkeypatch.setattr(registry, "STUDIES", (registry.get("toy2d"), registry.get("teachers")))
    assert main(["study", "all", "--quick", "--seed", "3", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "report.md").read_text()
    assert "[toy2d](toy2d/report.md)" in report and "[teachers](teachers/report.md)" in report
    assert "finding(s)" in report
    # --seed reaches every study of `all`: their configs, results and reports say seed 3.
    for name in ("toy2d", "teachers"):
        assert "- seed: 3" in (tmp_path / name / "report.md").read_text()
    assert json.loads((tmp_path / "teachers" / "results.json").read_text())["config"]["seed"] == 3


def test_seed_replaces_every_studys_root_seed_and_is_checked(capsys, tmp_path):
    from pbdpomdp.studies import registry

    for name in registry.names():
        study = registry.get(name)
        assert study.config(seed=7).seed == 7 and study.config(quick=True, seed=7) == dataclasses.replace(
            study.quick_config(), seed=7)
        assert study.config().seed == study.config_class().seed
    with pytest.raises(ValueError, match="--seed"):
        registry.get("exp1").config(seed=-1)
    assert main(["study", "exp1", "--quick", "--seed", "-2", "--out", str(tmp_path)]) == 2
    assert "--seed must be a non-negative integer" in capsys.readouterr().err


def test_a_results_folder_of_other_conditions_is_refused_not_resumed(tmp_path):
    from pbdpomdp.studies.common.runner import StoreMismatch
    from pbdpomdp.studies.common.search import run_conditions

    policies = {"Greedy": policy_registry.make("greedy")}
    short = RolloutSettings(max_steps=50)
    store = tmp_path / "rollouts"
    case = Condition("Case 1", start(0.0), believed=start(0.35))
    first = run_conditions("exp2", [case], policies, 1, short, 0, Runner(store=store), {"runs": 1})
    again = run_conditions("exp2", [case], policies, 1, short, 0, Runner(store=store), {"runs": 1})
    assert again == first  # the same conditions resume
    moved = dataclasses.replace(case, believed=start(-0.35))
    with pytest.raises(StoreMismatch, match="another study or config"):
        run_conditions("exp2", [moved], policies, 1, short, 0, Runner(store=store), {"runs": 1})


def test_the_data_study_learns_each_worst_teachers_policies_as_learned_policies_does():
    """The data study learns its five policies in one pool of workers: the worst teachers' GMM and
    Q-EM must be those of ``learned_policies(teachers=(t,))``, whatever the number of workers."""
    from joblib import Parallel, delayed

    from pbdpomdp.studies import data
    from pbdpomdp.studies.common.search import learned_policies, teacher_demonstrations

    config = dataclasses.replace(data.Config.quick(), trials_per_socket=1)
    teacher = 7
    stand_in = teacher_demonstrations(config.seed, config.trials_per_socket).select(socket="A")
    jobs = dict(data.learning_jobs(config, [teacher], stand_in))
    assert list(jobs) == ["Q-Greedy", f"Q-EM #{teacher}", f"GMM #{teacher}"]
    names = [f"GMM #{teacher}", f"Q-EM #{teacher}"]
    pooled = dict(zip(names, Parallel(n_jobs=2)(delayed(data._learn)(*jobs[n]) for n in names)))
    reference = learned_policies(config.seed, config.trials_per_socket, teachers=(teacher,),
                                 weight_rescaling=config.weight_rescaling, em_samples=config.em_samples)
    for name, method in zip(names, ("GMM", "Q-EM")):
        got, expected = pooled[name].model, reference[method].model
        assert got.n_components_ == expected.n_components_
        for attribute in ("weights_", "means_", "covariances_"):
            np.testing.assert_array_equal(getattr(got, attribute), getattr(expected, attribute))
    assert pooled[names[0]].metadata["teachers"] == [teacher]
