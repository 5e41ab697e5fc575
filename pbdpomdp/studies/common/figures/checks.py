"""Checks of the figures' inputs: each returns the input as the figure uses it, or raises a
ValueError that names the argument."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pbdpomdp.world import Box, World


def as_points(values: Any, name: str, width: int | tuple[int, ...], allow_empty: bool = False) -> np.ndarray:
    """A finite (N, width) float array (width may be a tuple of accepted widths)."""
    widths = (width,) if isinstance(width, int) else width
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric array of shape (N, {widths[0]})") from None
    if allow_empty and array.size == 0:
        return np.empty((0, widths[0]))
    if array.ndim != 2 or array.shape[1] not in widths or len(array) == 0:
        raise ValueError(f"{name} must have shape (N, {' or '.join(map(str, widths))}) with N >= 1, "
                         f"got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or inf")
    return array


def as_sample(values: Any, name: str, allow_empty: bool = True) -> np.ndarray:
    """A finite 1-D float array."""
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 1-D numeric array") from None
    if array.ndim != 1 or (len(array) == 0 and not allow_empty):
        raise ValueError(f"{name} must be a {'' if allow_empty else 'non-empty '}1-D array, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or inf")
    return array


def as_world(world: Any) -> World:
    """``world``, which must be a :class:`~pbdpomdp.world.World`."""
    if not isinstance(world, World):
        raise ValueError(f"world must be a pbdpomdp.world.World, got {type(world).__name__}")
    return world


def as_region(start_region: Box | Sequence | None) -> Box | None:
    """The start region as a Box (from a Box or (lower (3,), upper (3,)), metres), or None."""
    if start_region is None or isinstance(start_region, Box):
        return start_region
    try:
        lower, upper = start_region
        return Box(lower, upper)
    except (TypeError, ValueError) as error:
        raise ValueError(f"start_region must be a Box or (lower (3,), upper (3,)), got {start_region!r}: {error}") from None


def as_path_dict(paths: Any, name: str = "paths") -> dict[str, list[np.ndarray]]:
    """``{policy: [(T, 3) arrays]}`` from a non-empty mapping holding at least one path."""
    if not isinstance(paths, Mapping) or not paths:
        raise ValueError(f"{name} must be a non-empty mapping policy -> list of (T, 3) arrays")
    out = {}
    for policy, items in paths.items():
        if isinstance(items, np.ndarray):
            raise ValueError(f"{name}[{policy!r}] must be a list of (T, 3) arrays, not one array")
        out[str(policy)] = [as_points(p, f"{name}[{policy!r}][{i}]", 3) for i, p in enumerate(items)]
    if not any(out.values()):
        raise ValueError(f"{name} holds no path at all")
    return out
