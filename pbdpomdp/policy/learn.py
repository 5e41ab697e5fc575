r"""Learning the search policies from demonstrations: GMM (PbD-POMDP) and Q-EM (RL-PbD-POMDP), §4.4.

**Data.** Each demonstration (with beliefs; see :meth:`pbdpomdp.io.dataset.DemoSet.with_beliefs`)
is cut at its connection, and its beliefs are moved into the socket frame
(``b[:3] -= meta["socket_position"]``, the wall centre when absent). Sample t pairs the belief
``b_t`` with the velocity that follows it, ``xdot_{t+1}`` (the velocity of sample t+1 covers the
interval t -> t+1), normalised to unit length: the policy data are the rows
``[xdot_{t+1} / ||xdot_{t+1}||, b_t]`` (7 columns) of every step whose speed is at least
``min_speed`` (a standing plug has no direction). Every step, moving or not, is a transition
``(b_t, r_{t+1}, b_{t+1})`` of the critic, with ``r = 100`` on the step into connection (terminal)
and 0 otherwise; the last step of a demonstration that does not connect bootstraps.

**GMM** (PbD-POMDP): a mixture pi_theta1(xdot, b) by standard EM, K by BIC.

**Q-EM** (RL-PbD-POMDP, §4.4.2): fitted policy evaluation of the demonstrations
(:class:`~pbdpomdp.policy.critic.FittedPolicyEvaluation`), TD errors
``delta_t = r_{t+1} + gamma V(b_{t+1}) - V(b_t)`` rescaled to [0, 1] over the transitions, and the
mixture (K chosen by BIC with the weights, see :mod:`pbdpomdp.policy.gmm`) fitted by weighted EM
with these weights on its samples. The chapter does one round of evaluation and improvement; with
``rounds > 1`` each further round re-evaluates the critic with the LWR kernel weights multiplied by
the previous round's weights (our heuristic stand-in for evaluating the improved policy from the
same off-line data) and refits.

Two options go beyond the chapter's text (defaults keep its literal setting). With gamma = 0.99
per 100 Hz sample the critic's horizon is about a second, so on simulated teacher data V is near
zero for all but the last seconds before connection, and the few large TD errors of the connection
steps squeeze the min-max rescaled weights of every other sample into a narrow band (measured on 3
teachers x 2 trials: 5-95 % quantiles of the weights within 0.001). ``critic_stride`` forms the
critic's transitions ``stride`` samples apart (gamma per stride), and ``weight_clip_quantile``
rescales between robust quantiles of the TD errors instead of their extremes.

**Wrench policy** pi_theta2 (§4.4): a mixture over [omega (3), phi (6)] by standard EM on the
samples in contact (``||F|| >= wrench_min_force``).
"""
from __future__ import annotations

import logging
import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

import pbdpomdp
from pbdpomdp.policy.control import GMMPolicy
from pbdpomdp.policy.wrench import WrenchPolicy
from pbdpomdp.policy.critic import CriticConfig, FittedPolicyEvaluation, Transitions, td_weights
from pbdpomdp.policy.gmm import GaussianMixture, select_n_components, warm_start

__all__ = [
    "LearnConfig",
    "LearnResult",
    "PolicyData",
    "learn_policies",
    "learn_policy",
    "learn_wrench_policy",
    "policy_data",
    "select_teachers",
]

logger = logging.getLogger(__name__)

METHODS = ("gmm", "qem")


def _default_critic() -> CriticConfig:
    # Kernel std of 1 cm on the position (the chapter's, Fig. 4.8) and 1 nat on the entropy.
    return CriticConfig(bandwidth=(0.01, 0.01, 0.01, 1.0))


@dataclass(frozen=True)
class LearnConfig:
    """Settings of policy learning.

    Attributes
    ----------
    n_components : int or None
        Mixture size; None chooses it by BIC among ``bic_candidates``.
    bic_candidates : tuple of int
    reg_covar : float
        Covariance floor (data units squared: the columns mix unit velocities, metres and nats).
    tol, max_iter, n_init :
        EM settings (:class:`~pbdpomdp.policy.gmm.GaussianMixture`).
    min_speed : float
        Steps slower than this (m/s) are not policy samples.
    subsample : int
        Keep every n-th policy sample (the critic always sees every transition).
    critic : CriticConfig
        LWR critic and fitted policy evaluation (gamma 0.99).
    goal_reward : float
        Reward on connection (100).
    rounds : int
        Rounds of evaluation and improvement of Q-EM (1 in the chapter).
    wrench_min_force : float
        Contact threshold of the wrench policy's samples, N.
    critic_stride : int
        Samples per critic transition (1: every 100 Hz step, as in the chapter; gamma = 0.99 per
        step is then a horizon of about one second).
    weight_clip_quantile : float
        Robust rescaling of the TD errors (:func:`~pbdpomdp.policy.critic.td_weights`); 0 is the
        chapter's min-max.
    weight_rescaling : {"linear", "rank"}
        How TD errors become weights in [0, 1] (:func:`~pbdpomdp.policy.critic.td_weights`): the
        chapter's linear map, or by rank (an ablation).
    covariance_floor : (3,) floats or None
        Per-column covariance floor as standard deviations (velocity (unit), position (m), entropy
        (nats)) instead of ``reg_covar`` on every column. The simulated teachers move along nearly
        exact directions, so EM otherwise spends its components on needle-thin velocity clusters that
        each span the whole wall and barely depend on the belief (the conditional direction then
        carries little of the demonstrations' position dependence). The mixture is fitted on the
        columns divided by these deviations with ``reg_covar = 1`` and mapped back, so the returned
        model is in the data's units.
    """

    n_components: int | None = None
    bic_candidates: tuple[int, ...] = (5, 10, 15, 20, 30, 40)
    reg_covar: float = 1e-6
    tol: float = 1e-4
    max_iter: int = 300
    n_init: int = 1
    min_speed: float = 1e-3
    subsample: int = 1
    critic: CriticConfig = field(default_factory=_default_critic)
    goal_reward: float = 100.0
    rounds: int = 1
    wrench_min_force: float = 1.0
    critic_stride: int = 1
    weight_clip_quantile: float = 0.0
    weight_rescaling: str = "linear"
    covariance_floor: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.n_components is not None and not (isinstance(self.n_components, int) and self.n_components >= 1):
            raise ValueError(f"n_components must be None or an int >= 1, got {self.n_components!r}")
        object.__setattr__(self, "bic_candidates", tuple(int(k) for k in self.bic_candidates))
        if self.n_components is None and (not self.bic_candidates or min(self.bic_candidates) < 1):
            raise ValueError(f"bic_candidates must be ints >= 1, got {self.bic_candidates!r}")
        for name in ("min_speed", "wrench_min_force"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name} must be a finite float >= 0, got {getattr(self, name)!r}")
        if self.weight_rescaling not in ("linear", "rank"):
            raise ValueError(f"weight_rescaling must be 'linear' or 'rank', got {self.weight_rescaling!r}")
        if not (0.0 <= self.weight_clip_quantile < 0.5):
            raise ValueError(f"weight_clip_quantile must be in [0, 0.5), got {self.weight_clip_quantile!r}")
        for name in ("subsample", "rounds", "max_iter", "n_init", "critic_stride"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ValueError(f"{name} must be an int >= 1, got {getattr(self, name)!r}")
        if not (math.isfinite(self.goal_reward) and self.goal_reward > 0):
            raise ValueError(f"goal_reward must be positive, got {self.goal_reward!r}")
        if self.covariance_floor is not None:
            floor = tuple(float(v) for v in self.covariance_floor)
            if len(floor) != 3 or not all(math.isfinite(v) and v > 0 for v in floor):
                raise ValueError(f"covariance_floor must be None or 3 positive deviations, got {self.covariance_floor!r}")
            object.__setattr__(self, "covariance_floor", floor)
        if not isinstance(self.critic, CriticConfig) or len(self.critic.bandwidth) != 4:
            raise ValueError("critic must be a CriticConfig over the 4 belief dimensions")

    def to_json(self) -> dict[str, Any]:
        """The configuration as JSON-able data."""
        return asdict(self)


@dataclass(frozen=True)
class PolicyData:
    """Policy samples and critic transitions extracted from demonstrations.

    Attributes
    ----------
    X : (N, 7) array
        Rows ``[xdot / ||xdot|| (3), b (4, socket frame)]``.
    transitions : Transitions
        Every step ``(b_t, r_{t+1}, b_{t+1})`` (M >= N).
    sample_transition : (N,) int array
        Index of each sample's transition.
    teacher : (N,) int array
        Teacher id of each sample (-1 when the metadata has none).
    demonstration : (E,) int array
        Index (in the demonstrations learned from) of each critic episode ``transitions.episode``
        (a demonstration with fewer than 2 samples before connection gives none).
    """

    X: np.ndarray
    transitions: Transitions
    sample_transition: np.ndarray
    teacher: np.ndarray
    demonstration: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


def select_teachers(demos: Any, teachers: Iterable[int] | None) -> Any:
    """The demonstrations of the given teachers (all if None); ValueError if none is left."""
    if teachers is None:
        return demos
    wanted = sorted({int(t) for t in teachers})
    chosen = demos.select(teacher=wanted)
    if len(chosen) == 0:
        present = sorted({d.meta.get("teacher") for d in demos if "teacher" in d.meta})
        raise ValueError(f"no demonstration of teacher(s) {wanted}; the data hold teachers {present}")
    missing = sorted(set(wanted) - {d.meta["teacher"] for d in chosen})
    if missing:
        logger.warning("no demonstration of teacher(s) %s", missing)
    return chosen


def _socket_position(demo: Any) -> np.ndarray:
    position = np.asarray(demo.meta.get("socket_position", (0.0, 0.0, 0.0)), dtype=np.float64)
    if position.shape != (3,) or not np.all(np.isfinite(position)):
        raise ValueError(f"demonstration meta socket_position must be 3 finite numbers, got {position!r}")
    return position


def policy_data(
    demos: Any, *, teachers: Iterable[int] | None = None, min_speed: float = 1e-3, subsample: int = 1,
    goal_reward: float = 100.0, stride: int = 1,
) -> PolicyData:
    """Extract the policy samples and the critic's transitions (see the module docstring)."""
    demos = select_teachers(demos, teachers)
    rows, episodes, success, sample_steps, sample_teacher, used = [], [], [], [], [], []
    offset = 0
    for index, demo in enumerate(demos):
        if demo.belief is None:
            raise ValueError(
                f"demonstration {index} has no beliefs: compute them first (DemoSet.with_beliefs, "
                "or `pbdpomdp import` without --no-beliefs)"
            )
        end = len(demo) if demo.connected_at is None else demo.connected_at + 1
        if end < 2:
            continue
        beliefs = np.array(demo.belief[:end], dtype=np.float64)
        beliefs[:, :3] -= _socket_position(demo)
        velocity = np.asarray(demo.velocity[1:end], dtype=np.float64)  # xdot_{t+1} follows b_t
        speed = np.linalg.norm(velocity, axis=1)
        moving = np.flatnonzero(speed >= max(min_speed, 1e-12))
        rows.append(np.column_stack([velocity[moving] / speed[moving, None], beliefs[moving]]))
        sample_steps.append(offset + moving)
        sample_teacher.append(np.full(moving.size, int(demo.meta.get("teacher", -1))))
        episodes.append(beliefs)
        used.append(index)
        success.append(demo.connected_at is not None)
        offset += end - 1
    if not episodes:
        raise ValueError("the demonstrations hold no step (each has fewer than 2 samples before connection)")
    transitions = Transitions.from_episodes(episodes, success, goal_reward=goal_reward, stride=stride)
    X = np.vstack(rows)
    steps = np.concatenate(sample_steps)
    teacher = np.concatenate(sample_teacher)
    keep = np.arange(0, X.shape[0], subsample)
    if keep.size == 0:
        raise ValueError(f"no demonstration step is faster than min_speed = {min_speed} m/s")
    return PolicyData(X[keep], transitions, steps[keep], teacher[keep], np.array(used, dtype=np.int64))


@dataclass(frozen=True)
class LearnResult:
    """What :func:`learn_policy` produces.

    Attributes
    ----------
    policy : GMMPolicy
    method : {"gmm", "qem"}
    data : PolicyData
    critic : FittedPolicyEvaluation or None
        The last round's critic (Q-EM only).
    weights : (N,) array or None
        The Q-EM weight of every policy sample (last round).
    bic : dict or None
        ``{K: BIC}`` when K was selected.
    """

    policy: GMMPolicy
    method: str
    data: PolicyData
    critic: FittedPolicyEvaluation | None
    weights: np.ndarray | None
    bic: dict[int, float] | None


def _fit(X, weights, config: LearnConfig, rng,
         init: GaussianMixture | None = None) -> tuple[GaussianMixture, dict[int, float] | None]:
    """EM (or BIC selection) on ``X`` as ``config`` says; ``init`` (a mixture in the data's units) is a
    warm start: EM with its K starts from its parameters (with K by BIC, that candidate does)."""
    if config.covariance_floor is None:
        scale, reg_covar = np.ones(X.shape[1]), config.reg_covar
    else:  # the columns [xdot (3), x_map (3), H] in units of their floors, then mapped back
        velocity, position, entropy = config.covariance_floor
        scale, reg_covar = np.array([velocity] * 3 + [position] * 3 + [entropy]), 1.0
    options = dict(reg_covar=reg_covar, tol=config.tol, max_iter=config.max_iter, n_init=config.n_init)
    warm = None
    if init is not None:
        if init.n_features_in_ != X.shape[1]:
            raise ValueError(f"the warm start has {init.n_features_in_} columns, the data {X.shape[1]}")
        warm = GaussianMixture.from_parameters(init.weights_, init.means_ / scale,
                                               init.covariances_ / np.outer(scale, scale), **options)
    if config.n_components is not None:
        start = {} if warm is None or warm.n_components_ != config.n_components else warm_start(warm)
        model = GaussianMixture(config.n_components, **start, **options).fit(X / scale, weights, rng=rng)
        bic = None
    else:
        selection = select_n_components(X / scale, config.bic_candidates, rng=rng, sample_weight=weights, warm=warm,
                                        **options)
        # BIC in the scaled units differs from the data's by a constant (2 n sum log scale): same choice.
        model, bic = selection.model, {k: float(v) for k, v in zip(selection.n_components, selection.bic)}
    if config.covariance_floor is None:
        return model, bic
    unscaled = GaussianMixture.from_parameters(
        model.weights_, model.means_ * scale, model.covariances_ * np.outer(scale, scale),
        **{**options, "reg_covar": config.reg_covar})
    # EM's record kept; its mean log-likelihoods in the data's units (the density of x = scale * s).
    shift = float(np.log(scale).sum())
    unscaled._set_fitted(unscaled.weights_, unscaled.means_, unscaled.covariances_, converged=model.converged_,
                         n_iter=model.n_iter_, lower_bounds=[v - shift for v in model.lower_bounds_])
    return unscaled, bic


def learn_policy(
    demos: Any,
    method: str = "gmm",
    *,
    rng: np.random.Generator | int,
    config: LearnConfig | None = None,
    teachers: Iterable[int] | None = None,
    init: GaussianMixture | None = None,
) -> LearnResult:
    """Learn the belief policy pi_theta1 from demonstrations (with beliefs).

    Parameters
    ----------
    demos : DemoSet
    method : {"gmm", "qem"}
        Standard EM, or Q-EM (fitted policy evaluation + TD-error weighted EM).
    rng : np.random.Generator or int
        Randomness of the EM initialisations.
    config : LearnConfig, optional
    teachers : iterable of int, optional
        Learn from these teachers' demonstrations only.
    init : GaussianMixture, optional
        Warm start: EM starts from this mixture's parameters (over the same 7 columns, data units) when
        it has the K being fitted (``config.n_components``, or that BIC candidate); an improvement round
        (:mod:`pbdpomdp.studies.rounds`) passes the previous round's mixture.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    config = LearnConfig() if config is None else config
    if not isinstance(config, LearnConfig):
        raise ValueError(f"config must be a LearnConfig, got {type(config).__name__}")
    generator = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(int(rng))
    data = policy_data(
        demos, teachers=teachers, min_speed=config.min_speed, subsample=config.subsample,
        goal_reward=config.goal_reward, stride=config.critic_stride,
    )
    if data.X.shape[0] < 2:
        raise ValueError(f"only {data.X.shape[0]} policy sample(s): too little data to learn from")
    critic = weights = None
    transition_weights = None
    if method == "qem":
        for round_index in range(config.rounds):
            critic = FittedPolicyEvaluation(config.critic).fit(data.transitions, sample_weight=transition_weights)
            transition_weights = td_weights(critic.td_errors(), config.weight_clip_quantile, config.weight_rescaling)
            logger.info("Q-EM round %d: %d sweeps, residual %.3g", round_index + 1, critic.n_sweeps_,
                        critic.residuals_[-1])
        weights = transition_weights[data.sample_transition]
        if not np.any(weights > 0):
            weights = np.ones_like(weights)  # every sample was the worst transition: nothing to prefer
    model, bic = _fit(data.X, weights, config, generator, init)
    teachers_used = sorted({int(t) for t in data.teacher if t >= 0})
    metadata = {
        "method": method,
        "teachers": teachers_used,
        "n_demonstrations": int(np.unique(data.transitions.episode).size),
        "n_samples": int(data.X.shape[0]),
        "n_components": int(model.n_components_),
        "em": {"n_iter": int(model.n_iter_), "converged": bool(model.converged_), "warm_start": init is not None},
        "config": config.to_json(),
        "pbdpomdp": pbdpomdp.__version__,
    }
    if critic is not None:
        metadata["critic"] = {"sweeps": critic.n_sweeps_, "converged": critic.converged_,
                              "residual": critic.residuals_[-1], "rounds": config.rounds}
    return LearnResult(GMMPolicy(model, metadata=metadata), method, data, critic, weights, bic)


def learn_policies(
    demos: Any,
    jobs: Iterable[tuple[str, np.random.Generator]],
    *,
    config: LearnConfig | None = None,
    teachers: Iterable[int] | None = None,
    n_jobs: int = 1,
) -> list[LearnResult]:
    """:func:`learn_policy` for each (method, generator) of ``jobs``, in that order.

    With ``n_jobs`` > 1 the jobs run in joblib worker processes at once: the critic of Q-EM
    (single-threaded) then overlaps the GMM's EM. Each job draws from its own generator (pickled with
    its state), so the policies are those of the serial run whatever ``n_jobs``.
    """
    jobs = [(str(method), rng) for method, rng in jobs]
    for method, rng in jobs:
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"each job needs its own np.random.Generator, got {type(rng).__name__}")
    if not (isinstance(n_jobs, (int, np.integer)) and not isinstance(n_jobs, bool) and n_jobs >= 1):
        raise ValueError(f"n_jobs must be a positive int, got {n_jobs!r}")
    teachers = None if teachers is None else tuple(int(t) for t in teachers)
    if n_jobs == 1 or len(jobs) < 2:
        return [learn_policy(demos, m, rng=r, config=config, teachers=teachers) for m, r in jobs]
    from joblib import Parallel, delayed

    return list(Parallel(n_jobs=min(n_jobs, len(jobs)))(
        delayed(learn_policy)(demos, m, rng=r, config=config, teachers=teachers) for m, r in jobs))


def learn_wrench_policy(
    demos: Any,
    *,
    rng: np.random.Generator | int,
    config: LearnConfig | None = None,
    teachers: Iterable[int] | None = None,
) -> WrenchPolicy:
    """Learn pi_theta2 (angular velocity from wrench, §4.4) by standard EM on the contact samples."""
    config = LearnConfig() if config is None else config
    demos = select_teachers(demos, teachers)
    rows = []
    for demo in demos:
        end = len(demo) if demo.connected_at is None else demo.connected_at + 1
        wrench = np.asarray(demo.wrench[:end], dtype=np.float64)
        contact = np.linalg.norm(wrench[:, :3], axis=1) >= config.wrench_min_force
        rows.append(np.column_stack([np.asarray(demo.angular_velocity[:end])[contact], wrench[contact]]))
    X = np.vstack(rows) if rows else np.empty((0, 9))
    X = X[:: config.subsample]
    if X.shape[0] < 2:
        raise ValueError(f"only {X.shape[0]} contact sample(s) (|F| >= {config.wrench_min_force} N) to learn from")
    generator = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(int(rng))
    model, _ = _fit(X, None, config, generator)
    teachers_used = sorted({int(d.meta["teacher"]) for d in demos if "teacher" in d.meta})
    return WrenchPolicy(model, metadata={"teachers": teachers_used, "n_samples": int(X.shape[0]),
                                         "n_components": int(model.n_components_), "pbdpomdp": pbdpomdp.__version__})
