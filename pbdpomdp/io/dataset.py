"""Demonstrations and demonstration sets: arrays plus JSON metadata in one ``.npz`` file, never pickle.

One demonstration of the search task is the recorded sequence (§4.3, "Belief state")

    D^[i] = {ẋ_{1:T}, ω_{1:T}, φ_{1:T}, b_{1:T}}

of measured linear velocity ẋ (m/s) and angular velocity ω (rad/s) of the plug (motion capture), raw
wrench φ = [F, τ] (N, N m, the force the environment exerts on the plug, wall frame) and belief
b_t = [x̂_t^MAP, H_t] (m, nats), together with the contact feature ỹ_t = h(φ_t) (an int code 0..31,
:func:`pbdpomdp.world.feature_from_wrench`), and — for simulated demonstrations only — the true plug
position. The beliefs are not recorded but inferred (§4.3): the teacher's initial belief is uniform over
the start region and every later belief follows from the recorded velocities and features by the
Bayes filter recursion

    p(x_t | ỹ_{0:t}, ẋ_{0:t}) ∝ p(ỹ_t | x_t) ∫ p(x_t | x_{t−1}, ẋ_t) p(x_{t−1} | ỹ_{0:t−1}, ẋ_{0:t−1}) dx_{t−1},

which :meth:`Demonstration.with_beliefs` / :meth:`DemoSet.with_beliefs` replay with any
:class:`~pbdpomdp.estimation.base.Filter`: ``reset(prior)``, then for every sample t
``predict(ẋ_t, Δt_t)``, ``update(ỹ_t)`` and ``b_t = belief().as_vector()``.

File format (``FORMAT_VERSION`` 1), one ``.npz`` written with :func:`numpy.savez_compressed`:

* ``time`` (ΣT,), ``velocity`` (ΣT, 3), ``angular_velocity`` (ΣT, 3), ``wrench`` (ΣT, 6), ``feature``
  (ΣT,) int64: the demonstrations' arrays concatenated; ``offsets`` (N + 1,) int64 the start of each
  demonstration (``offsets[-1] == ΣT``);
* ``belief`` (ΣT_b, 4) and ``true_position`` (ΣT_p, 3): concatenated over the demonstrations that have
  them, in order (which ones do is in the metadata);
* ``metadata``: a uint8 array holding UTF-8 JSON ``{"format": "pbdpomdp.DemoSet", "version": 1,
  "meta": {...}, "demos": [{"length", "meta", "edge_at", "connected_at", "has_belief",
  "has_true_position"}, ...]}``.

It is read with ``allow_pickle=False``; saving is atomic (:mod:`pbdpomdp._atomic`: a unique temporary
file in the same directory, then :func:`os.replace`), so a crash never leaves a half-written file
under the target name; a symlink at the target is refused, and the file gets the umask's mode.
"""
from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from pbdpomdp._atomic import open_atomic
from pbdpomdp._npz import load_npz
from pbdpomdp.estimation.base import Filter
from pbdpomdp.world import Box

__all__ = ["Demonstration", "DemoSet", "DEFAULT_PRIOR", "FORMAT_NAME", "FORMAT_VERSION"]

log = logging.getLogger(__name__)

#: Identifies the JSON member of a DemoSet file.
FORMAT_NAME = "pbdpomdp.DemoSet"
#: Version of the file layout written by :meth:`DemoSet.save`; :meth:`DemoSet.load` reads only this one.
FORMAT_VERSION = 1
#: The teachers' start region, the prior of the belief replay (wall frame, metres;
#: docs/architecture.md, "Task defaults").
DEFAULT_PRIOR = Box([0.40, -0.40, 0.05], [0.50, 0.40, 0.20])

_FIELDS = ("time", "velocity", "angular_velocity", "wrench", "feature")
_OPTIONAL = {"belief": 4, "true_position": 3}
_WIDTHS = {"velocity": 3, "angular_velocity": 3, "wrench": 6}


def _builtin(value: Any) -> Any:
    """NumPy scalars and arrays as Python numbers and lists (for metadata made with NumPy)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"Object of type {type(value).__name__} is not JSON serializable")


def _json_copy(value: Any, name: str) -> Any:
    """A deep copy of ``value`` through JSON (NumPy scalars/arrays become numbers/lists); ValueError
    naming ``name`` if it is not JSON-able."""
    try:
        return json.loads(json.dumps(value, allow_nan=False, default=_builtin))
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be JSON-able (str/int/float/bool/None, lists, dicts): {error}") from None


def _frozen(array: Any, name: str, width: int | None, length: int | None, dtype: type = float) -> np.ndarray:
    """A read-only copy of ``array`` with shape (length,) or (length, width), finite values."""
    try:
        out = np.array(array, dtype=dtype)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a numeric array: {error}") from None
    expected = (length,) if width is None else (length, width)
    shape_ok = out.ndim == len(expected) and (width is None or out.shape[1] == width)
    if not shape_ok or (length is not None and out.shape[0] != length):
        shown = tuple("T" if n is None else n for n in expected)
        raise ValueError(f"{name} must have shape {shown} (T = len(time)), got {out.shape}")
    if dtype is float and not np.all(np.isfinite(out)):
        bad = int(np.count_nonzero(~np.isfinite(out).reshape(len(out), -1).all(axis=1)))
        raise ValueError(f"{name} contains NaN or inf in {bad} sample(s)")
    out.setflags(write=False)
    return out


def _index(value: Any, name: str, length: int) -> int | None:
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be a sample index (int) or None, got {value!r}")
    if not 0 <= int(value) < length:
        raise ValueError(f"{name} must be in [0, {length}), got {value}")
    return int(value)


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One recorded (or simulated) search trial, sampled at T instants.

    Attributes
    ----------
    time : (T,) array
        Sample times, s, strictly increasing.
    velocity : (T, 3) array
        Measured linear velocity ẋ of the plug centre, m/s, wall frame (over the interval ending at
        each sample).
    angular_velocity : (T, 3) array
        Measured angular velocity ω, rad/s.
    wrench : (T, 6) array
        φ = [F_x, F_y, F_z, τ_x, τ_y, τ_z], the environment's force (N) and torque (N m) on the plug.
    feature : (T,) int64 array
        Contact feature codes ỹ in 0..31 (normally ``feature_from_wrench(wrench)``).
    belief : (T, 4) array or None
        Beliefs b = [x̂^MAP (m), H (nats)] after each sample; None until computed.
    true_position : (T, 3) array or None
        True plug centre, m, wall frame (simulation only; never an input of a policy).
    meta : dict
        JSON-able metadata: ``teacher`` int, ``group`` "A"|"B", ``socket`` "A"|"B"|"C", ``trial`` int,
        ``success`` bool, ``source`` str, and anything else. Stored as a deep copy.
    edge_at : int or None
        Index of the first contact with the socket's edge (end of the search phase).
    connected_at : int or None
        Index of the connection.

    All arrays are read-only copies. Equality (``==``) compares every field exactly.
    """

    time: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    wrench: np.ndarray
    feature: np.ndarray
    belief: np.ndarray | None = None
    true_position: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    edge_at: int | None = None
    connected_at: int | None = None

    def __post_init__(self) -> None:
        time = _frozen(self.time, "time", None, None)
        length = len(time)
        if length == 0:
            raise ValueError("time must hold at least one sample, got an empty array")
        steps = np.diff(time)
        if np.any(steps <= 0):
            first = int(np.argmax(steps <= 0)) + 1
            raise ValueError(
                f"time must be strictly increasing; sample {first} ({time[first]!r} s) does not follow "
                f"sample {first - 1} ({time[first - 1]!r} s)"
            )
        set_ = object.__setattr__
        set_(self, "time", time)
        for name, width in _WIDTHS.items():
            set_(self, name, _frozen(getattr(self, name), name, width, length))
        feature = np.asarray(self.feature)
        if feature.dtype.kind not in "iu" and not (feature.dtype.kind == "f" and np.all(feature == np.round(feature))):
            raise ValueError(f"feature must hold integer codes 0..31, got dtype {feature.dtype}")
        feature = _frozen(feature, "feature", None, length, dtype=np.int64)
        if np.any((feature < 0) | (feature > 31)):
            raise ValueError(f"feature codes must be in 0..31, got values in [{feature.min()}, {feature.max()}]")
        set_(self, "feature", feature)
        for name, width in _OPTIONAL.items():
            if getattr(self, name) is not None:
                set_(self, name, _frozen(getattr(self, name), name, width, length))
        if not isinstance(self.meta, Mapping):
            raise ValueError(f"meta must be a dict, got {type(self.meta).__name__}")
        set_(self, "meta", _json_copy(dict(self.meta), "meta"))
        set_(self, "edge_at", _index(self.edge_at, "edge_at", length))
        set_(self, "connected_at", _index(self.connected_at, "connected_at", length))

    # -- views ---------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.time)

    @property
    def duration(self) -> float:
        """time[-1] − time[0], s."""
        return float(self.time[-1] - self.time[0])

    def intervals(self) -> np.ndarray:
        """Δt (T,) in s, the interval each velocity sample covers: Δt_t = time_t − time_{t−1}.

        The first sample's interval is taken equal to the second's (0 for a one-sample demonstration).
        """
        dt = np.empty(len(self))
        dt[1:] = np.diff(self.time)
        dt[0] = dt[1] if len(self) > 1 else 0.0
        return dt

    def replace(self, **changes: Any) -> "Demonstration":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Demonstration):
            return NotImplemented
        for name in _FIELDS + tuple(_OPTIONAL):
            a, b = getattr(self, name), getattr(other, name)
            if (a is None) != (b is None) or (a is not None and not np.array_equal(a, b)):
                return False
        return (self.meta, self.edge_at, self.connected_at) == (other.meta, other.edge_at, other.connected_at)

    __hash__ = None  # type: ignore[assignment]  # arrays: not hashable

    # -- beliefs -------------------------------------------------------------------------------
    def with_beliefs(self, filter: Filter, *, prior: Box | np.ndarray | None = None,
                     rng: np.random.Generator | None = None) -> "Demonstration":
        """This demonstration with ``belief`` recomputed by replaying ``filter`` over it (§4.3).

        Parameters
        ----------
        filter : Filter
            Reset with ``prior``; then per sample ``predict(velocity_t, Δt_t)`` (see :meth:`intervals`),
            ``update(feature_t)`` and ``belief().as_vector()``.
        prior : Box or pdf array, optional
            Default :data:`DEFAULT_PRIOR` (the start region).
        rng : numpy Generator, optional
            Passed to ``filter.reset`` (default ``np.random.default_rng(0)``).
        """
        if not isinstance(filter, Filter):
            raise ValueError(f"filter must implement the Filter protocol, got {type(filter).__name__}")
        filter.reset(DEFAULT_PRIOR if prior is None else prior, np.random.default_rng(0) if rng is None else rng)
        intervals = self.intervals()
        replay = getattr(filter, "replay", None)
        if callable(replay) and np.all(np.isfinite(intervals)):
            beliefs = replay(self.velocity, intervals, self.feature)  # the filter's own kernel loop, if any
            if beliefs is not None:
                return replace(self, belief=np.asarray(beliefs, dtype=float).reshape(len(self), 4))
        beliefs = np.empty((len(self), 4))
        for t, (velocity, dt, feature) in enumerate(zip(self.velocity, intervals, self.feature)):
            filter.predict(velocity, float(dt))
            filter.update(int(feature))
            beliefs[t] = filter.belief().as_vector()
        return replace(self, belief=beliefs)


_PARALLEL_REPLAY_SAMPLES = 100_000


def _replay(pairs: list[tuple[Demonstration, np.random.SeedSequence]], build: Callable[[Demonstration], Filter],
            prior: Box | np.ndarray | None) -> list[Demonstration]:
    """Each demonstration of ``pairs`` with beliefs replayed by ``build(demo)`` from its own seed."""
    return [demo.with_beliefs(build(demo), prior=prior, rng=np.random.default_rng(s)) for demo, s in pairs]


def _check_filter_source(source: Any) -> Callable[["Demonstration"], Filter]:
    if isinstance(source, Filter):
        return lambda demo: source
    if callable(source):
        def build(demo: Demonstration) -> Filter:
            made = source(demo)
            if not isinstance(made, Filter):
                raise ValueError(f"filter factory must return a Filter, got {type(made).__name__}")
            return made
        return build
    raise ValueError(f"filter must be a Filter or a callable demo -> Filter, got {type(source).__name__}")


def _matches(value: Any, wanted: Any) -> bool:
    if isinstance(wanted, (list, tuple, set, frozenset)):
        return value in wanted
    return value == wanted


class DemoSet(Sequence):
    """An immutable sequence of :class:`Demonstration` with set-level metadata.

    Parameters
    ----------
    demos : iterable of Demonstration
    meta : dict, optional
        JSON-able metadata of the whole set (e.g. how it was made: seed, world, package version).
    """

    def __init__(self, demos: Iterable[Demonstration] = (), meta: Mapping | None = None) -> None:
        demos = tuple(demos)
        for i, demo in enumerate(demos):
            if not isinstance(demo, Demonstration):
                raise ValueError(f"demos[{i}] must be a Demonstration, got {type(demo).__name__}")
        self._demos = demos
        self._meta = _json_copy(dict(meta or {}), "meta")

    @property
    def meta(self) -> dict:
        """Set-level metadata (a copy)."""
        return _json_copy(self._meta, "meta")

    @property
    def demos(self) -> tuple[Demonstration, ...]:
        return self._demos

    def __len__(self) -> int:
        return len(self._demos)

    def __iter__(self) -> Iterator[Demonstration]:
        return iter(self._demos)

    def __getitem__(self, index: int | slice | Sequence[int]) -> Demonstration | "DemoSet":
        """An int gives a Demonstration; a slice or a sequence of ints gives a DemoSet."""
        if isinstance(index, slice):
            return DemoSet(self._demos[index], self._meta)
        if isinstance(index, (int, np.integer)) and not isinstance(index, (bool, np.bool_)):
            return self._demos[index]
        indices = np.asarray(index)
        if indices.ndim != 1 or indices.dtype.kind not in "iu":
            raise TypeError(f"DemoSet index must be an int, a slice or a sequence of ints, got {index!r}")
        return DemoSet([self._demos[int(i)] for i in indices], self._meta)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DemoSet):
            return NotImplemented
        return self._meta == other._meta and self._demos == other._demos

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"DemoSet({len(self)} demonstrations, {self.total_samples} samples, meta keys {sorted(self._meta)})"

    @property
    def total_samples(self) -> int:
        """Σ T over the demonstrations."""
        return sum(len(d) for d in self._demos)

    # -- queries -------------------------------------------------------------------------------
    def select(self, where: Callable[[Demonstration], bool] | None = None, **filters: Any) -> "DemoSet":
        """The demonstrations whose ``meta[key]`` equals each value (or is in it, for a list/tuple/set).

        ``select(socket="A", success=True)``, ``select(teacher=[1, 2])``; a demonstration without the
        key does not match. ``where`` is an optional extra predicate.
        """
        kept = [
            demo for demo in self._demos
            if all(key in demo.meta and _matches(demo.meta[key], wanted) for key, wanted in filters.items())
            and (where is None or where(demo))
        ]
        return DemoSet(kept, self._meta)

    def with_beliefs(self, filter: Filter | Callable[[Demonstration], Filter], *,
                     prior: Box | np.ndarray | None = None, seed: int = 0, n_jobs: int = 1) -> "DemoSet":
        """Every demonstration with its beliefs recomputed (see :meth:`Demonstration.with_beliefs`).

        Parameters
        ----------
        filter : Filter or callable Demonstration -> Filter
            One filter reused (reset for each demonstration), or a factory called per demonstration
            (e.g. ``lambda d: PointMassFilter(World.default(d.meta["socket"]))``).
        prior : Box or pdf, optional
            Default :data:`DEFAULT_PRIOR`.
        seed : int
            Demonstration i resets its filter with ``default_rng(SeedSequence(seed).spawn(N)[i])``.
        n_jobs : int
            Worker processes (joblib); each replays an interleaved share of the demonstrations with
            its own copy of ``filter`` (sets under 100,000 samples, ~10 s of PMF replay, stay in this
            process: starting workers costs more). The result does not depend on it (each
            demonstration is replayed from a reset filter with its own seed).
        """
        build = _check_filter_source(filter)
        if not (isinstance(n_jobs, (int, np.integer)) and n_jobs >= 1):
            raise ValueError(f"n_jobs must be a positive int, got {n_jobs!r}")
        seeds = np.random.SeedSequence(seed).spawn(len(self))
        pairs = list(zip(self._demos, seeds))
        if n_jobs == 1 or sum(len(d) for d in self._demos) < _PARALLEL_REPLAY_SAMPLES:
            return DemoSet(_replay(pairs, build, prior), self._meta)
        from joblib import Parallel, delayed

        shares = [pairs[i::n_jobs] for i in range(min(n_jobs, len(pairs)))]  # interleaved: long and short mix
        done = Parallel(n_jobs=len(shares))(delayed(_replay)(share, build, prior) for share in shares)
        demos = [None] * len(pairs)
        for i, share in enumerate(done):
            demos[i::len(shares)] = share
        return DemoSet(demos, self._meta)

    @classmethod
    def concatenate(cls, sets: Iterable["DemoSet"], meta: Mapping | None = None) -> "DemoSet":
        """All demonstrations of ``sets`` in order. The meta is ``meta`` if given, else the sets' common
        meta when they agree, else ``{"parts": [each set's meta]}``."""
        sets = list(sets)
        for i, s in enumerate(sets):
            if not isinstance(s, DemoSet):
                raise ValueError(f"sets[{i}] must be a DemoSet, got {type(s).__name__}")
        if meta is None:
            metas = [s._meta for s in sets]
            meta = metas[0] if metas and all(m == metas[0] for m in metas) else {"parts": metas}
        return cls([d for s in sets for d in s], meta)

    # -- persistence ---------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write the set to ``path`` as one compressed ``.npz`` (format in the module docstring), atomically.

        Returns the path written.
        """
        path = Path(path)
        if not path.parent.is_dir():
            raise FileNotFoundError(f"cannot save DemoSet to {path}: directory {path.parent} does not exist")
        lengths = np.array([len(d) for d in self._demos], dtype=np.int64)
        arrays: dict[str, np.ndarray] = {"offsets": np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)}
        for name, width in [("time", None), *_WIDTHS.items(), ("feature", None)]:
            empty = np.zeros((0,) if width is None else (0, width), dtype=np.int64 if name == "feature" else float)
            arrays[name] = np.concatenate([getattr(d, name) for d in self._demos] or [empty])
        for name, width in _OPTIONAL.items():
            parts = [getattr(d, name) for d in self._demos if getattr(d, name) is not None]
            arrays[name] = np.concatenate(parts) if parts else np.zeros((0, width))
        header = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "meta": self._meta,
            "demos": [
                {
                    "length": len(d),
                    "meta": d.meta,
                    "edge_at": d.edge_at,
                    "connected_at": d.connected_at,
                    "has_belief": d.belief is not None,
                    "has_true_position": d.true_position is not None,
                }
                for d in self._demos
            ],
        }
        arrays["metadata"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
        with open_atomic(path, mkdir=False) as stream:
            np.savez_compressed(stream, **arrays)
        log.debug("saved %d demonstrations (%d samples) to %s", len(self), int(lengths.sum()), path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "DemoSet":
        """Read a set written by :meth:`save` (``allow_pickle=False``).

        Raises
        ------
        FileNotFoundError
            ``path`` does not exist.
        ValueError
            The file is not a DemoSet (corrupt, truncated, not an ``.npz``, no metadata member), has
            another format version, or its arrays disagree with its metadata. The message names the file.
        """
        path = Path(path)
        members = load_npz(path, "DemoSet file")  # a renamed .npy, text or a damaged zip: one clear line
        if "metadata" not in members:
            raise ValueError(f"{path} is not a DemoSet file: no 'metadata' member (members: {sorted(members)})")
        try:
            header = json.loads(members.pop("metadata").astype(np.uint8).tobytes().decode("utf-8"))
        except (ValueError, UnicodeDecodeError) as error:
            raise ValueError(f"{path}: the metadata member is not valid JSON: {error}") from None
        if not isinstance(header, dict) or header.get("format") != FORMAT_NAME:
            found = header.get("format") if isinstance(header, dict) else type(header).__name__
            raise ValueError(f"{path} is not a DemoSet file (format {found!r}, expected {FORMAT_NAME!r})")
        if header.get("version") != FORMAT_VERSION:
            raise ValueError(
                f"{path} has DemoSet format version {header.get('version')!r}; this pbdpomdp reads version "
                f"{FORMAT_VERSION} only"
            )
        try:
            return cls._from_members(members, header)
        except (KeyError, TypeError, ValueError, OverflowError) as error:  # OverflowError: a length beyond int64
            raise ValueError(f"{path}: inconsistent DemoSet file: {error}") from None

    @classmethod
    def _from_members(cls, members: dict[str, np.ndarray], header: dict) -> "DemoSet":
        missing = [n for n in ("offsets", *_FIELDS, *_OPTIONAL) if n not in members]
        if missing:
            raise ValueError(f"missing array(s) {missing}")
        entries = header["demos"]
        lengths = np.array([int(e["length"]) for e in entries], dtype=np.int64)
        offsets = members["offsets"]
        expected = np.concatenate([[0], np.cumsum(lengths)])
        if offsets.shape != expected.shape or not np.array_equal(offsets, expected):
            raise ValueError(f"offsets {offsets.tolist()[:8]}... disagree with the demonstration lengths")
        total = int(expected[-1])
        for name in _FIELDS:
            if len(members[name]) != total:
                raise ValueError(f"array {name!r} has {len(members[name])} rows, the demonstrations {total}")
        cursors = {name: 0 for name in _OPTIONAL}
        for name in _OPTIONAL:
            needed = int(sum(n for n, e in zip(lengths, entries) if e[f"has_{name}"]))
            if len(members[name]) != needed:
                raise ValueError(f"array {name!r} has {len(members[name])} rows, the metadata {needed}")
        demos = []
        for i, (entry, start) in enumerate(zip(entries, expected[:-1])):
            stop = start + lengths[i]
            optional = {}
            for name in _OPTIONAL:
                if entry[f"has_{name}"]:
                    optional[name] = members[name][cursors[name]:cursors[name] + lengths[i]]
                    cursors[name] += lengths[i]
                else:
                    optional[name] = None
            try:
                demos.append(Demonstration(
                    **{name: members[name][start:stop] for name in _FIELDS}, **optional,
                    meta=entry["meta"], edge_at=entry["edge_at"], connected_at=entry["connected_at"],
                ))
            except ValueError as error:
                raise ValueError(f"demonstration {i}: {error}") from None
        return cls(demos, header.get("meta", {}))
