"""The 2-D example of Fig. 4.7: data, critic signal, rollouts, the figure, and the thesis's finding."""
import logging

import numpy as np
import pytest

from pbdpomdp.studies import toy2d
from pbdpomdp.studies.common.figures.toy2d import save_figure
from pbdpomdp.studies.toy2d import GOAL, START, Toy2DConfig, run

SMALL = Toy2DConfig(seed=1, n_rollouts=6, n_components=12, max_steps=250)


@pytest.fixture(scope="module")
def small():
    logging.getLogger("pbdpomdp").setLevel(logging.ERROR)
    yield run(SMALL)
    logging.getLogger("pbdpomdp").setLevel(logging.NOTSET)


def test_demonstrations_start_and_end_where_they_should():
    paths, teachers = toy2d.demonstrations(Toy2DConfig(), np.random.default_rng(0))
    assert teachers == [1] * 5 + [2] * 5
    for path in paths:
        np.testing.assert_allclose(path[0], START)
        np.testing.assert_allclose(path[-1], GOAL)
        steps = np.linalg.norm(np.diff(path[:-1], axis=0), axis=1)
        np.testing.assert_allclose(steps, 0.01, rtol=0.02)
        assert not toy2d._collides(path)
    # teacher 1 goes over the upper obstacle; teacher 2 loops below the axis first
    assert all(p[:, 1].max() > 0.8 for p in paths[:5])
    assert all(p[: len(p) // 3, 1].min() < 0.35 for p in paths[5:])


def test_results_are_complete_and_consistent(small):
    assert len(small.demos) == 10 and small.gmm.n_components_ == small.qem.n_components_ == 12
    n_samples = sum(len(d) - 1 for d in small.demos)
    assert small.weights.shape == (n_samples,)
    assert small.weights.min() == 0.0 and small.weights.max() == 1.0
    assert small.critic.converged_
    for name in ("gmm", "qem"):
        assert len(small.paths[name]) == 6
        assert small.lengths[name].shape == (6,)
        for path, length in zip(small.paths[name], small.lengths[name]):
            assert length == pytest.approx(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
            assert length >= np.linalg.norm(GOAL - START) - 0.1
    assert 0.0 <= small.p_value <= 1.0
    summary = small.summary()
    assert summary["gmm"]["median_length"] == pytest.approx(np.median(small.lengths["gmm"]))


def test_run_is_seeded(small):
    again = run(SMALL)
    for name in ("gmm", "qem"):
        np.testing.assert_array_equal(again.lengths[name], small.lengths[name])
    np.testing.assert_array_equal(again.weights, small.weights)


def test_td_weights_favour_the_corridor_pass_at_the_start(small):
    """Near the start, samples heading along the axis (teacher 2's second pass) outweigh the rest."""
    X, _ = toy2d._samples(list(small.demos))
    near = np.linalg.norm(X[:, :2] - START, axis=1) < 0.08
    heading = np.degrees(np.arctan2(X[:, 3], X[:, 2]))
    along = near & (np.abs(heading) < 15)
    away = near & (np.abs(heading) > 30)
    assert along.sum() >= 10 and away.sum() >= 10
    assert small.weights[along].mean() > small.weights[away].mean() + 0.05


def test_value_is_higher_in_the_corridor_than_on_the_detour(small):
    corridor, detour = small.critic.predict(np.array([[0.5, 0.5], [0.5, 0.85]]))
    assert corridor > detour
    assert small.critic.predict(GOAL[None] - [0.02, 0.0])[0] > corridor


def test_default_study_shows_the_chapter_finding():
    """Fig. 4.7 with the default configuration: Q-EM rollouts are shorter and straighter than GMM's."""
    results = run(Toy2DConfig())
    assert results.median_length["qem"] < results.median_length["gmm"]
    assert np.median(results.deviations["qem"]) < np.median(results.deviations["gmm"])
    assert results.p_value < 0.05
    assert results.reached["qem"].sum() >= results.reached["gmm"].sum() - 1


def test_save_figure(small, tmp_path):
    path = save_figure(small, tmp_path / "toy2d.png")
    assert path.exists() and path.stat().st_size > 20_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(step=0.0), "step"),
        (dict(n_rollouts=0), "n_rollouts"),
        (dict(gamma=1.0), "gamma"),
        (dict(n_components=0), "n_components"),
        (dict(bic_candidates=()), "bic_candidates"),
        (dict(start_noise=-1.0), "start_noise"),
    ],
)
def test_config_validation(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Toy2DConfig(**kwargs)


def test_run_refuses_other_configs():
    with pytest.raises(ValueError, match="Toy2DConfig"):
        run({"seed": 0})


def test_study_contract_writes_a_report(small, tmp_path):
    assert toy2d.Config is Toy2DConfig
    assert Toy2DConfig.quick().n_rollouts < Toy2DConfig().n_rollouts
    assert Toy2DConfig().scaled(0.2).n_rollouts == 5
    files = small.save(tmp_path / "out")
    names = sorted(p.name for p in files)
    assert names == ["report.md", "summary.json", "toy2d.png"]
    report = (tmp_path / "out" / "report.md").read_text()
    assert "Q-EM rollouts are shorter than GMM rollouts" in report and "toy2d.png" in report
    verdicts = [f.verdict for f in small.findings()]
    assert all(v in ("reproduced", "partly", "not reproduced") for v in verdicts)
