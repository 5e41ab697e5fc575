"""Gaps in a bag's time: where a recording was paused or its clock stepped forward, it is split (or cut).

A bag's streams are sampled at a steady rate (the wrench at ~250 Hz, the motion capture at ~120 Hz),
with jitter. A step between two consecutive stamps of one stream is a **gap** when it is longer than
both :data:`GAP_FACTOR` (10) times the stream's median period and :data:`GAP_MIN_S` (0.5 s): a paused
recording, a dropped connection or a clock step (NTP). Jitter, dropped single messages and slow
streams stay far below it (a 250 Hz stream with a whole 0.1 s of lost messages is not split, a
120 Hz one neither; a 1 Hz stream needs a 10 s hole). Nothing must be integrated across a gap: the
velocity times the interval would move the belief by the whole pause (and an interval of 10⁶ s
makes the point-mass filter's prediction a long computation). So, as
:attr:`ImportOptions.on_gap <pbdpomdp.io.rosbag.options.ImportOptions.on_gap>` says:

* ``"split"`` (default): the demonstration is split at every gap, into one demonstration per part
  (each on the same clock as the bag, its meta saying which part it is);
* ``"cut"``: only the first part is kept;
* ``"error"``: the bag is refused with a :class:`~pbdpomdp.io.rosbag.options.BagError`.

Each bag with gaps is reported in ONE warning line naming each gap's stream, its length and the time
t (s on the demonstration's clock) at which the clock jumps. The gaps of all streams are merged: the
wrench samples inside a gap of any stream (the motion stream paused while the wrench went on) have
no motion and are dropped, counted; a part with fewer than two wrench samples is dropped too.
A clock that steps backward is an error wherever (:func:`pbdpomdp.io.rosbag.clean.clean_stream`).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pbdpomdp.io.rosbag.clean import Stream, seconds
from pbdpomdp.io.rosbag.options import BagError

__all__ = ["GAP_FACTOR", "GAP_MIN_S", "Gap", "find_gaps", "split_at_gaps"]

log = logging.getLogger(__package__)

#: A step longer than this many median periods of its stream (and than :data:`GAP_MIN_S`) is a gap.
GAP_FACTOR = 10.0
#: A step shorter than this (s) is never a gap, whatever the stream's rate.
GAP_MIN_S = 0.5


@dataclass(frozen=True)
class Gap:
    """A gap of ``topic``'s stream: from its sample stamped ``start_ns`` to the next, ``end_ns`` (int ns);
    ``period`` is the stream's median period (s)."""

    topic: str
    start_ns: int
    end_ns: int
    period: float

    @property
    def length(self) -> float:
        """The gap, s."""
        return (self.end_ns - self.start_ns) * 1e-9

    def describe(self, origin_ns: int) -> str:
        return (f"by {seconds(self.length)} s at t = {seconds((self.start_ns - origin_ns) * 1e-9)} s on {self.topic} "
                f"(its median period is {seconds(self.period)} s)")

    def to_json(self, origin_ns: int) -> dict:
        """``{"topic", "at" (s on the demonstration's clock), "length" (s)}``."""
        return {"topic": self.topic, "at": (self.start_ns - origin_ns) * 1e-9, "length": self.length}


def find_gaps(stream: Stream) -> list[Gap]:
    """The gaps of ``stream`` (whose stamps strictly increase): steps > max(GAP_FACTOR × median, GAP_MIN_S)."""
    if len(stream.stamps) < 2:
        return []
    steps = np.diff(stream.stamps)
    period_ns = float(np.median(steps))
    limit = max(GAP_FACTOR * period_ns, GAP_MIN_S * 1e9)
    return [Gap(stream.topic, int(stream.stamps[i]), int(stream.stamps[i + 1]), period_ns * 1e-9)
            for i in np.flatnonzero(steps > limit)]


def _merged(gaps: list[Gap]) -> list[tuple[int, int]]:
    """The union of the gaps' spans [start, end] (ns), in order."""
    spans: list[list[int]] = []
    for gap in sorted(gaps, key=lambda g: g.start_ns):
        if spans and gap.start_ns < spans[-1][1]:
            spans[-1][1] = max(spans[-1][1], gap.end_ns)
        else:
            spans.append([gap.start_ns, gap.end_ns])
    return [(a, b) for a, b in spans]


def _between(stream: Stream, lo: float, hi: float, *, closed_low: bool) -> Stream:
    stamps = stream.stamps
    keep = ((stamps >= lo) if closed_low else (stamps > lo)) & (stamps <= hi)
    return Stream(stream.topic, stream.msgtype, stamps[keep], stream.values[keep], stream.dropped_nan)


def split_at_gaps(path: Path, streams: dict[str, Stream], origin_ns: int,
                  on_gap: str) -> tuple[list[dict[str, Stream]], dict | None]:
    """The streams of each part of the bag between its gaps, and the record of the gaps (None: no gap).

    ``streams`` by role (``"wrench"`` is the clock); ``origin_ns`` the demonstration's time origin.
    Part k's wrench samples lie between the end of gap k − 1 and the start of gap k (merged over the
    streams); its motion streams reach to the middle of those gaps, so that a motion stream that
    went on while the wrench paused still covers the part's ends. The record
    ``{"gaps": [...], "on_gap", "parts", "dropped_samples"}`` goes into each part's meta.
    """
    gaps = [gap for stream in streams.values() for gap in find_gaps(stream)]
    if not gaps:
        return [streams], None
    gaps.sort(key=lambda g: (g.start_ns, g.topic))
    said = ", ".join(gap.describe(origin_ns) for gap in gaps)
    if on_gap == "error":
        raise BagError(path, f"clock jumps forward {said}; pass on_gap='split' or 'cut' (--on-gap split|cut) "
                             "to import the parts")
    spans = _merged(gaps)
    ends = [-np.inf] + [b for _, b in spans]
    starts = [a for a, _ in spans] + [np.inf]
    middles = [-np.inf] + [(a + b) / 2 for a, b in spans] + [np.inf]
    wrench = streams["wrench"]
    parts = []
    for k in range(len(spans) + 1):
        part = {role: _between(s, middles[k], middles[k + 1], closed_low=False) for role, s in streams.items()}
        part["wrench"] = _between(wrench, ends[k], starts[k], closed_low=True)
        if len(part["wrench"].stamps) >= 2:
            parts.append(part)
    if not parts:
        raise BagError(path, f"clock jumps forward {said}, and no part between the gaps holds two wrench samples")
    found = len(parts)
    if on_gap == "cut":
        parts = parts[:1]
        done = f"cut there: kept the first part, {len(parts[0]['wrench'].stamps)} of {len(wrench.stamps)} wrench samples"
    elif found > 1:
        done = f"split into {found} demonstrations"
    else:  # the other parts hold no wrench sample (only a motion stream's clock stepped)
        done = f"only one part holds wrench samples: kept it, {len(parts[0]['wrench'].stamps)} of {len(wrench.stamps)}"
    dropped = len(wrench.stamps) - sum(len(p["wrench"].stamps) for p in parts)
    if dropped and on_gap != "cut":
        done += f" ({dropped} wrench sample(s) inside the gaps or in parts of one sample dropped)"
    log.warning("%s: clock jumps forward %s: %s", path, said, done)
    record = {"gaps": [gap.to_json(origin_ns) for gap in gaps], "on_gap": on_gap, "parts": found,
              "dropped_samples": int(dropped)}
    return parts, record
