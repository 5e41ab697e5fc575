r"""The 2-D example of fitted policy evaluation and improvement (§4.4.2, Fig. 4.7).

A point moves in the unit square from a start ``S = (0.15, 0.5)`` to a goal ``G = (0.95, 0.5)``
past two disc obstacles, one above the start-goal axis in front of the goal and one below it
nearer the start; the straight segment S-G passes between them and is the optimal path. Two
teachers give five demonstrations each (smooth curves through jittered way-points, sampled at a
constant step ``ds``):

* teacher 1 contours the obstacle in front of the goal (goes up and over it, then down to G);
* teacher 2 first deviates from the goal (a loop down and back past the start), then passes
  between the two obstacles and reaches G along the axis.

(The chapter describes the scene only in words; the coordinates are ours.) The teachers' data
overlap only around the start, and that is where the critic can tell them apart: there teacher
2's second pass heads into the high-value corridor between the obstacles (positive TD error)
while teacher 1 and teacher 2's loop head away from it (negative), so Q-EM tips GMR toward the
corridor. Elsewhere each teacher's value is self-consistent and the TD errors are near zero.

Neither demonstrates the straight path. From the samples ``(x_t, xdot_t)`` (``xdot`` of unit
norm) the study learns

* **GMM**: a mixture pi(x, xdot) by standard EM (K by BIC) — the policy is GMR,
  ``xdot = E{pi(xdot | x)}`` (Eq. 4.5.1);
* **Q-EM**: fitted policy evaluation of the demonstrations (Algorithm 1, reward 1 on reaching the
  goal, gamma = 0.99, LWR critic on x), TD errors ``delta_t = r + gamma V(x_{t+1}) - V(x_t)``
  rescaled to [0, 1], and the same mixture (same K) fitted by weighted EM with these weights.

Each policy is rolled out ``n_rollouts`` times from the start (start jitter and per-step
direction noise from an injected RNG): ``x <- x + ds * xdot / ||xdot|| + noise`` until the goal
is within ``goal_radius`` or ``max_steps`` have passed. Reported: path lengths (failures count
with the length travelled), their medians and a two-sided Mann-Whitney U test, the mean distance
of each path from the straight segment, and how many rollouts entered an obstacle.

How robust the finding is (measured with the default configuration, seeds 0-9): Q-EM's median
length was below GMM's in 8 of 10 seeds (the other two within 0.004 of it), the two-sided test
gave p < 0.05 in 4 of 10, and Q-EM's median deviation was lower in 8 of 10. Where GMM already
follows teacher 2's corridor in most rollouts the two tie; where many GMM rollouts take teacher
1's detour (seeds 0, 1, 8) Q-EM removes most of them. The study also exposes the Fig. 4.7
contract of ``pbdpomdp study`` (``Config``, ``run``, ``Results.save`` writing report.md).
"""
from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.stats import mannwhitneyu

from pbdpomdp.policy.critic import CriticConfig, FittedPolicyEvaluation, Transitions, td_weights
from pbdpomdp.policy.gmm import GaussianMixture, select_n_components

__all__ = ["Config", "Results", "Toy2DConfig", "Toy2DResults", "demonstrations", "rollout", "run"]

logger = logging.getLogger(__name__)

TITLE = "The 2-D example of fitted policy evaluation and improvement (Fig. 4.7)"

START = np.array([0.15, 0.5])
GOAL = np.array([0.95, 0.5])
#: (centre x, centre y, radius) of the two obstacles.
OBSTACLES = np.array([[0.70, 0.68, 0.13], [0.45, 0.33, 0.12]])
#: Way-points (between start and goal) of each teacher's demonstrations.
WAYPOINTS = {
    1: np.array([[0.35, 0.68], [0.55, 0.89], [0.80, 0.89], [0.92, 0.68]]),
    2: np.array([[0.22, 0.38], [0.15, 0.27], [0.06, 0.35], [0.08, 0.47], [0.22, 0.51], [0.45, 0.50], [0.75, 0.50]]),
}
#: Columns of the position x and the velocity xdot in the samples (x, xdot) the mixtures are fitted on.
POSITION, VELOCITY = (0, 1), (2, 3)


@dataclass(frozen=True)
class Toy2DConfig:
    """Settings of the 2-D example (lengths in units of the square's side).

    Attributes
    ----------
    seed : int
        Root seed; demonstrations, fits and rollouts draw from independent child streams.
    n_demos : int
        Demonstrations per teacher (5 in the chapter).
    waypoint_noise : float
        Standard deviation of the way-points' jitter between demonstrations.
    step : float
        Distance between consecutive samples and rollout steps ``ds``.
    n_rollouts : int
        Rollouts per policy (25 in the chapter).
    start_noise, step_noise : float
        Standard deviation of the rollouts' start jitter and of the per-step position noise.
    goal_radius : float
        A rollout (and the value function's reward) reaches the goal within this distance.
    max_steps : int
        Rollout length limit.
    gamma : float
        Discount factor of the critic (0.99).
    bandwidth : float
        LWR kernel standard deviation on x and y.
    n_neighbours : int
        LWR neighbours.
    n_components : int or None
        Mixture size; ``None`` selects it by BIC among ``bic_candidates`` on the GMM data.
    bic_candidates : tuple of int
    reg_covar : float
        Covariance floor of both mixtures.
    """

    seed: int = 0
    n_demos: int = 5
    waypoint_noise: float = 0.02
    step: float = 0.01
    n_rollouts: int = 25
    start_noise: float = 0.01
    step_noise: float = 0.002
    goal_radius: float = 0.05
    max_steps: int = 400
    gamma: float = 0.99
    bandwidth: float = 0.05
    n_neighbours: int = 16
    n_components: int | None = None
    bic_candidates: tuple[int, ...] = tuple(range(2, 41))
    reg_covar: float = 1e-4

    def __post_init__(self) -> None:
        positive = ("step", "goal_radius", "bandwidth", "reg_covar")
        for name in positive:
            if not (getattr(self, name) > 0):
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("waypoint_noise", "start_noise", "step_noise"):
            if not (getattr(self, name) >= 0):
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("n_demos", "n_rollouts", "max_steps", "n_neighbours"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ValueError(f"{name} must be an int >= 1, got {getattr(self, name)!r}")
        if not (0.0 <= self.gamma < 1.0):
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma!r}")
        if self.n_components is not None and not (isinstance(self.n_components, int) and self.n_components >= 1):
            raise ValueError(f"n_components must be None or an int >= 1, got {self.n_components!r}")
        object.__setattr__(self, "bic_candidates", tuple(int(k) for k in self.bic_candidates))
        if self.n_components is None and not self.bic_candidates:
            raise ValueError("bic_candidates must not be empty when n_components is None")

    @classmethod
    def quick(cls) -> "Toy2DConfig":
        """A small smoke run (6 rollouts per policy, K fixed at 12)."""
        return cls(n_rollouts=6, n_components=12, max_steps=250)

    def scaled(self, factor: float) -> "Toy2DConfig":
        """The same study with ``factor`` times the rollouts (at least one)."""
        if not factor > 0:
            raise ValueError(f"factor must be positive, got {factor!r}")
        return replace(self, n_rollouts=max(1, int(round(self.n_rollouts * factor))))

    def to_json(self) -> dict[str, Any]:
        """The configuration as JSON-able data."""
        return asdict(self)


@dataclass(frozen=True)
class Toy2DResults:
    """What :func:`run` produces.

    Attributes
    ----------
    config : Toy2DConfig
    demos : tuple of (T, 2) arrays
        Demonstrated paths.
    teachers : tuple of int
        Teacher (1 or 2) of each demonstration.
    gmm, qem : GaussianMixture
        The mixtures over [x, y, xdot, ydot] learned by EM and by Q-EM.
    critic : FittedPolicyEvaluation
        The value function of the demonstrations.
    weights : (M,) array
        Q-EM sample weights (rescaled TD errors), one per training sample.
    paths : dict
        ``{"gmm": tuple of (T, 2) arrays, "qem": ...}`` rollouts.
    lengths, deviations : dict
        Per policy, (n_rollouts,) path lengths and mean distances from the segment S-G.
    reached, collided : dict
        Per policy, (n_rollouts,) bool: reached the goal; entered an obstacle.
    median_length : dict
        Per policy.
    p_value : float
        Two-sided Mann-Whitney U test of the GMM and Q-EM path lengths.
    """

    config: Toy2DConfig
    demos: tuple[np.ndarray, ...]
    teachers: tuple[int, ...]
    gmm: GaussianMixture
    qem: GaussianMixture
    critic: FittedPolicyEvaluation
    weights: np.ndarray
    paths: dict[str, tuple[np.ndarray, ...]]
    lengths: dict[str, np.ndarray]
    deviations: dict[str, np.ndarray]
    reached: dict[str, np.ndarray]
    collided: dict[str, np.ndarray]
    median_length: dict[str, float]
    p_value: float
    straight_length: float = field(default=float(np.linalg.norm(GOAL - START)))

    def summary(self) -> dict[str, Any]:
        """JSON-able figures of the study (with its config)."""
        out: dict[str, Any] = {"config": self.config.to_json(), "straight_length": self.straight_length}
        out["n_components"] = int(self.gmm.n_components_)
        out["critic_sweeps"] = int(self.critic.n_sweeps_)
        for name in ("gmm", "qem"):
            out[name] = {
                "median_length": float(self.median_length[name]),
                "median_deviation": float(np.median(self.deviations[name])),
                "reached": int(self.reached[name].sum()),
                "collided": int(self.collided[name].sum()),
            }
        out["mann_whitney_p"] = float(self.p_value)
        return out

    def findings(self) -> list:
        """The chapter's claims for Fig. 4.7 with their verdicts (one-sided Mann-Whitney tests)."""
        from pbdpomdp.studies.common.stats import Finding, directional_finding, less_than

        lengths = directional_finding(
            "toy2d", "Q-EM rollouts are shorter than GMM rollouts", "§4.4.2, Fig. 4.7",
            self.lengths["qem"], self.lengths["gmm"], ("Q-EM", "GMM"),
        )
        p = less_than(self.deviations["qem"], self.deviations["gmm"])
        q, g = float(np.median(self.deviations["qem"])), float(np.median(self.deviations["gmm"]))
        verdict = "reproduced" if q < g and p < 0.05 else ("partly" if q < g else "not reproduced")
        closer = Finding("toy2d", "Q-EM rollouts are closer to the straight path", "§4.4.2, Fig. 4.7", verdict, p,
                         f"median distance from the segment S-G: Q-EM {q:.3f} vs GMM {g:.3f} (one-sided MWU)",
                         one_sided=True, effect=q - g)
        return [lengths, closer]

    def save(self, out_dir: str | Path, provenance: dict | None = None) -> list[Path]:
        """Write ``toy2d.png``, ``summary.json`` (the summary, the findings, the package version and
        ``provenance``, default this process's) and ``report.md`` into ``out_dir``; returns the files."""
        import json

        from pbdpomdp import __version__
        from pbdpomdp.studies.common.provenance import collect
        from pbdpomdp.studies.common.report import markdown_table, write_bytes_atomic, write_report

        from pbdpomdp.studies.common.figures.toy2d import save_figure

        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        provenance = provenance if provenance is not None else collect()
        figure = save_figure(self, out_dir / "toy2d.png")
        data = {**self.summary(), "version": __version__, "findings": [f.to_json() for f in self.findings()],
                "provenance": provenance}
        summary = write_bytes_atomic(out_dir / "summary.json", json.dumps(data, indent=2).encode(), root=out_dir)
        rows = [
            {"policy": label, "median length": self.median_length[name],
             "median deviation": float(np.median(self.deviations[name])),
             "reached": f"{int(self.reached[name].sum())}/{self.config.n_rollouts}",
             "entered an obstacle": int(self.collided[name].sum())}
            for name, label in (("gmm", "GMM (EM)"), ("qem", "Q-EM"))
        ]
        table = markdown_table(rows, list(rows[0]), {"median length": ".3f", "median deviation": ".3f"})
        text = (f"{self.config.n_rollouts} GMR rollouts per policy from the start; straight path length "
                f"{self.straight_length:.2f}; mixtures of K = {self.gmm.n_components_}; critic converged in "
                f"{self.critic.n_sweeps_} sweeps. Two-sided Mann-Whitney p of the lengths: {self.p_value:.3g}.\n\n"
                + table)
        report = write_report(out_dir, TITLE,
                              [("Rollouts", text)], [("Fig. 4.7: demonstrations, value, GMM and Q-EM rollouts",
                                                      figure)],
                              self.config.to_json(), self.config.seed, self.findings(), provenance=provenance)
        return [figure, summary, report]


def _resample(points: np.ndarray, step: float) -> np.ndarray:
    """A smooth curve through ``points`` (n, 2), sampled every ``step`` of arc length."""
    chord = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    spline = CubicSpline(chord, points, bc_type="natural")
    fine = spline(np.linspace(0.0, chord[-1], 50 * int(np.ceil(chord[-1] / step)) + 1))
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(fine, axis=0), axis=1))]
    samples = np.arange(0.0, arc[-1], step)
    path = np.column_stack([np.interp(samples, arc, fine[:, j]) for j in range(2)])
    return np.vstack([path, fine[-1]])


def demonstrations(config: Toy2DConfig, rng: np.random.Generator) -> tuple[list[np.ndarray], list[int]]:
    """The teachers' demonstrated paths, ``(paths [(T, 2)], teachers [int])``."""
    paths, teachers = [], []
    for teacher, waypoints in WAYPOINTS.items():
        for _ in range(config.n_demos):
            jittered = waypoints + rng.normal(scale=config.waypoint_noise, size=waypoints.shape)
            paths.append(_resample(np.vstack([START, jittered, GOAL]), config.step))
            teachers.append(teacher)
    return paths, teachers


def _samples(paths: list[np.ndarray]) -> tuple[np.ndarray, list[np.ndarray]]:
    """[x, y, xdot, ydot] rows (unit velocities toward the next sample); drops each path's end."""
    rows = []
    for path in paths:
        velocity = np.diff(path, axis=0)
        velocity /= np.linalg.norm(velocity, axis=1, keepdims=True)
        rows.append(np.column_stack([path[:-1], velocity]))
    return np.vstack(rows), rows


def rollout(model: GaussianMixture, config: Toy2DConfig, rng: np.random.Generator) -> tuple[np.ndarray, bool]:
    """One GMR rollout from the (jittered) start; returns ``(path (T, 2), reached the goal)``."""
    x = START + rng.normal(scale=config.start_noise, size=2)
    path = [x]
    for _ in range(config.max_steps):
        if np.linalg.norm(x - GOAL) < config.goal_radius:
            return np.array(path), True
        velocity = model.regress(POSITION, x)[0]
        norm = np.linalg.norm(velocity)
        direction = velocity / norm if norm > 1e-12 else rng.normal(size=2)
        x = x + config.step * direction / np.linalg.norm(direction) + rng.normal(scale=config.step_noise, size=2)
        path.append(x)
    return np.array(path), bool(np.linalg.norm(x - GOAL) < config.goal_radius)


def _length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def _deviation(path: np.ndarray) -> float:
    """Mean distance of the path's points from the segment S-G."""
    axis = (GOAL - START) / np.linalg.norm(GOAL - START)
    rel = path - START
    along = np.clip(rel @ axis, 0.0, np.linalg.norm(GOAL - START))
    return float(np.linalg.norm(rel - along[:, None] * axis, axis=1).mean())


def _collides(path: np.ndarray) -> bool:
    centres, radii = OBSTACLES[:, :2], OBSTACLES[:, 2]
    distance = np.linalg.norm(path[:, None, :] - centres[None], axis=2)
    return bool(np.any(distance < radii[None]))


def run(config: Toy2DConfig = Toy2DConfig()) -> Toy2DResults:
    """Run the 2-D example: demonstrations, GMM and Q-EM fits, rollouts, statistics."""
    if not isinstance(config, Toy2DConfig):
        raise ValueError(f"config must be a Toy2DConfig, got {type(config).__name__}")
    demo_seq, fit_seq, roll_seq = np.random.SeedSequence(config.seed).spawn(3)
    paths, teachers = demonstrations(config, np.random.default_rng(demo_seq))
    X, per_demo = _samples(paths)

    fit_rng = np.random.default_rng(fit_seq)
    options = dict(reg_covar=config.reg_covar, tol=1e-5, max_iter=500)
    if config.n_components is None:
        gmm = select_n_components(X, config.bic_candidates, rng=fit_rng, **options).model
    else:
        gmm = GaussianMixture(config.n_components, **options).fit(X, rng=fit_rng)

    # Critic over the positions: one transition per sample (x_t -> x_{t+1}), reward 1 at the goal.
    transitions = Transitions.from_episodes(paths, [True] * len(paths), goal_reward=1.0)
    critic = FittedPolicyEvaluation(
        CriticConfig(
            bandwidth=(config.bandwidth, config.bandwidth), n_neighbours=config.n_neighbours, gamma=config.gamma
        )
    ).fit(transitions)
    weights = td_weights(critic.td_errors())  # aligned with X: both drop each path's last point
    qem = GaussianMixture(gmm.n_components_, **options).fit(X, weights, rng=fit_rng)

    results: dict[str, dict[str, Any]] = {k: {} for k in ("paths", "lengths", "deviations", "reached", "collided")}
    streams = np.random.SeedSequence(roll_seq.entropy, spawn_key=roll_seq.spawn_key).spawn(2 * config.n_rollouts)
    for index, (name, model) in enumerate((("gmm", gmm), ("qem", qem))):
        runs = [
            rollout(model, config, np.random.default_rng(s))
            for s in streams[index * config.n_rollouts : (index + 1) * config.n_rollouts]
        ]
        results["paths"][name] = tuple(path for path, _ in runs)
        results["reached"][name] = np.array([ok for _, ok in runs])
        results["lengths"][name] = np.array([_length(path) for path, _ in runs])
        results["deviations"][name] = np.array([_deviation(path) for path, _ in runs])
        results["collided"][name] = np.array([_collides(path) for path, _ in runs])
    p_value = float(mannwhitneyu(results["lengths"]["gmm"], results["lengths"]["qem"], alternative="two-sided").pvalue)
    logger.info("toy2d: K=%d, critic %d sweeps, p=%.3g", gmm.n_components_, critic.n_sweeps_, p_value)
    return Toy2DResults(
        config=config,
        demos=tuple(paths),
        teachers=tuple(teachers),
        gmm=gmm,
        qem=qem,
        critic=critic,
        weights=weights,
        paths=results["paths"],
        lengths=results["lengths"],
        deviations=results["deviations"],
        reached=results["reached"],
        collided=results["collided"],
        median_length={name: float(np.median(v)) for name, v in results["lengths"].items()},
        p_value=p_value,
    )


#: The study contract of ``pbdpomdp study``: ``Config``, ``run(config) -> Results``, ``Results.save``.
Config = Toy2DConfig
Results = Toy2DResults
