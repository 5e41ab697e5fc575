"""The sticky mode's draws (the point-mass filter's "sticky" mode rule, :mod:`._pmf_step`): the filter's
own splitmix64 generator, whose state is a (1,) uint64 array in the filter's state (so a kernel and a
worker draw the same numbers), and a draw of a cell with probability proportional to its mass among the
cells holding at least a level. Each kernel has its NumPy twin (tests).
"""
from __future__ import annotations

import numpy as np
from numba import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


@njit(cache=True)
def uniform(rng):
    """The next uniform in [0, 1) of the splitmix64 generator whose state is ``rng[0]`` (advanced)."""
    rng[0] += _GOLDEN
    z = rng[0]
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def draw_cell(pdf, bbox, level, u, out):
    """The cell (into ``out`` (3,)) at which the cumulative mass of the cells holding at least ``level``,
    in C order over ``bbox``, passes ``u`` (in [0, 1)) times their total: a draw proportional to mass."""
    total = 0.0
    for i in range(bbox[0], bbox[1]):
        for j in range(bbox[2], bbox[3]):
            for k in range(bbox[4], bbox[5]):
                p = pdf[i, j, k]
                if p >= level and p > 0.0:
                    total += p
    target = u * total
    acc = 0.0
    for i in range(bbox[0], bbox[1]):
        for j in range(bbox[2], bbox[3]):
            for k in range(bbox[4], bbox[5]):
                p = pdf[i, j, k]
                if p >= level and p > 0.0:
                    acc += p
                    out[0], out[1], out[2] = i, j, k
                    if acc > target:
                        return


@njit(cache=True)
def first_argmax(pdf, bbox, out):
    """The first cell (C order) of ``bbox`` holding the peak mass, into ``out`` (3,)."""
    peak = -1.0
    for i in range(bbox[0], bbox[1]):
        for j in range(bbox[2], bbox[3]):
            for k in range(bbox[4], bbox[5]):
                if pdf[i, j, k] > peak:
                    peak = pdf[i, j, k]
                    out[0], out[1], out[2] = i, j, k


# -- NumPy twins (tests) ---------------------------------------------------------------------------
_MASK64 = (1 << 64) - 1


def uniform_numpy(rng):
    """Twin of :func:`uniform` in Python integers."""
    z = (int(rng[0]) + 0x9E3779B97F4A7C15) & _MASK64
    rng[0] = np.uint64(z)
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    z ^= z >> 31
    return (z >> 11) / 9007199254740992.0


def draw_cell_numpy(pdf, bbox, level, u, out):
    """Twin of :func:`draw_cell` (a cumulative sum over the eligible cells in C order)."""
    view = pdf[bbox[0]:bbox[1], bbox[2]:bbox[3], bbox[4]:bbox[5]]
    eligible = np.argwhere((view >= level) & (view > 0.0))
    mass = view[tuple(eligible.T)]
    cumulative = np.cumsum(mass)
    chosen = min(int(np.searchsorted(cumulative, u * mass.sum(), side="right")), len(mass) - 1)
    out[:] = eligible[chosen] + np.asarray(bbox)[0::2]
