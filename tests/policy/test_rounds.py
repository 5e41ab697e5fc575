"""The warm start of an improvement round's EM: learn_policy(init=) and select_n_components(warm=) start
from the previous mixture's parameters (a round refits from there, not from k-means++)."""
import dataclasses

import numpy as np
import pytest

from pbdpomdp.io.dataset import DemoSet, Demonstration
from pbdpomdp.policy.gmm import GaussianMixture, select_n_components, warm_start
from pbdpomdp.policy.learn import LearnConfig, learn_policy


def synthetic_demos(n: int = 6, steps: int = 120, seed: int = 0, success_every: int = 2) -> DemoSet:
    """``n`` straight-ish approaches from the start region to the socket with beliefs (no simulation):
    the belief's most likely state follows the true path, the entropy falls from 0 to -10 nats."""
    rng = np.random.default_rng(seed)
    demos = []
    for i in range(n):
        start = np.array([0.45, rng.uniform(-0.3, 0.3), rng.uniform(0.05, 0.2)])
        s = np.linspace(0.0, 1.0, steps)[:, None]
        path = (1 - s) * start + s * np.array([0.0, 0.0, 0.0]) + 0.003 * rng.standard_normal((steps, 3))
        time = np.arange(steps) * 0.01
        velocity = np.vstack([np.zeros(3), np.diff(path, axis=0) / 0.01])
        belief = np.column_stack([path + 0.01 * rng.standard_normal((steps, 3)), np.linspace(0.0, -10.0, steps)])
        reached = i % success_every == 0
        demos.append(Demonstration(time=time, velocity=velocity, angular_velocity=np.zeros((steps, 3)),
                                   wrench=np.zeros((steps, 6)), feature=np.zeros(steps, dtype=int), belief=belief,
                                   true_position=path, meta={"teacher": i % 3, "source": "synthetic", "success": reached},
                                   edge_at=steps - 1 if reached else None, connected_at=steps - 1 if reached else None))
    return DemoSet(demos, meta={"source": "synthetic"})


def _mismatch(model: GaussianMixture, reference: GaussianMixture) -> float:
    """Sum over components of the distance from each mean to the nearest reference mean (permutation-free)."""
    d = np.linalg.norm(model.means_[:, None, :] - reference.means_[None, :, :], axis=2)
    return float(d.min(axis=1).sum())


CONFIG = LearnConfig(n_components=4, critic_stride=5, weight_clip_quantile=0.01, covariance_floor=(0.3, 0.005, 0.1))


def test_a_warm_start_with_no_em_iteration_is_the_previous_mixture():
    X = np.random.default_rng(1).standard_normal((400, 3)) + np.repeat(np.eye(3) * 4, [150, 150, 100], axis=0)
    previous = GaussianMixture(3).fit(X, rng=0)
    kept = GaussianMixture(3, max_iter=0, **warm_start(previous)).fit(X)
    assert np.array_equal(kept.means_, previous.means_) and np.array_equal(kept.covariances_, previous.covariances_)
    np.testing.assert_allclose(kept.weights_, previous.weights_, rtol=1e-12)
    # By BIC: the candidate with the previous K starts from it; the others from k-means++.
    chosen = select_n_components(X, (3,), rng=5, warm=previous, max_iter=0).model
    assert np.array_equal(chosen.means_, previous.means_)
    cold = select_n_components(X, (3,), rng=5, max_iter=0).model
    assert not np.array_equal(cold.means_, previous.means_)


def test_a_warm_started_round_changes_the_mixture_less_than_a_cold_start():
    demos = synthetic_demos()
    first = learn_policy(demos, "qem", rng=0, config=CONFIG)
    more = DemoSet.concatenate([demos, synthetic_demos(2, seed=9)])
    # One EM iteration: from the previous mixture it stays near it; from k-means++ it does not.
    one = dataclasses.replace(CONFIG, max_iter=1)
    warm = learn_policy(more, "qem", rng=1, config=one, init=first.policy.model)
    cold = learn_policy(more, "qem", rng=1, config=one)
    assert warm.policy.metadata["em"]["warm_start"] and not cold.policy.metadata["em"]["warm_start"]
    assert _mismatch(warm.policy.model, first.policy.model) < 0.5 * _mismatch(cold.policy.model, first.policy.model)
    # To convergence, the warm start needs far fewer iterations.
    warm = learn_policy(more, "qem", rng=1, config=CONFIG, init=first.policy.model)
    cold = learn_policy(more, "qem", rng=1, config=CONFIG)
    assert 2 * warm.policy.metadata["em"]["n_iter"] < cold.policy.metadata["em"]["n_iter"]


def test_refitting_the_same_data_from_its_own_mixture_barely_moves_it():
    # The covariance floor fits in scaled units: the warm start is scaled there and back exactly.
    demos = synthetic_demos()
    first = learn_policy(demos, "qem", rng=0, config=CONFIG)
    again = learn_policy(demos, "qem", rng=3, config=CONFIG, init=first.policy.model)
    assert again.policy.metadata["em"]["n_iter"] <= 3
    scale = np.array([0.3] * 3 + [0.005] * 3 + [0.1])  # within a fifth of the floor's deviation per column
    np.testing.assert_allclose(again.policy.model.means_ / scale, first.policy.model.means_ / scale, atol=0.2)


def test_a_warm_start_over_other_columns_is_refused():
    demos = synthetic_demos(3)
    other = GaussianMixture(4).fit(np.random.default_rng(0).standard_normal((50, 5)), rng=0)
    with pytest.raises(ValueError, match="warm start has 5 columns"):
        learn_policy(demos, "qem", rng=0, config=CONFIG, init=other)
    # A warm start of another K than the one fitted is not used (K stays the config's).
    three = learn_policy(demos, "qem", rng=0, config=dataclasses.replace(CONFIG, n_components=3)).policy.model
    result = learn_policy(demos, "qem", rng=0, config=CONFIG, init=three)
    assert result.policy.model.n_components_ == 4
