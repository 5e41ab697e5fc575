"""Clean-up of the streams read from a bag, and the motion and bias the imported demonstration gets.

:func:`~pbdpomdp.io.rosbag.read.import_bag` reads each topic into a :class:`Stream`, then here:

* :func:`clean_stream` drops the samples holding NaN/inf (counted) and checks that the stamps
  strictly increase (a clock that steps back is refused, named as a clock jump);
* :func:`covered_samples` keeps the wrench samples every motion stream covers (or raises, unless the
  import truncates);
* :func:`motion_at` maps poses and twists to the target frame and interpolates them at the wrench
  stamps (linear for positions and twists, slerp for orientations); without a twist it derives the
  velocities from a local quadratic fit of the poses (tricube weights over ±``smoothing`` s, a
  Savitzky–Golay filter for uneven sampling) as the fit's own slope: ẋ_t = dp̂/dt and
  ω_t = 2 vec(dq̂/dt ⊗ q̂*) (world frame) of the fit centred in the middle of the interval
  (τ_t − Δt_t, τ_t] the velocity covers (Δt_0 = Δt_1). Differencing smoothed positions at the
  wrench rate instead would amplify the tracking noise;
* :func:`sensor_bias` is the force sensor's bias: the mean wrench over the still samples of the
  first ``bias_window`` s.

Bad input raises :class:`~pbdpomdp.io.rosbag.options.BagError` naming the file.
"""
from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from pbdpomdp.io.rosbag.options import BagError

if TYPE_CHECKING:
    from pbdpomdp.io.rosbag.options import ImportOptions

__all__ = ["Stream", "clean_stream", "covered_samples", "motion_at", "sensor_bias"]

# The package's one logger (the name the CLI prints), whose records are carried back from the workers.
log = logging.getLogger(__package__)


@dataclass
class Stream:
    """One topic's samples: stamps (N,) int64 ns and values (N, d) float64 in wire order; ``dropped_nan``
    counts the samples :func:`clean_stream` removed."""

    topic: str
    msgtype: str
    stamps: np.ndarray
    values: np.ndarray
    dropped_nan: int = 0


# -- the streams -------------------------------------------------------------------------------
def seconds(value: float) -> str:
    """A duration or time in s, as said in messages: six significant digits (``60``, ``1.49``, ``1e+06``)."""
    return f"{value:.6g}"


def clean_stream(path: Path, stream: Stream, origin_ns: int | None = None) -> Stream:
    """Drop NaN samples (counted) and check that stamps strictly increase.

    A clock that jumps back is named as such, with the time t (s after ``origin_ns``, the
    demonstration's time origin; default the stream's first stamp) at which it jumps.
    """
    finite = np.all(np.isfinite(stream.values), axis=1)
    dropped = int(np.count_nonzero(~finite))
    if dropped:
        log.warning("%s: dropped %d sample(s) holding NaN/inf on %s", path, dropped, stream.topic)
    stamps, values = stream.stamps[finite], stream.values[finite]
    if len(stamps) == 0:
        raise BagError(path, f"topic {stream.topic!r}: every sample holds NaN/inf ({dropped} dropped)")
    steps = np.diff(stamps)
    origin = int(stamps[0]) if origin_ns is None else int(origin_ns)
    if np.any(steps < 0):
        i = int(np.argmax(steps < 0)) + 1
        raise BagError(path, f"clock jumps back by {seconds(-steps[i - 1] * 1e-9)} s at "
                             f"t = {seconds((stamps[i - 1] - origin) * 1e-9)} s on {stream.topic}: sample {i} is stamped "
                             f"{stamps[i] * 1e-9:.9f} s, before sample {i - 1} at {stamps[i - 1] * 1e-9:.9f} s "
                             f"({int(np.count_nonzero(steps < 0))} such step(s)); time stamps must strictly increase")
    if np.any(steps == 0):
        i = int(np.argmax(steps == 0)) + 1
        raise BagError(path, f"topic {stream.topic!r}: time stamps are not strictly increasing: sample {i} is "
                             f"stamped {stamps[i] * 1e-9:.9f} s after sample {i - 1} at {stamps[i - 1] * 1e-9:.9f} s "
                             f"({int(np.count_nonzero(steps <= 0))} such step(s))")
    return Stream(stream.topic, stream.msgtype, stamps, values, dropped)


def covered_samples(path: Path, streams: Sequence[Stream], wrench_ns: np.ndarray,
                    truncate: bool) -> tuple[np.ndarray, dict | None]:
    """Mask of the wrench samples every motion stream covers (up to 1.5 of its periods beyond its ends)."""
    keep = np.ones(len(wrench_ns), dtype=bool)
    for stream in streams:
        period = float(np.median(np.diff(stream.stamps))) if len(stream.stamps) > 1 else 0.0
        lo, hi = stream.stamps[0] - 1.5 * period, stream.stamps[-1] + 1.5 * period
        inside = (wrench_ns >= lo) & (wrench_ns <= hi)
        if not inside.all() and not truncate:
            raise BagError(
                path,
                f"motion topic {stream.topic!r} covers [{stream.stamps[0] * 1e-9:.3f}, {stream.stamps[-1] * 1e-9:.3f}] s "
                f"but the wrench runs [{wrench_ns[0] * 1e-9:.3f}, {wrench_ns[-1] * 1e-9:.3f}] s: "
                f"{int(np.count_nonzero(~inside))} of {len(wrench_ns)} wrench samples are not covered "
                "(it starts late or stops early); pass truncate=True (--truncate) to cut the demonstration to it",
            )
        keep &= inside
    if keep.all():
        return keep, None
    if not keep.any():
        raise BagError(path, "the motion and wrench streams do not overlap in time")
    first, last = int(np.argmax(keep)), len(keep) - 1 - int(np.argmax(keep[::-1]))
    keep[:] = False
    keep[first:last + 1] = True
    info = {"dropped_before": first, "dropped_after": len(keep) - 1 - last}
    log.warning("%s: motion stream does not cover the wrench stream: truncated (%d samples before, %d after)",
                path, info["dropped_before"], info["dropped_after"])
    return keep, info


# -- rotations and smoothing -------------------------------------------------------------------
def _angular_velocity(quats: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """World-frame ω (N, 3), rad/s, of unit-norm-able quaternions q (N, 4) xyzw with derivatives q̇ (N, 4)
    per s: of u = q/|q|, u̇ = (q̇ − u (u·q̇))/|q| and ω = 2 vec(u̇ ⊗ u*) = 2 (u_w u̇_v − u̇_w u_v + u_v × u̇_v)."""
    norm = np.linalg.norm(quats, axis=1, keepdims=True)
    unit = quats / norm
    rate = (rates - unit * np.einsum("ij,ij->i", unit, rates)[:, None]) / norm
    vector, scalar = unit[:, :3], unit[:, 3:]
    return 2.0 * (scalar * rate[:, :3] - rate[:, 3:] * vector + np.cross(vector, rate[:, :3]))


def _same_hemisphere(quats: np.ndarray) -> np.ndarray:
    """Flip signs so that consecutive quaternions have non-negative dot products (for averaging)."""
    out = np.array(quats, dtype=float)
    signs = np.sign(np.einsum("ij,ij->i", out[1:], out[:-1]))
    signs[signs == 0] = 1.0
    out[1:] *= np.cumprod(signs)[:, None]
    return out


def _local_quadratic(times: np.ndarray, values: np.ndarray, targets: np.ndarray,
                     half_width: float) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed values (N, d) and their time derivatives (N, d) per s at ``targets`` (N,) s, of samples
    (times (M,) s, values (M, d)).

    A weighted quadratic fit c₀ + c₁ s + c₂ s² in s = (t − τ)/h with tricube weights over |t − τ| < h
    per target τ, where h is ``half_width`` widened when needed to hold at least four samples (so
    gaps and edges are bridged): the value is c₀ and the derivative the fit's own slope at τ, c₁/h.
    With ``half_width`` 0, or fewer than 4 samples, it is linear interpolation and the slope of the
    segment holding τ (0 outside the samples, where the interpolation holds the end values).
    """
    if half_width == 0 or len(times) < 4:
        smooth = np.stack([np.interp(targets, times, v) for v in values.T], axis=1)
        slopes = np.zeros_like(smooth)
        if len(times) > 1:
            i = np.clip(np.searchsorted(times, targets, side="right"), 1, len(times) - 1)
            inside = (targets >= times[0]) & (targets <= times[-1])
            slopes[inside] = ((values[i] - values[i - 1]) / (times[i] - times[i - 1])[:, None])[inside]
        return smooth, slopes
    period = float(np.median(np.diff(times)))
    m = max(2, int(math.ceil(half_width / period)) + 1)
    centre = np.searchsorted(times, targets)
    index = np.clip(centre[:, None] + np.arange(-m, m + 1)[None, :], 0, len(times) - 1)
    offset = times[index] - targets[:, None]  # (N, 2m+1); repeated edge indices get weight 0 below
    distance = np.abs(offset)
    fourth = np.partition(distance, 3, axis=1)[:, 3]
    h = np.maximum(half_width, 1.5 * fourth)[:, None]
    weight = np.clip(1.0 - (distance / h) ** 3, 0.0, None) ** 3
    duplicate = np.zeros_like(weight, dtype=bool)
    duplicate[:, 1:] = index[:, 1:] == index[:, :-1]
    weight[duplicate] = 0.0
    s = offset / h
    basis = np.stack([np.ones_like(s), s, s * s], axis=2)  # (N, K, 3)
    normal = np.einsum("nk,nki,nkj->nij", weight, basis, basis)
    rhs = np.einsum("nk,nki,nkd->nid", weight, basis, values[index])
    coefficients = np.linalg.solve(normal + 1e-12 * np.eye(3), rhs)
    return coefficients[:, 0, :], coefficients[:, 1, :] / h


# -- motion and bias at the wrench stamps ------------------------------------------------------
def _frame_transform(options: ImportOptions) -> tuple[np.ndarray | None, np.ndarray | None]:
    if options.transform is None:
        return None, None
    return options.transform[:3, :3], options.transform[:3, 3]


def motion_at(path: Path, streams: dict[str, Stream], targets: np.ndarray, dt: np.ndarray,
              options: ImportOptions) -> dict[str, np.ndarray | None]:
    """Velocity, angular velocity, positions and orientations at the wrench stamps ``targets`` (int ns).

    Times are taken relative to each stream's first stamp in integer nanoseconds before conversion to
    seconds, so absolute (epoch) stamps lose no precision.
    """
    rotation, translation = _frame_transform(options)
    out: dict[str, np.ndarray | None] = {"position": None, "quat": None}
    if "pose" in streams:
        pose = streams["pose"]
        times = (pose.stamps - pose.stamps[0]) * 1e-9
        rel = (targets - pose.stamps[0]) * 1e-9
        positions = pose.values[:, :3]
        with np.errstate(over="ignore"):
            norms = np.linalg.norm(pose.values[:, 3:], axis=1)
        bad = ~(np.isfinite(norms) & (norms > 1e-6))
        if np.any(bad):
            raise BagError(path, f"pose topic {pose.topic!r}: {int(np.sum(bad))} orientation(s) are not valid quaternions "
                                 f"(zero or overflowing norm), the first at sample {int(np.argmax(bad))}")
        rotations = Rotation.from_quat(pose.values[:, 3:] / norms[:, None])
        if rotation is not None:
            positions = positions @ rotation.T + translation
            rotations = Rotation.from_matrix(rotation) * rotations
        clipped = np.clip(rel, times[0], times[-1])
        out["position"] = np.stack([np.interp(rel, times, positions[:, a]) for a in range(3)], axis=1)
        quats = Slerp(times, rotations)(clipped).as_quat() if len(times) > 1 else np.repeat(rotations.as_quat(), len(rel), 0)
        out["quat"] = quats
        if "twist" not in streams:
            # the slope of the local fit in the middle of the interval each velocity covers
            middle = rel - 0.5 * dt
            _, velocity = _local_quadratic(times, positions, middle, options.smoothing)
            smooth_q, rate_q = _local_quadratic(times, _same_hemisphere(rotations.as_quat()), middle, options.smoothing)
            out["velocity"], out["angular_velocity"] = velocity, _angular_velocity(smooth_q, rate_q)
    if "twist" in streams:
        twist = streams["twist"]
        times = (twist.stamps - twist.stamps[0]) * 1e-9
        rel = (targets - twist.stamps[0]) * 1e-9
        values = twist.values
        if rotation is not None:
            values = np.hstack([values[:, :3] @ rotation.T, values[:, 3:] @ rotation.T])
        inter = np.stack([np.interp(rel, times, values[:, a]) for a in range(6)], axis=1)
        out["velocity"], out["angular_velocity"] = inter[:, :3], inter[:, 3:]
    return out


def sensor_bias(path: Path, wrench: np.ndarray, time: np.ndarray, velocity: np.ndarray,
                options: ImportOptions) -> np.ndarray:
    """The force sensor's bias (6,) (N, N m): the mean ``wrench`` (T, 6) over the samples of the first
    ``bias_window`` s of ``time`` (T,) s whose speed ``|velocity|`` ((T, 3) m/s) is at most ``still_speed``."""
    window = time - time[0] <= options.bias_window
    speed = np.linalg.norm(velocity, axis=1)
    still = window & (speed <= options.still_speed)
    if not still.any():
        raise BagError(path, f"no still samples (speed <= {options.still_speed} m/s) in the first {options.bias_window} s "
                             f"to estimate the force sensor's bias (slowest there: {speed[window].min():.4f} m/s); "
                             "pass remove_bias=False (--no-bias) or a longer bias_window")
    return wrench[still].mean(axis=0)
