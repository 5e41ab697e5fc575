"""DemoSet -> GMM / Q-EM / wrench policies, and the `pbdpomdp learn` command."""
import dataclasses
import logging

import numpy as np
import pytest

from pbdpomdp.cli import main
from pbdpomdp.io.dataset import Demonstration, DemoSet
from pbdpomdp.policy.control import GMMPolicy
from pbdpomdp.policy.wrench import WrenchPolicy
from pbdpomdp.policy.critic import CriticConfig
from pbdpomdp.policy.learn import LearnConfig, learn_policies, learn_policy, learn_wrench_policy, policy_data

DT = 0.05
SOCKET = np.array([0.0, 0.1, -0.05])


def demo(path, teacher, connected, rng, contact_from=None):
    """A demonstration moving along ``path`` (T, 3) in the wall frame, with beliefs = the path."""
    T = len(path)
    time = np.arange(T) * DT
    velocity = np.zeros((T, 3))
    velocity[1:] = np.diff(path, axis=0) / DT
    entropy = np.linspace(-3.0, -11.0, T)[:, None]
    wrench = np.zeros((T, 6))
    feature = np.zeros(T, dtype=np.int64)
    if contact_from is not None:
        wrench[contact_from:, 0] = 3.0 + rng.normal(scale=0.2, size=T - contact_from)
        wrench[contact_from:, 1:3] = rng.normal(scale=0.5, size=(T - contact_from, 2))
        feature[contact_from:] = 1
    angular = np.zeros((T, 3))
    angular[:, 2] = 0.1 * wrench[:, 1] + rng.normal(scale=0.01, size=T)
    return Demonstration(
        time=time, velocity=velocity, angular_velocity=angular, wrench=wrench, feature=feature,
        belief=np.column_stack([path + rng.normal(scale=1e-3, size=path.shape), entropy]),
        meta={"teacher": teacher, "socket": "A", "socket_position": SOCKET.tolist(), "success": connected},
        connected_at=T - 1 if connected else None,
    )


def line(a, b, n):
    s = np.linspace(0.0, 1.0, n)[:, None]
    return a + s * (b - a)


@pytest.fixture(scope="module")
def demos():
    rng = np.random.default_rng(0)
    out = []
    goal = SOCKET + [0.01, 0.0, 0.0]
    for i in range(4):
        start = SOCKET + [0.3, 0.02 * i, 0.02]
        out.append(demo(line(start, goal, 40), 1, True, rng, contact_from=35))  # straight
        via = SOCKET + [0.1, 0.25, 0.15]
        out.append(demo(np.vstack([line(start, via, 40), line(via, goal, 40)[1:]]), 2, True, rng, contact_from=70))
    stuck = SOCKET + [0.3, -0.2, 0.1]
    out.append(demo(np.vstack([line(stuck, stuck + [-0.2, 0, 0], 30), np.tile(stuck + [-0.2, 0, 0], (5, 1))]),
                    3, False, rng))
    return DemoSet(out, {"source": "test"})


@pytest.fixture(autouse=True)
def quiet():
    logging.getLogger("pbdpomdp").setLevel(logging.ERROR)
    yield
    logging.getLogger("pbdpomdp").setLevel(logging.NOTSET)


CONFIG = LearnConfig(n_components=4, critic=CriticConfig(bandwidth=(0.02, 0.02, 0.02, 1.0), gamma=0.95))


def test_policy_data_pairs_each_belief_with_the_next_velocity(demos):
    data = policy_data(demos)
    first = demos[0]
    expected_v = first.velocity[1] / np.linalg.norm(first.velocity[1])
    expected_b = first.belief[0] - np.r_[SOCKET, 0.0]  # socket frame
    np.testing.assert_allclose(data.X[0], np.r_[expected_v, expected_b])
    t = data.transitions
    assert len(t) == sum(len(d) - 1 for d in demos)
    # stationary steps of the failed demonstration are transitions, not policy samples
    assert data.X.shape[0] == len(t) - 5
    np.testing.assert_allclose(np.linalg.norm(data.X[:, :3], axis=1), 1.0)
    # reward 100 and terminal on the step into connection; the failure bootstraps
    assert t.rewards.sum() == 100.0 * 8 and t.terminal.sum() == 8
    assert not t.terminal[t.episode == 8].any()
    np.testing.assert_allclose(data.transitions.next_beliefs[0], demos[0].belief[1] - np.r_[SOCKET, 0.0])
    assert set(data.teacher) == {1, 2, 3}


def test_policy_data_cuts_at_the_connection():
    rng = np.random.default_rng(1)
    path = line(np.array([0.3, 0.0, 0.0]), np.array([0.01, 0.0, 0.0]), 20)
    d = demo(path, 1, True, rng).replace(connected_at=9)
    data = policy_data(DemoSet([d]))
    assert len(data.transitions) == 9 and data.transitions.terminal[-1]


def test_teacher_selection(demos):
    data = policy_data(demos, teachers=[2])
    assert set(data.teacher) == {2}
    with pytest.raises(ValueError, match=r"teacher\(s\) \[7\]"):
        policy_data(demos, teachers=[7])


def test_missing_beliefs_is_a_clear_error(demos):
    bare = DemoSet([demos[0].replace(belief=None)])
    with pytest.raises(ValueError, match="no beliefs"):
        policy_data(bare)


def test_learn_gmm(demos, tmp_path):
    result = learn_policy(demos, "gmm", rng=0, config=CONFIG)
    assert isinstance(result.policy, GMMPolicy) and result.critic is None and result.weights is None
    assert result.policy.model.n_components_ == 4
    assert result.policy.metadata["teachers"] == [1, 2, 3]
    policy = result.policy
    policy.reset(np.random.default_rng(0))
    b = np.r_[0.2, 0.0, 0.02, -5.0]
    d = policy.direction(b, np.zeros(3))
    assert np.linalg.norm(d) == pytest.approx(1.0) and d[0] < 0  # toward the wall
    path = tmp_path / "gmm.npz"
    policy.save(path)
    assert GMMPolicy.load(path).metadata["method"] == "gmm"


def test_learn_qem_weights_and_critic(demos):
    gmm = learn_policy(demos, "gmm", rng=0, config=CONFIG)
    qem = learn_policy(demos, "qem", rng=0, config=CONFIG)
    assert qem.critic.converged_
    assert qem.weights.shape == (qem.data.X.shape[0],)
    assert 0.0 <= qem.weights.min() and qem.weights.max() <= 1.0
    assert qem.policy.metadata["critic"]["sweeps"] == qem.critic.n_sweeps_
    assert not np.allclose(qem.policy.model.means_, gmm.policy.model.means_)
    # the critic values the short, straight demonstrations above the detours at the start
    starts = qem.data.transitions.beliefs[np.r_[0, np.flatnonzero(np.diff(qem.data.transitions.episode)) + 1]]
    values = qem.critic.values_[np.r_[0, np.flatnonzero(np.diff(qem.data.transitions.episode)) + 1]]
    assert starts.shape[0] == 9
    assert values[0:8:2].mean() > values[1:8:2].mean()
    again = learn_policy(demos, "qem", rng=0, config=dataclasses.replace(CONFIG, rounds=2))
    assert again.policy.metadata["critic"]["rounds"] == 2
    assert not np.allclose(again.weights, qem.weights)


def test_learn_with_a_critic_stride_and_robust_weights(demos):
    config = dataclasses.replace(CONFIG, critic_stride=5, weight_clip_quantile=0.05)
    result = learn_policy(demos, "qem", rng=0, config=config)
    t = result.data.transitions
    assert t.terminal.sum() == 8 * 5  # the last 5 steps of each connection reach it
    assert result.weights.min() == 0.0 and result.weights.max() == 1.0
    assert result.policy.metadata["config"]["critic_stride"] == 5


def test_learn_with_bic(demos):
    config = dataclasses.replace(CONFIG, n_components=None, bic_candidates=(1, 2, 3))
    result = learn_policy(demos, "qem", rng=0, config=config)
    assert set(result.bic) == {1, 2, 3}
    assert result.policy.model.n_components_ == min(result.bic, key=result.bic.get)


def test_learn_policies_side_by_side_gives_the_serial_policies(demos):
    def jobs():
        gmm_rng, qem_rng = np.random.default_rng(7).spawn(2)
        return [("gmm", gmm_rng), ("qem", qem_rng)]

    serial = learn_policies(demos, jobs(), config=CONFIG)
    parallel = learn_policies(demos, jobs(), config=CONFIG, n_jobs=2)
    assert [r.method for r in parallel] == ["gmm", "qem"]
    for a, b in zip(serial, parallel):
        for name in ("weights_", "means_", "covariances_"):
            np.testing.assert_array_equal(getattr(a.policy.model, name), getattr(b.policy.model, name))
    np.testing.assert_array_equal(serial[1].weights, parallel[1].weights)
    with pytest.raises(ValueError, match="method"):
        learn_policies(demos, [("em", np.random.default_rng(0))])
    with pytest.raises(ValueError, match="Generator"):
        learn_policies(demos, [("gmm", 0)])
    with pytest.raises(ValueError, match="n_jobs"):
        learn_policies(demos, jobs(), n_jobs=0)


def test_learn_refuses_bad_arguments(demos):
    with pytest.raises(ValueError, match="method"):
        learn_policy(demos, "sarsa", rng=0)
    with pytest.raises(ValueError, match="LearnConfig"):
        learn_policy(demos, "gmm", rng=0, config={"n_components": 2})
    with pytest.raises(ValueError, match="rounds"):
        LearnConfig(rounds=0)


def test_learn_wrench_policy(demos, tmp_path):
    policy = learn_wrench_policy(demos, rng=0, config=dataclasses.replace(CONFIG, n_components=2))
    assert policy.metadata["n_samples"] == 4 * 5 + 4 * 9  # the samples with |F| >= 1 N
    wrench = np.array([3.0, 0.5, 0.0, 0.0, 0.0, 0.0])
    assert policy.expected(wrench)[2] == pytest.approx(0.05, abs=0.03)  # omega_z ~ 0.1 F_y
    a = policy.sample(wrench, np.random.default_rng(0))
    assert a.shape == (3,)
    np.testing.assert_array_equal(a, policy.sample(wrench, np.random.default_rng(0)))
    path = tmp_path / "wrench.npz"
    policy.save(path)
    np.testing.assert_allclose(WrenchPolicy.load(path).expected(wrench), policy.expected(wrench))
    learn_policy(demos, "gmm", rng=0, config=CONFIG).policy.save(tmp_path / "g.npz")
    with pytest.raises(ValueError, match="not a WrenchPolicy"):
        WrenchPolicy.load(tmp_path / "g.npz")


def test_cli_learn(demos, tmp_path, capsys):
    data = tmp_path / "demos.npz"
    demos.save(data)
    out = tmp_path / "qem.npz"
    wrench = tmp_path / "wrench.npz"
    code = main(["learn", str(data), "--policy", "qem", "--components", "3", "--out", str(out),
                 "--teacher", "1", "--teacher", "2", "--wrench-out", str(wrench)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "qem policy, K=3" in printed and "critic:" in printed and str(out) in printed
    policy = GMMPolicy.load(out)
    assert policy.metadata["teachers"] == [1, 2] and policy.metadata["seed"] == 0
    assert WrenchPolicy.load(wrench).model.n_components_ == 3
    assert main(["learn", str(data), "--policy", "gmm", "--out", str(out)]) == 2  # exists
    assert "exists" in capsys.readouterr().err
    assert main(["learn", str(data), "--policy", "gmm", "--out", str(tmp_path / "x.npz"), "--teacher", "9"]) == 2
    assert "teacher(s) [9]" in capsys.readouterr().err
    assert main(["learn", str(tmp_path / "none.npz"), "--policy", "gmm", "--out", str(tmp_path / "y.npz")]) == 2


def test_covariance_floor_is_per_column_and_in_the_data_units(demos):
    floor = (0.3, 0.005, 0.1)
    config = dataclasses.replace(CONFIG, n_components=1, covariance_floor=floor)
    model = learn_policy(demos, "gmm", rng=0, config=config).policy.model
    X = policy_data(demos).X
    # One component: the sample mean, and the sample covariance plus the floor's variances.
    np.testing.assert_allclose(model.means_[0], X.mean(axis=0), atol=1e-9)
    expected = np.cov(X, rowvar=False, bias=True) + np.diag(np.square([floor[0]] * 3 + [floor[1]] * 3 + [floor[2]]))
    np.testing.assert_allclose(model.covariances_[0], expected, rtol=1e-6, atol=1e-9)
    assert model.reg_covar == CONFIG.reg_covar  # the returned model's own floor is the config's
    with pytest.raises(ValueError, match="covariance_floor"):
        LearnConfig(covariance_floor=(0.3, 0.0, 0.1))
    with pytest.raises(ValueError, match="covariance_floor"):
        LearnConfig(covariance_floor=(0.3, 0.005))
