"""Run many independent rollouts in parallel — joblib processes locally, or a Dask cluster — reproducibly
and resumably.

* Every task has a key (study, condition, policy, index); its random generator is seeded from
  ``np.random.SeedSequence`` with entropy derived from the study seed and the key, so a result does
  not depend on the number or kind of workers, nor on the order they finish in.
* Each finished task is written atomically (a temporary file, then ``os.replace``) into the store
  folder as ``<key>.json`` as soon as it arrives; a rerun with the same store loads those and runs
  only the rest, so an interrupted study resumes where it stopped and loses nothing finished.
* Each such file carries a SHA-256 checksum of its key, its result and the store's set-up (manifest
  and seed). On resume a file that is unreadable, truncated, not a rollout record, without a
  checksum (written before checksums), of another task or set-up, or edited (checksum mismatch) is
  never used: one warning names it and why, it is recomputed, and :attr:`Runner.summary` counts it.
* A store remembers the package version and the study config in ``manifest.json``; reusing it for
  another version or config is refused (results of two set-ups are never mixed). It also lists the
  provenance (:mod:`.provenance`: commit, libraries, CPU, numba target) of each run that wrote into
  it; resuming it under other provenance is allowed, with a warning and :attr:`Runner.resumed_from`.
* A store is locked (:mod:`.store_lock`) while a runner uses it: a second process is refused at once
  with :class:`~.store_lock.FolderInUse`; a lock left by a killed run is taken over with a note.
"""
from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pbdpomdp import __version__
from pbdpomdp._atomic import make_dirs, write_text
from pbdpomdp.studies.common import provenance
from pbdpomdp.studies.common.store_lock import FolderInUse, FolderLock

__all__ = ["Task", "Runner", "RunSummary", "seed_sequence", "key_name", "StoreMismatch", "FolderInUse"]

log = logging.getLogger(__name__)

MANIFEST = "manifest.json"


class StoreMismatch(ValueError):
    """A results folder made by another package version or another config."""


@dataclass
class RunSummary:
    """What one :meth:`Runner.run` did: ``loaded`` results read back from the store, ``computed``
    tasks run, and ``rejected`` {file: reason} store files not trusted (and so recomputed)."""

    total: int = 0
    loaded: int = 0
    computed: int = 0
    rejected: dict[str, str] = field(default_factory=dict)

    def __str__(self) -> str:
        text = f"{self.total} tasks: {self.loaded} loaded from the store, {self.computed} computed"
        if self.rejected:
            text += f", of which {len(self.rejected)} replaced an untrusted rollout file"
        return text


def _checksum(store: str, key: list, result: Any) -> str:
    """SHA-256 (hex) of a rollout record: its store set-up, key and result as JSON text.

    ``json.dumps`` gives the same text for a value and for what ``json.loads`` reads back of it (key
    order and float digits are kept), so the writer and a later reader hash the same bytes."""
    return hashlib.sha256(json.dumps({"store": store, "key": key, "result": result}).encode()).hexdigest()


@dataclass(frozen=True)
class Task:
    """One unit of work: ``function(params, rng) -> dict`` (a module-level function, JSON-able result)."""

    key: tuple[str, ...]
    function: Callable[[dict, np.random.Generator], dict]
    params: dict = field(default_factory=dict)


def seed_sequence(seed: int, key: Sequence[str]) -> np.random.SeedSequence:
    """The seed sequence of task ``key`` in a study seeded with ``seed`` (stable across processes)."""
    digest = hashlib.sha256("\x1f".join(str(k) for k in key).encode()).digest()
    words = [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4)]
    return np.random.SeedSequence([int(seed), *words])


def key_name(key: Sequence[str]) -> str:
    """File-system-safe name of a task key."""
    text = "__".join(str(k) for k in key)
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in text)


def _execute(task: Task, seed: int) -> tuple[tuple[str, ...], dict]:
    rng = np.random.default_rng(seed_sequence(seed, task.key))
    return task.key, task.function(task.params, rng)


def _write_atomic(path: Path, data: dict) -> None:
    write_text(path, json.dumps(data), root=path.parent)  # unique temporary file; a symlink is refused


class Runner:
    """Executes tasks with ``workers`` local processes, or on the Dask scheduler at ``scheduler``.

    Parameters
    ----------
    workers : int
        Local worker processes (joblib, "loky"); 1 runs in this process.
    scheduler : str, optional
        Address of a Dask distributed scheduler, e.g. ``"tcp://127.0.0.1:8786"``.
    store : Path, optional
        Folder for the per-task result files (resume); ``None`` keeps results in memory only.
    progress : callable, optional
        Called with (done, total) after each task (the CLI passes a progress bar).
    """

    def __init__(self, workers: int = 1, scheduler: str | None = None, store: Path | None = None,
                 progress: Callable[[int, int], None] | None = None) -> None:
        if not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        if scheduler is not None and not str(scheduler).startswith(("tcp://", "tls://", "inproc://", "ws://")):
            raise ValueError(f"scheduler must be an address like tcp://HOST:PORT, got {scheduler!r}")
        self.workers = workers
        self.scheduler = scheduler
        self.store = None if store is None else Path(store)
        self.progress = progress
        self.summary = RunSummary()  # of the last run()
        self._setup = ""  # digest of the manifest, once open_store() has read or written it
        self._lock: FolderLock | None = None  # released with it when the runner is deleted
        #: Notes (one line each) on store files read back that were written under other provenance.
        self.resumed_from: list[str] = []

    # -- lock ---------------------------------------------------------------------------------
    def lock(self) -> None:
        """Hold the store folder (created if missing) until :meth:`close`, the runner's deletion or the
        process's exit; a no-op without a store or when held. :meth:`open_store` and :meth:`run` call it.

        Raises
        ------
        FolderInUse
            Another live process uses the store.
        """
        if self.store is None or self._lock is not None:
            return
        make_dirs(self.store, root=self.store.parent)  # a symlinked store folder is refused, not followed
        self._lock = FolderLock(self.store)

    def close(self) -> None:
        """Release the store's lock (a no-op when not held)."""
        if self._lock is not None:
            self._lock.release()
        self._lock = None

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- store --------------------------------------------------------------------------------
    def open_store(self, study: str, config: dict) -> None:
        """Create or check the store's manifest for ``study`` and ``config``.

        The manifest also lists the provenance of every run that wrote into the store
        (:mod:`.provenance`; not part of the set-up a rollout file is checked against). Resuming a
        store written under other provenance (another commit, CPU, library build...) is allowed but
        never silent: one warning, and a note in :attr:`resumed_from` for the report."""
        if self.store is None:
            return
        self.lock()
        config = json.loads(json.dumps(config))  # as it reads back (tuples become lists)
        manifest = {"study": study, "version": __version__, "config": config}
        path = self.store / MANIFEST
        current = provenance.collect()
        current.pop("resumed_from")
        history = [current]
        if path.exists():
            try:
                found = json.loads(path.read_text())
            except (OSError, json.JSONDecodeError) as error:
                raise StoreMismatch(f"results folder {self.store} has an unreadable {MANIFEST}: {error}") from None
            if found.get("version") != __version__:
                raise StoreMismatch(
                    f"results folder {self.store} was made by pbdpomdp {found.get('version')}, this is "
                    f"{__version__}: use another --out folder")
            if found.get("study") != study or found.get("config") != config:
                raise StoreMismatch(
                    f"results folder {self.store} holds another study or config ({found.get('study')}): "
                    "use another --out folder")
            history = found.get("provenance") or [{}]  # {}: written before provenance was recorded
            others = [provenance.differences(old, current) for old in history]
            others = [changed for changed in others if changed]
            if len(others) == len(history):  # no earlier run had this provenance
                history.append(current)
            for changed in others:
                note = f"resumed from results written under other provenance: {provenance.describe(changed)}"
                if note not in self.resumed_from:
                    self.resumed_from.append(note)
                    log.warning("%s: %s", self.store, note)
        _write_atomic(path, {**manifest, "provenance": history})
        self._setup = hashlib.sha256(json.dumps(manifest).encode()).hexdigest()

    def substore(self, name: str) -> Runner:
        """A runner on the same workers whose store is the folder ``name`` inside this one's (None
        without a store), sharing :attr:`resumed_from` and the progress callback."""
        child = Runner(workers=self.workers, scheduler=self.scheduler,
                       store=None if self.store is None else self.store / name, progress=self.progress)
        child.resumed_from = self.resumed_from
        return child

    def _identity(self, seed: int) -> str:
        """The set-up a rollout file must have been written for: this store's manifest and ``seed``."""
        return hashlib.sha256(f"{self._setup}\x1f{int(seed)}".encode()).hexdigest()[:32]

    def _load(self, key: tuple[str, ...], identity: str) -> tuple[dict | None, str | None]:
        """(result, None) from a trusted store file; (None, why) when the file is there but not
        trusted; (None, None) when there is none."""
        if self.store is None:
            return None, None
        path = self.store / f"{key_name(key)}.json"
        if not path.exists():
            return None, None
        try:
            data = json.loads(path.read_bytes())
        except OSError as error:
            return None, f"it cannot be read ({error.strerror or error})"
        except ValueError:  # JSONDecodeError, UnicodeDecodeError
            return None, "it is not valid JSON (truncated?)"
        if not isinstance(data, dict):
            kind = {list: "an array", str: "a string", bool: "a boolean", type(None): "null"}.get(
                type(data), "a number")
            return None, f"it holds {kind}, not a rollout record"
        if "sha256" not in data:
            return None, "it has no checksum (written by an older pbdpomdp)"
        if data.get("key") != list(key):
            return None, f"it holds another task's result (key {data.get('key')!r})"
        if data.get("store") != identity:
            return None, "it was written for another study set-up or seed"
        if data["sha256"] != _checksum(identity, data["key"], data.get("result")):
            return None, "its checksum does not match its content (edited?)"
        return data["result"], None

    def _save(self, key: tuple[str, ...], result: dict, identity: str) -> None:
        if self.store is not None:
            record = {"key": list(key), "store": identity, "result": result,
                      "sha256": _checksum(identity, list(key), result)}
            _write_atomic(self.store / f"{key_name(key)}.json", record)

    # -- execution ----------------------------------------------------------------------------
    def run(self, tasks: Sequence[Task], seed: int) -> dict[tuple[str, ...], dict]:
        """Run ``tasks`` (keys must be unique); returns {key: result}, in key order."""
        keys = [t.key for t in tasks]
        if len(set(keys)) != len(keys):
            raise ValueError("task keys must be unique")
        self.lock()
        identity = self._identity(seed)
        results: dict[tuple[str, ...], dict] = {}
        todo = []
        summary = self.summary = RunSummary(total=len(tasks))
        for task in tasks:
            found, why = self._load(task.key, identity)
            if why is not None:
                path = self.store / f"{key_name(task.key)}.json"
                summary.rejected[str(path)] = why
                log.warning("not using rollout file %s: %s; recomputing it", path, why)
            if found is None:
                todo.append(task)
            else:
                results[task.key] = found
        done, total = len(results), len(tasks)
        summary.loaded = done
        if self.progress:
            self.progress(done, total)
        for key, result in self._execute_all(todo, seed):
            self._save(key, result, identity)
            results[key] = result
            done += 1
            summary.computed += 1
            if self.progress:
                self.progress(done, total)
        if summary.rejected:
            log.warning("%s: %s", self.store, summary)
        return {key: results[key] for key in sorted(results)}

    def _execute_all(self, tasks: Sequence[Task], seed: int) -> Iterator[tuple[tuple[str, ...], dict]]:
        if not tasks:
            return iter(())
        if self.scheduler is not None:
            return self._dask(tasks, seed)
        if self.workers == 1:
            return (_execute(task, seed) for task in tasks)
        from joblib import Parallel, delayed

        parallel = Parallel(n_jobs=self.workers, backend="loky", return_as="generator_unordered")
        return parallel(delayed(_execute)(task, seed) for task in tasks)

    def _dask(self, tasks: Sequence[Task], seed: int) -> Iterator[tuple[tuple[str, ...], dict]]:
        from distributed import Client, as_completed

        try:
            client = Client(self.scheduler, timeout="10s")
        except (OSError, TimeoutError) as error:
            raise ValueError(f"cannot reach the Dask scheduler at {self.scheduler}: {error}") from None
        try:
            futures = client.map(_execute, tasks, seed=seed, pure=False)
            for future in as_completed(futures):
                yield future.result()
        finally:
            client.close()


def run_tasks(tasks: Sequence[Task], seed: int, runner: Runner | None = None) -> dict[tuple[str, ...], Any]:
    """Convenience: run ``tasks`` with ``runner`` (default: one local process, no store)."""
    return (runner or Runner()).run(tasks, seed)
