"""`pbdpomdp bench pmf`: time per predict + update of the point-mass filter against its peers.

On the standard grid (1 cm, 247,500 cells) and the fine grid (5 mm, 1.98 M cells), measured in one
run on the same grid with the same motion kernel and the same likelihood table:

* ours, as used — :class:`PointMassFilter` with its defaults along the scripted search of
  :func:`pbdpomdp.estimation.scripted.standard_script` (repeated readings skipped, motion noise
  batched: most steps only carry the sub-cell offset);
* ours, every step — the same filter applying the measurement and the diffusion at every step
  (``measurement_length=0``, ``noise_batch=0``): the cost of the full operations;
* ``filterpy.discrete_bayes`` — ``predict(pdf, 0, kernel)`` with our 7-point diffusion stencil as a
  3 × 3 × 3 kernel (its ``scipy.ndimage.convolve``), then ``update(likelihood, prior)``;
* a ``scipy.ndimage`` separable pipeline — three ``correlate1d`` passes of [a, 1 − 2a, a], multiply,
  normalise.

The peers are given the same work but none of our structure (no sub-cell carry, no blocking by
solids, no skipping), which is what one would write with them.
"""
from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from scipy import ndimage

from pbdpomdp.estimation import Grid, PointMassFilter
from pbdpomdp.estimation.scripted import run_script, standard_script
from pbdpomdp.world import Box, World

PRIOR = Box([0.40, -0.40, 0.05], [0.50, 0.40, 0.20])


def _time_steps(step: Callable[[int], None], n: int) -> np.ndarray:
    step(0)  # warm-up (numba compilation, caches)
    times = np.empty(n)
    for i in range(n):
        start = time.perf_counter()
        step(i)
        times[i] = time.perf_counter() - start
    return times


def _summary(times: np.ndarray) -> dict:
    return {"median_ms": float(np.median(times) * 1e3), "p95_ms": float(np.percentile(times, 95) * 1e3),
            "steps": int(len(times))}


def _stencil(a: float) -> np.ndarray:
    kernel = np.zeros((3, 3, 3))
    kernel[1, 1, 1] = 1.0 - 6.0 * a
    for axis in range(3):
        for side in (0, 2):
            index = [1, 1, 1]
            index[axis] = side
            kernel[tuple(index)] = a
    return kernel


def bench_grid(grid: Grid, name: str, steps: int, peer_steps: int, world: World) -> dict:
    """Figures for one grid."""
    start, moves = standard_script()
    path = run_script(world, start, moves)
    n = min(steps, len(path.features) - 1)

    def as_used(filt: PointMassFilter) -> Callable[[int], None]:
        def step(i: int) -> None:
            filt.predict(path.velocities[i], path.dt)
            filt.update(int(path.features[i]))
        return step

    default = PointMassFilter(world, grid)
    default.reset(PRIOR, None)
    used = _time_steps(as_used(default), n)
    full = PointMassFilter(world, grid, measurement_length=0.0, noise_batch=0.0)
    full.reset(PRIOR, None)
    every = _time_steps(as_used(full), n)

    # The per-step diffusion our filter applies (variance q·|v dt| per axis), as a peer kernel.
    speed_step = 0.05 * path.dt
    a = 0.5 * default.motion.variance(np.array([speed_step, 0, 0])) / grid.resolution**2
    kernel = _stencil(a)
    likelihood = np.array(default.cells_.for_feature(0))
    pdf0 = np.array(default.pdf)

    from filterpy import discrete_bayes

    state = {"pdf": pdf0.copy()}

    def filterpy_step(i: int) -> None:
        prior = discrete_bayes.predict(state["pdf"], 0, kernel, mode="constant")
        state["pdf"] = discrete_bayes.update(likelihood, prior)

    peer_filterpy = _time_steps(filterpy_step, peer_steps)
    state["pdf"] = pdf0.copy()
    taps = np.array([a, 1.0 - 2.0 * a, a])

    def ndimage_step(i: int) -> None:
        p = state["pdf"]
        for axis in range(3):
            p = ndimage.correlate1d(p, taps, axis=axis, mode="constant")
        p *= likelihood
        state["pdf"] = p / p.sum()

    peer_ndimage = _time_steps(ndimage_step, peer_steps)
    figures = {
        "grid": name, "cells": grid.size, "resolution_m": grid.resolution,
        "ours_as_used": _summary(used), "ours_every_step": _summary(every),
        "filterpy_discrete_bayes": _summary(peer_filterpy), "scipy_ndimage_separable": _summary(peer_ndimage),
        "recoveries": int(default.recoveries_),
    }
    for peer in ("filterpy_discrete_bayes", "scipy_ndimage_separable"):
        figures[f"speedup_vs_{peer}"] = {
            "as_used": figures[peer]["median_ms"] / figures["ours_as_used"]["median_ms"],
            "every_step": figures[peer]["median_ms"] / figures["ours_every_step"]["median_ms"],
        }
    return figures


def run(quick: bool = False, progress: bool = False) -> dict:
    """Run the benchmark; ``quick`` uses fewer steps, ``progress`` shows a progress bar (tqdm, on stderr).

    Returns JSON-able figures (:func:`format_table` turns them into text).
    """
    world = World.default("A")
    grids = [(Grid.standard(), "standard 1 cm", 400 if quick else 1400, 20 if quick else 60),
             (Grid.fine(), "fine 5 mm", 150 if quick else 600, 4 if quick else 12)]
    from tqdm import tqdm

    results = []
    bar = tqdm(grids, desc="pmf bench", unit="grid", disable=not progress)  # on stderr
    for grid, name, steps, peer_steps in bar:
        bar.set_postfix_str(f"the {name} grid ({grid.size:,} cells)")
        results.append(bench_grid(grid, name, steps, peer_steps, world))
    return {"benchmark": "pmf", "quick": quick, "grids": results}


def format_table(figures: dict) -> str:
    """A plain-text table of :func:`run`'s figures."""
    lines = [f"{'grid':<14} {'cells':>10}  {'method':<34} {'median ms':>10} {'p95 ms':>9} {'speed-up':>9}"]
    for g in figures["grids"]:
        rows = [("ours, as used", "ours_as_used", None),
                ("ours, every step", "ours_every_step", None),
                ("filterpy.discrete_bayes", "filterpy_discrete_bayes", "speedup_vs_filterpy_discrete_bayes"),
                ("scipy.ndimage separable", "scipy_ndimage_separable", "speedup_vs_scipy_ndimage_separable")]
        for label, key, ratio in rows:
            r = g[key]
            speed = "" if ratio is None else f"{g[ratio]['as_used']:.0f}x/{g[ratio]['every_step']:.1f}x"
            lines.append(f"{g['grid']:<14} {g['cells']:>10,}  {label:<34} {r['median_ms']:>10.4f} {r['p95_ms']:>9.3f} {speed:>9}")
    lines.append("speed-up = peer median / ours (as used / every step)")
    return "\n".join(lines)
