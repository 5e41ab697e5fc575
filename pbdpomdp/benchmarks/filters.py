"""`pbdpomdp bench filters`: the point-mass filter against the particle filter, and against their peers.

The question (§4.3: "a PMF is able to capture such non-gaussianity whilst remaining fully
deterministic") is what the grid buys and costs on the same searches. Every registered filter
(:data:`pbdpomdp.estimation.registry.FILTERS`) but "pmf-coarse" (a "pmf" that reports another entropy,
the same MAP) runs over the same fixed, seeded set of scripted
searches from the start region (:mod:`pbdpomdp.estimation.scripted`: approach, wall contact, edge
following, socket), with the same motion and measurement models:

* "pmf" and "pmf-active" on grids at 2 cm, 1 cm and 5 mm;
* "particle" with 1k, 10k and 100k particles (beliefs compressed on the 1 cm grid, as the PMF's).

Per filter and size: the time of one step (predict + update + belief, as an agent uses a filter;
median, 95th percentile and mean), the MAP error to the true position (median, p95), the negative
log-likelihood −log p(x_true) of the true position (median, p95; infinite where the belief gives the
truth's cell no mass), the fraction of steps with the truth outside the 2σ highest-density region
(hpd mass > 0.9545) and the recoveries from unexplained measurements.

Times are CPU time of the process (``time.process_time_ns``): the filters are single-threaded, so on
an idle core this is their wall time, and it stays meaningful on a machine shared with other work.
The full run executes the filters over the searches in two worker processes (one case per process
at a time); per-operation costs and peers are measured afterwards in the main process.

Per-operation costs (an update applied to every cell / particle, a full motion step, a belief) and
their log-log slopes against cells / particles show how cost scales; the PMF's per-step median is far
below its full-operation cost because repeated readings are skipped and motion noise is batched.

Peers, in the same run and on grids of the same size: ``filterpy.discrete_bayes`` (predict with our
7-point diffusion stencil as a 3 × 3 × 3 kernel, offset 0 — our shift is a carried sub-cell offset —
then update with the same likelihood table), and Stone Soup's ``PointMassPredictor`` (its predict
step only, with its own linear-Gaussian transition model, three ``RandomWalk`` of our per-step
variance, on its own covariance-aligned grid of as many points; it needs an odd point count per axis,
see :func:`stonesoup_predict`). Neither blocks motion at solids.
"""
from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pbdpomdp.benchmarks.pmf import _stencil
from pbdpomdp.estimation import TWO_SIGMA_MASS, Grid, PointMassFilter
from pbdpomdp.estimation.registry import make_filter
from pbdpomdp.estimation.scripted import Move, ScriptedPath, run_script
from pbdpomdp.world import Box, World

__all__ = ["Case", "search_paths", "run", "format_table", "save_plots"]

log = logging.getLogger(__name__)

# The start region (docs/architecture.md, "Task defaults").
PRIOR = Box([0.40, -0.40, 0.05], [0.50, 0.40, 0.20])
SEED = 20261213
SPEED = 0.05  # m/s
DT = 0.01  # s (100 Hz)
EDGES = 2 | 4 | 8 | 16
RESOLUTIONS = {"2 cm": 0.02, "1 cm": 0.01, "5 mm": 0.005}
PARTICLES = {"1k": 1_000, "10k": 10_000, "100k": 100_000}
EVAL_EVERY = 4  # accuracy (MAP error, NLL, 2-sigma) every 4th step and at each search's last


@dataclass(frozen=True)
class Case:
    """One filter at one size: ``name`` in the registry, a ``label``, its size (cells or particles)."""

    name: str
    label: str
    size: int
    options: dict = field(default_factory=dict)

    @property
    def unit(self) -> str:
        return "particles" if self.name == "particle" else "cells"


def cases(quick: bool) -> list[Case]:
    """The filters and sizes of the benchmark (quick: the two coarse grids, 1k and 10k particles)."""
    resolutions = ["2 cm", "1 cm"] if quick else list(RESOLUTIONS)
    particles = ["1k", "10k"] if quick else list(PARTICLES)
    out = []
    for name in ("pmf", "pmf-active"):
        for label in resolutions:
            grid = Grid.standard(RESOLUTIONS[label])
            out.append(Case(name, f"{name} {label}", grid.size, {"grid": grid}))
    for label in particles:
        out.append(Case("particle", f"particle {label}", PARTICLES[label],
                        {"n_particles": PARTICLES[label], "grid": Grid.standard()}))
    return out


# -- the searches ------------------------------------------------------------------------------
def _concatenate(parts: list[ScriptedPath]) -> ScriptedPath:
    return ScriptedPath(np.concatenate([p.positions for p in parts]), np.concatenate([p.velocities for p in parts]),
                        np.concatenate([p.features for p in parts]), parts[0].dt)


def _stage(world: World, start: np.ndarray, moves: list[Move]) -> ScriptedPath:
    path = run_script(world, start, moves, speed=SPEED, dt=DT, max_steps=6000)
    if len(path.features) == 0:
        raise RuntimeError("a scripted stage produced no step")
    return path


def _search(world: World, start: np.ndarray, family: str, rng: np.random.Generator) -> ScriptedPath:
    """Approach the wall, search for the socket's edge (``family``), follow it, then go onto the socket."""
    y0, z0 = start[1], start[2]
    side = np.sign(y0) if y0 != 0 else 1.0
    moves = [Move((-1.0, 0.0, 0.0), until=1, distance=1.0)]  # approach until surface contact
    if family == "down-across":  # slide down to the socket's height, then sideways to its edge
        z_target = rng.uniform(-0.03, 0.03)
        moves += [Move((-0.2, 0.0, -1.0), distance=z0 - z_target),
                  Move((-0.2, -side, 0.0), until=EDGES, distance=1.0),
                  Move((-0.2, -0.3 * side, rng.choice([-1.0, 1.0])), distance=rng.uniform(0.01, 0.04))]
    elif family == "across-down":  # slide sideways above the socket, then down to its top edge
        y_target = rng.uniform(-0.03, 0.03)
        moves += [Move((-0.2, np.sign(y_target - y0), 0.0), distance=abs(y_target - y0)),
                  Move((-0.2, 0.0, -1.0), until=EDGES, distance=1.0),
                  Move((-0.2, rng.choice([-1.0, 1.0]), -0.3), distance=rng.uniform(0.01, 0.04))]
    else:  # "diagonal": straight toward the socket along the wall until an edge
        moves += [Move((-0.2, -y0, -z0), until=EDGES, distance=1.0)]
    first = _stage(world, start, moves)
    end = first.positions[-1]
    if not np.any(first.features & EDGES):
        raise RuntimeError(f"scripted search from {start.tolist()} ({family}) never felt an edge")
    lateral = world.socket_position[1:] - end[1:]
    socket = [Move((1.0, 0.0, 0.0), distance=0.02)]  # lift off
    if np.linalg.norm(lateral) > 1e-6:
        socket.append(Move((0.0, lateral[0], lateral[1]), distance=float(np.linalg.norm(lateral))))
    socket.append(Move((-1.0, 0.0, 0.0), until=1, distance=0.1))  # down onto the socket face
    return _concatenate([first, _stage(world, end, socket)])


def search_paths(world: World, n_paths: int, seed: int = SEED) -> list[tuple[str, ScriptedPath]]:
    """``n_paths`` seeded searches from the start region, cycling the three script families."""
    rng = np.random.default_rng(seed)
    families = ("down-across", "across-down", "diagonal")
    out = []
    for i in range(n_paths):
        family = families[i % 3]
        y_low = 0.10 if family == "down-across" else 0.0
        y = rng.uniform(y_low, 0.38) * rng.choice([-1.0, 1.0])
        start = np.array([rng.uniform(0.405, 0.495), y, rng.uniform(0.06, 0.19)])
        out.append((family, _search(world, start, family, rng)))
    return out


# -- running filters over the searches ------------------------------------------------------------
def _quantile(values: np.ndarray, q: float) -> float:
    """A quantile that is one of the values (so an infinite NLL gives inf, never NaN)."""
    return float(np.quantile(values, q, method="inverted_cdf")) if len(values) else float("nan")


def run_case(case: Case, world: World, paths: list[tuple[str, ScriptedPath]], *, eval_every: int,
             seed: int = SEED, tick: Callable[[], None] | None = None) -> dict:
    """Run one filter over every path: per-step times, and the accuracy every ``eval_every`` steps."""
    times, errors, nll, outside, final_errors, localised = [], [], [], [], [], []
    recoveries = 0
    seeds = np.random.SeedSequence(seed).spawn(len(paths))
    f = make_filter(case.name, world, **case.options)
    for (family, path), path_seed in zip(paths, seeds):
        f.reset(PRIOR, np.random.default_rng(path_seed))
        step_times = np.empty(len(path.features))
        first_edge = int(np.argmax(path.features & EDGES))
        for t, (x, v, y) in enumerate(zip(path.positions, path.velocities, path.features)):
            start = time.process_time_ns()
            f.predict(v, path.dt)
            f.update(int(y))
            belief = f.belief()
            step_times[t] = (time.process_time_ns() - start) * 1e-9
            if t % eval_every == 0 or t == len(path.features) - 1:
                errors.append(float(np.linalg.norm(belief.map_position - x)))
                if t >= first_edge:
                    localised.append(errors[-1])
                density = f.density_at(x)
                nll.append(-np.log(density) if density > 0 else np.inf)
                outside.append(f.hpd_mass(x) > TWO_SIGMA_MASS)
        final_errors.append(errors[-1])
        times.append(step_times)
        recoveries += int(f.recoveries_)
        if tick is not None:
            tick()
    times = np.concatenate(times) * 1e3
    errors, nll = np.array(errors), np.array(nll)
    return {
        "filter": case.name, "label": case.label, "size": case.size, "unit": case.unit,
        "steps": int(len(times)), "evaluated_steps": int(len(errors)),
        "time_median_ms": float(np.median(times)), "time_p95_ms": float(np.percentile(times, 95)),
        "time_mean_ms": float(np.mean(times)),
        "map_error_median_m": float(np.median(errors)), "map_error_p95_m": _quantile(errors, 0.95),
        "map_error_mean_m": float(np.mean(errors)),
        "map_error_after_edge_median_m": float(np.median(localised)),
        "final_map_error_median_m": float(np.median(final_errors)),
        "nll_median": _quantile(nll, 0.5), "nll_p95": _quantile(nll, 0.95),
        "zero_density_fraction": float(np.mean(~np.isfinite(nll))),
        "outside_2sigma_fraction": float(np.mean(outside)), "recoveries": recoveries,
    }


# -- per-operation costs ---------------------------------------------------------------------------
def _cpu_times(step: Callable[[int], None], n: int) -> np.ndarray:
    """CPU times (s) of ``step(1..n)`` after a warm-up ``step(0)``."""
    step(0)
    times = np.empty(n)
    for i in range(n):
        start = time.process_time_ns()
        step(i + 1)
        times[i] = (time.process_time_ns() - start) * 1e-9
    return times


def _median_ms(step: Callable[[int], None], n: int) -> float:
    return float(np.median(_cpu_times(step, n)) * 1e3)


def operation_costs(case: Case, world: World, repeats: int) -> dict:
    """Median cost (ms) of the operations that touch every cell or particle.

    PMF (mass on every cell): a full update (a measurement applied to the whole grid, alternating two
    features so none is skipped), a full predict (a one-cell shift of the whole grid plus one diffusion
    pass) and a belief of changed masses. Particles (spread over the whole grid): a predict (every
    particle moved, with noise), an update (the likelihood at every particle) and a resampling; the
    belief (histogram and compression) of a cloud over the start region.
    """
    rng = np.random.default_rng(SEED)
    if case.name == "particle":
        grid = case.options["grid"]
        f = make_filter(case.name, world, **case.options, measurement_length=0.0, ess_threshold=0.0)
        f.reset(Box(grid.lower, grid.upper), rng)  # particles everywhere: both features are explained
        v = np.array([0.0, SPEED, 0.0])
        costs = {
            "predict_ms": _median_ms(lambda i: f.predict(v if i % 2 else -v, DT), repeats),
            "update_ms": _median_ms(lambda i: f.update(i % 2), repeats),
            "resample_ms": _median_ms(lambda i: f._resample(np.asarray(f.weights)), repeats),
        }
        f.reset(PRIOR, rng)  # the belief of a cloud over the start region, as at the start of a search
        costs["belief_ms"] = _median_ms(lambda i: (f.predict(v if i % 2 else -v, DT), f.belief()), repeats) \
            - _median_ms(lambda i: f.predict(v if i % 2 else -v, DT), repeats)
    else:
        grid = case.options["grid"]
        whole = Box(grid.lower, grid.upper)
        f = make_filter(case.name, world, **case.options, measurement_length=0.0, noise_batch=0.0)
        f.reset(whole, rng)
        cell = np.array([grid.resolution / DT, 0.0, 0.0])  # one whole cell per step: a shift every time
        costs = {
            "update_ms": _median_ms(lambda i: f.update(i % 2), repeats),
            "predict_ms": _median_ms(lambda i: f.predict(cell if i % 2 else -cell, DT), repeats),
            "belief_ms": _median_ms(lambda i: (f.update(i % 2), f.belief()), repeats)
            - _median_ms(lambda i: f.update(i % 2), repeats),
        }
    costs["belief_ms"] = max(costs["belief_ms"], 0.0)
    return {"label": case.label, "filter": case.name, "size": case.size, "unit": case.unit, **costs}


def _slope(sizes: Iterable[float], times: Iterable[float]) -> float:
    sizes, times = np.log(np.asarray(list(sizes), float)), np.log(np.asarray(list(times), float))
    return float(np.polyfit(sizes, times, 1)[0]) if len(sizes) >= 2 else float("nan")


def slopes(costs: list[dict], results: list[dict]) -> dict:
    """Log-log slopes of cost against cells (PMF, whole grid) and particles."""
    out = {}
    for name, unit in (("pmf", "cells"), ("particle", "particles")):
        rows = [c for c in costs if c["filter"] == name]
        steps = [r for r in results if r["filter"] == name]
        out[name] = {
            "unit": unit,
            "full_update": _slope([r["size"] for r in rows], [r["update_ms"] for r in rows]),
            "full_predict": _slope([r["size"] for r in rows], [r["predict_ms"] for r in rows]),
            "full_step": _slope([r["size"] for r in rows], [r["update_ms"] + r["predict_ms"] for r in rows]),
            "step_mean": _slope([r["size"] for r in steps], [r["time_mean_ms"] for r in steps]),
            "step_median": _slope([r["size"] for r in steps], [r["time_median_ms"] for r in steps]),
        }
    return out


# -- peers ---------------------------------------------------------------------------------------
def stonesoup_predict(grid: Grid, pdf: np.ndarray, variance: float, dt: float, steps: int) -> np.ndarray:
    """Times (s) of ``steps`` predicts of Stone Soup's ``PointMassPredictor`` from ``pdf`` on ``grid``.

    Its transition model is its own: three ``RandomWalk`` with ``variance`` m² per step. Its kernel is
    centred at the flattened middle grid point, which is the grid's centre only for an odd number of
    points per axis (with even counts the predicted mean is shifted by up to half the grid; measured on
    stonesoup 1.9): the points per axis are rounded up to odd counts, the same cell count within 4 %.
    """
    from datetime import datetime, timedelta

    from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel, RandomWalk
    from stonesoup.predictor.pointmass import PointMassPredictor
    from stonesoup.types.array import StateVectors
    from stonesoup.types.state import PointMassState

    shape = np.array(grid.shape) | 1  # odd counts
    odd = Grid(grid.lower, grid.lower + shape * grid.resolution, grid.resolution)
    density = np.zeros(odd.shape)
    density[:grid.shape[0], :grid.shape[1], :grid.shape[2]] = pdf / grid.cell_volume
    centre = 0.5 * (odd.lower + odd.upper)
    state = PointMassState(
        state_vector=StateVectors(odd.centres().reshape(-1, 3).T), weight=density.ravel(),
        grid_delta=np.full(3, grid.resolution), grid_dim=[a - c for a, c in zip(odd.axes(), centre)],
        center=centre.reshape(3, 1), eigVec=np.eye(3), Npa=shape, timestamp=datetime(2026, 1, 1))
    predictor = PointMassPredictor(CombinedLinearGaussianTransitionModel([RandomWalk(variance / dt)] * 3))
    times = []
    for _ in range(steps + 1):  # the first is a warm-up
        start = time.process_time_ns()
        state = predictor.predict(state, timestamp=state.timestamp + timedelta(seconds=dt))
        times.append((time.process_time_ns() - start) * 1e-9)
    return np.array(times[1:])


def peers(world: World, label: str, resolution: float, steps: int, ours: dict, stonesoup_steps: int) -> dict:
    """filterpy.discrete_bayes and Stone Soup's PointMassPredictor on the ``label`` grid, against ``ours``."""
    from filterpy import discrete_bayes

    grid = Grid.standard(resolution)
    pmf = PointMassFilter(world, grid)
    pmf.reset(PRIOR, None)
    variance = pmf.motion.variance(np.array([SPEED * DT, 0.0, 0.0]))
    kernel = _stencil(0.5 * variance / resolution**2)
    likelihood = np.array(pmf.cells_.for_feature(0))
    state = {"pdf": np.array(pmf.pdf)}

    def filterpy_step(i: int) -> None:
        prior = discrete_bayes.predict(state["pdf"], 0, kernel, mode="constant")
        state["pdf"] = discrete_bayes.update(likelihood, prior)

    filterpy_ms = float(np.median(_cpu_times(filterpy_step, steps)) * 1e3)
    out = {
        "grid": label, "cells": grid.size,
        "filterpy_step_ms": filterpy_ms,
        "ours_full_step_ms": ours["predict_ms"] + ours["update_ms"],
        "filterpy_ratio": filterpy_ms / (ours["predict_ms"] + ours["update_ms"]),
    }
    if stonesoup_steps > 0:
        stonesoup_ms = float(np.median(stonesoup_predict(grid, np.array(pmf.pdf), variance, DT, stonesoup_steps)) * 1e3)
        out.update({"stonesoup_predict_ms": stonesoup_ms, "ours_full_predict_ms": ours["predict_ms"],
                    "stonesoup_ratio": stonesoup_ms / ours["predict_ms"], "stonesoup_cells": int(np.prod(np.array(grid.shape) | 1))})
    return out


# -- verdicts --------------------------------------------------------------------------------------
METRICS = (("map_error_median_m", "median MAP error"), ("nll_median", "median NLL"),
           ("map_error_mean_m", "mean MAP error"), ("map_error_after_edge_median_m", "MAP error after the edge"))
#: Differences below these count as ties in the verdicts (metres for MAP errors, nats for the NLL).
TIES = {"map_error_median_m": 1e-3, "nll_median": 0.01, "map_error_mean_m": 1e-3, "map_error_after_edge_median_m": 1e-3}


def _value(row: dict, key: str) -> float:
    value = row[key]
    return np.inf if value is None else float(value)  # null in JSON is an infinite NLL


def equal_time_verdicts(results: list[dict]) -> list[dict]:
    """For every particle filter size, the best PMF configuration that costs no more per step (mean time).

    "Best" is the lowest median MAP error (then median NLL). The verdict — the issue's criterion — is on
    the median MAP error and the median NLL; the mean MAP error and the MAP error after the first edge
    contact are compared too, as secondary evidence. The PMF is "no worse" on a metric when it is lower,
    or higher by less than :data:`TIES` (1 mm, 0.01 nats).
    """
    out = []
    pmfs = [r for r in results if r["filter"] != "particle"]
    for pf in (r for r in results if r["filter"] == "particle"):
        cheaper = [r for r in pmfs if r["time_mean_ms"] <= pf["time_mean_ms"]]
        if not cheaper:
            out.append({"particle": pf["label"], "pmf": None, "verdict": "no PMF configuration is as fast"})
            continue
        best = min(cheaper, key=lambda r: (_value(r, "map_error_median_m"), _value(r, "nll_median")))
        no_worse = {key: bool(_value(best, key) <= _value(pf, key) + TIES[key]) for key, _ in METRICS}
        worse = [name for key, name in METRICS[:2] if not no_worse[key]]
        also = [name for key, name in METRICS[2:] if not no_worse[key]]
        verdict = "PMF no worse" if not worse else "PMF WORSE on " + " and ".join(worse)
        if also:
            verdict += "; worse on " + " and ".join(also)
        out.append({"particle": pf["label"], "pmf": best["label"], "no_worse": no_worse, "verdict": verdict,
                    "pmf_figures": {key: best[key] for key, _ in METRICS},
                    "particle_figures": {key: pf[key] for key, _ in METRICS}})
    return out


# -- the benchmark -----------------------------------------------------------------------------------
_WORKER: dict = {}


def _worker_init(n_paths: int, max_steps: int | None) -> None:
    """Each worker process builds the same seeded searches itself (nothing is sent but two integers)."""
    world = World.default("A")
    _WORKER.update(world=world, paths=_paths(world, n_paths, max_steps))


def _worker_case(quick: bool, index: int) -> dict:
    return run_case(cases(quick)[index], _WORKER["world"], _WORKER["paths"], eval_every=EVAL_EVERY)


def _paths(world: World, n_paths: int, max_steps: int | None) -> list[tuple[str, ScriptedPath]]:
    paths = search_paths(world, n_paths)
    if max_steps is not None:  # truncated searches, for smoke tests
        paths = [(family, ScriptedPath(p.positions[:max_steps], p.velocities[:max_steps], p.features[:max_steps],
                                       p.dt)) for family, p in paths]
    return paths


def _expected_cost(case: Case) -> float:
    """Rough relative CPU cost of a case over the searches (from measured runs), for scheduling only."""
    return case.size * {"pmf": 1.0, "pmf-active": 0.15, "particle": 12.0}[case.name]


def _run_cases(quick: bool, all_cases: list[Case], world: World, paths, n_paths: int, max_steps: int | None,
               workers: int, progress: bool) -> list[dict]:
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(all_cases) * len(paths), desc="filters x paths", unit="path")
    if workers <= 1:
        results = []
        for case in all_cases:
            if bar is not None:
                bar.set_postfix_str(case.label)
            results.append(run_case(case, world, paths, eval_every=EVAL_EVERY, tick=bar.update if bar else None))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # The costliest cases first (longest-processing-time order), so that the lanes finish together.
        order = sorted(range(len(all_cases)), key=lambda i: -_expected_cost(all_cases[i]))
        results = [None] * len(all_cases)
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_worker_init, initargs=(n_paths, max_steps)) as pool:
            futures = {pool.submit(_worker_case, quick, i): i for i in order}
            for future in as_completed(futures):
                results[futures[future]] = future.result()
                if bar is not None:
                    bar.update(len(paths))
                    bar.set_postfix_str(all_cases[futures[future]].label)
    if bar is not None:
        bar.close()
    return results


def run(quick: bool = False, progress: bool = False, out_dir: Path | str | None = None, *,
        n_paths: int | None = None, max_steps: int | None = None, workers: int | None = None) -> dict:
    """Run the benchmark and save its plots in ``out_dir`` (default ``./filters-bench``).

    Parameters
    ----------
    quick : bool
        4 searches and the coarse sizes (2 cm and 1 cm grids, 1k and 10k particles), about a minute;
        otherwise 20 searches and every size.
    progress : bool
        Show a progress bar (tqdm, on stderr).
    n_paths, max_steps : int, optional
        Override the number of searches / truncate each (smoke tests).
    workers : int, optional
        Processes running the filters over the searches (default: 2 for the full run, 1 for quick).
        Per-operation costs and peers are always measured in this process, one at a time.

    Returns JSON-able figures (an infinite NLL is written as null).
    """
    started = time.perf_counter()
    world = World.default("A")
    n_paths = (4 if quick else 20) if n_paths is None else int(n_paths)
    workers = (1 if quick else min(2, os.cpu_count() or 1)) if workers is None else int(workers)
    paths = _paths(world, n_paths, max_steps)
    all_cases = cases(quick)
    results = _run_cases(quick, all_cases, world, paths, n_paths, max_steps, workers, progress)
    costs = [operation_costs(case, world, 12 if quick else 30) for case in all_cases]
    by_label = {c["label"]: c for c in costs}
    peer_rows = []
    for label in (["2 cm", "1 cm"] if quick else list(RESOLUTIONS)):
        filterpy_steps = {"2 cm": 20, "1 cm": 8, "5 mm": 3}[label]
        stonesoup_steps = {"2 cm": 3, "1 cm": 0 if quick else 2, "5 mm": 1}[label]
        peer_rows.append(peers(world, label, RESOLUTIONS[label], filterpy_steps, by_label[f"pmf {label}"],
                               stonesoup_steps))
    figures = {
        "benchmark": "filters", "quick": quick, "seed": SEED, "paths": len(paths), "workers": workers,
        "path_families": sorted({family for family, _ in paths}),
        "steps_per_path": [int(len(p.features)) for _, p in paths], "speed_m_s": SPEED, "dt_s": DT,
        "eval_every": EVAL_EVERY,
        "results": results, "operation_costs": costs, "slopes": slopes(costs, results),
        "peers": peer_rows, "equal_time": equal_time_verdicts(results),
    }
    figures["plots"] = [str(p) for p in save_plots(figures, Path("filters-bench") if out_dir is None else Path(out_dir))]
    figures["wall_time_s"] = time.perf_counter() - started
    return _json_safe(figures)


def _json_safe(value):
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def save_plots(figures: dict, out_dir: Path) -> list[Path]:
    """Time per step against size (log-log, slopes in the legend) and accuracy against time, as PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out_dir.mkdir(parents=True, exist_ok=True)
    results, costs = figures["results"], figures["operation_costs"]
    fig = Figure(figsize=(11, 4.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    for ax, unit in zip(axes, ("cells", "particles")):
        for name, marker in (("pmf", "o"), ("pmf-active", "s"), ("particle", "^")):
            rows = [c for c in costs if c["filter"] == name and c["unit"] == unit]
            steps = [r for r in results if r["filter"] == name and r["unit"] == unit]
            if not rows:
                continue
            sizes = [r["size"] for r in rows]
            full = [r["predict_ms"] + r["update_ms"] for r in rows]
            ax.loglog(sizes, full, marker + "-", label=f"{name}: full predict + update (slope {_slope(sizes, full):.2f})")
            ax.loglog([r["size"] for r in steps], [r["time_mean_ms"] for r in steps], marker + "--",
                      label=f"{name}: mean step as used (slope {_slope([r['size'] for r in steps], [r['time_mean_ms'] for r in steps]):.2f})")
        ax.set_xlabel(unit)
        ax.set_ylabel("time (ms)")
        ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("Cost against size (log-log)")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    scaling = out_dir / "filters_scaling.png"
    fig.savefig(scaling, dpi=120)

    fig = Figure(figsize=(15, 4.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    for ax, key, ylabel in ((axes[0], "map_error_median_m", "median MAP error (m)"),
                            (axes[1], "map_error_after_edge_median_m", "median MAP error after the first edge (m)"),
                            (axes[2], "nll_median", "median NLL of the truth (nats)")):
        for name, marker in (("pmf", "o"), ("pmf-active", "s"), ("particle", "^")):
            rows = [r for r in results if r["filter"] == name and r[key] is not None and np.isfinite(r[key])]
            ax.semilogx([r["time_mean_ms"] for r in rows], [r[key] for r in rows], marker + "-", label=name)
            for r in rows:
                ax.annotate(r["label"].split(" ", 1)[1], (r["time_mean_ms"], r[key]), fontsize=7)
        ax.set_xlabel("mean time per step (ms)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("Accuracy against time per step")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    accuracy = out_dir / "filters_accuracy.png"
    fig.savefig(accuracy, dpi=120)
    return [scaling, accuracy]


def _cm_or_nats(key: str, value) -> str:
    if value is None:
        return "inf"
    return f"{100 * value:.1f} cm" if key.endswith("_m") else f"{value:.2f}"


def _fmt(value, spec: str) -> str:
    return "inf" if value is None else format(value, spec)


def format_table(figures: dict) -> str:
    """The benchmark's tables as plain text."""
    lines = [f"filters over {figures['paths']} scripted searches ({', '.join(figures['path_families'])}; "
             f"{sum(figures['steps_per_path']):,} steps at {figures['speed_m_s']} m/s, dt {figures['dt_s']} s), "
             f"seed {figures['seed']}",
             "",
             f"{'filter':<18} {'size':>9} {'step ms':>22} {'MAP error cm':>28} {'NLL (nats)':>21} "
             f"{'out 2s':>7} {'rec':>4}",
             f"{'':<18} {'':>9} {'median':>7} {'p95':>7} {'mean':>6} {'median':>7} {'p95':>6} {'mean':>6} "
             f"{'edge':>6} {'median':>7} {'p95':>7} {'inf':>5} {'':>7} {'':>4}"]
    for r in figures["results"]:
        lines.append(
            f"{r['label']:<18} {r['size']:>9,} {r['time_median_ms']:>7.3f} {r['time_p95_ms']:>7.2f} "
            f"{r['time_mean_ms']:>6.2f} {100 * r['map_error_median_m']:>7.1f} {100 * r['map_error_p95_m']:>6.1f} "
            f"{100 * r['map_error_mean_m']:>6.1f} {100 * r['map_error_after_edge_median_m']:>6.1f} "
            f"{_fmt(r['nll_median'], '7.2f'):>7} {_fmt(r['nll_p95'], '7.2f'):>7} "
            f"{100 * r['zero_density_fraction']:>4.0f}% {100 * r['outside_2sigma_fraction']:>6.1f}% {r['recoveries']:>4}")
    lines += ["step = predict + update + belief as an agent runs it (CPU time); MAP 'edge' = median after the first edge "
              "contact; NLL 'inf' = steps where the truth's cell holds no mass (NLL infinite);",
              "'out 2s' = steps with the truth outside the 2-sigma region; rec = recoveries from unexplained "
              "measurements",
              "", "per-operation costs (median ms; operations on every cell / particle):",
              f"{'filter':<20} {'size':>10} {'full update':>12} {'full predict':>13} {'belief':>8} {'resample':>9}"]
    for c in figures["operation_costs"]:
        resample = f"{c['resample_ms']:>9.3f}" if "resample_ms" in c else f"{'':>9}"
        lines.append(f"{c['label']:<20} {c['size']:>10,} {c['update_ms']:>12.3f} {c['predict_ms']:>13.3f} "
                     f"{c['belief_ms']:>8.3f} {resample}")
    lines.append("")
    for name, s in figures["slopes"].items():
        lines.append(f"log-log slope of cost vs {s['unit']} ({name}): full update {s['full_update']:.2f}, "
                     f"full predict {s['full_predict']:.2f}, full predict+update {s['full_step']:.2f}; "
                     f"step as used: mean {s['step_mean']:.2f}, median {s['step_median']:.2f}")
    lines += ["", "peers on grids of the same size (median ms per step; ratio = peer / ours):",
              f"{'grid':<6} {'cells':>10} {'filterpy predict+update':>24} {'ours full':>10} {'ratio':>7} "
              f"{'stonesoup predict*':>19} {'ours full predict':>18} {'ratio':>7}"]
    for p in figures["peers"]:
        stone = (f"{p['stonesoup_predict_ms']:>19.1f} {p['ours_full_predict_ms']:>18.3f} {p['stonesoup_ratio']:>6.0f}x"
                 if "stonesoup_predict_ms" in p else f"{'(not run)':>19}")
        lines.append(f"{p['grid']:<6} {p['cells']:>10,} {p['filterpy_step_ms']:>24.2f} {p['ours_full_step_ms']:>10.3f} "
                     f"{p['filterpy_ratio']:>6.0f}x {stone}")
    lines += ["filterpy.discrete_bayes: predict(pdf, 0, 3x3x3 kernel of our diffusion) + update(same likelihood); "
              "ours full = one full shift + diffusion + update of the whole grid",
              "* Stone Soup PointMassPredictor: predict step only, with its own linear-Gaussian transition model "
              "(3 x RandomWalk, our per-step variance) on its own grid of as many points (odd counts per axis)",
              "", "at equal time per step (the best PMF configuration with a mean step time <= the particle filter's; "
              "ties within 1 mm / 0.01 nats count as no worse):"]
    for v in figures["equal_time"]:
        lines.append(f"  {v['particle']:<14} vs {v['pmf'] or '-':<16} {v['verdict']}")
        if v["pmf"] is not None:
            pair = [f"{name} {_cm_or_nats(key, v['pmf_figures'][key])} vs {_cm_or_nats(key, v['particle_figures'][key])}"
                    for key, name in METRICS]
            lines.append("      " + "; ".join(pair))
    lines.append(f"plots: {', '.join(figures['plots'])}; wall time {figures['wall_time_s']:.0f} s "
                 f"({figures['workers']} worker process(es) running the filters over the searches)")
    return "\n".join(lines)
