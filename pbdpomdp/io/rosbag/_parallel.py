"""Running one function over many bags, in this process or on worker processes, with one behaviour.

:func:`export_bags <pbdpomdp.io.rosbag.export.export_bags>` and :func:`import_bags
<pbdpomdp.io.rosbag.read.import_bags>` both go through :func:`run_each`: ``n_jobs`` is counted as
joblib counts it (:func:`check_jobs`), results come back in the tasks' order whatever the number of
workers, a task's exception is returned in its place (the caller decides what a failure means), and
the package's log records emitted in a worker are handled again in the parent, just before that
task's result, so what is logged is the same as in one process.
"""
from __future__ import annotations

import logging
import os
import traceback
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

__all__ = ["check_jobs", "run_each"]

# The package's one logger (the name the CLI prints), whose records are carried back from the workers.
log = logging.getLogger(__package__)


def check_jobs(n_jobs: Any) -> int:
    """Worker processes for ``n_jobs``, counted as joblib does: a positive int, or -1 for one per core,
    -2 for all cores but one, ... (at least 1)."""
    if isinstance(n_jobs, (bool, np.bool_)) or not isinstance(n_jobs, (int, np.integer)) or n_jobs == 0:
        raise ValueError(f"n_jobs must be a non-zero int (-1: one per core), got {n_jobs!r}")
    return int(n_jobs) if n_jobs >= 1 else max(1, (os.cpu_count() or 1) + 1 + int(n_jobs))


class _Records(logging.Handler):
    """Keeps the package's log records in a worker process, to be handled again in the parent."""

    def __init__(self) -> None:
        super().__init__()
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        record.msg, record.args, record.exc_info = record.getMessage(), None, None  # picklable whatever the args
        self.records.append(record)


def _in_worker(function: Callable, level: int, expected: tuple[type[Exception], ...],
               *args: Any) -> tuple[Any, list[logging.LogRecord]]:
    """``function(*args)`` (its result, or the Exception it raised) and the records it logged at ``level`` and up.

    An exception not of the ``expected`` types (a bug rather than a bad bag) gets the worker's
    traceback as a note, since the parent re-raises it far from where it happened.
    """
    handler = _Records()
    saved = log.level, log.propagate
    log.addHandler(handler)
    log.setLevel(level)
    log.propagate = False
    try:
        try:
            result = function(*args)
        except Exception as error:  # returned, not raised: the parent decides, in the bags' order
            if not isinstance(error, expected):
                error.add_note(f"in worker process {os.getpid()}:\n{traceback.format_exc().rstrip()}")
            result = error
    finally:
        log.removeHandler(handler)
        log.setLevel(saved[0])
        log.propagate = saved[1]
    return result, handler.records


def run_each(function: Callable, tasks: Sequence[tuple], n_jobs: int, *,
             expected: tuple[type[Exception], ...] = ()) -> Iterable[Any]:
    """``function(*task)`` for each task, results (or the Exception raised) yielded in the tasks' order.

    With ``n_jobs`` (from :func:`check_jobs`) > 1 and at least two tasks, the tasks run on joblib
    ("loky") worker processes, at most one per task; what they log is handled again here, just before
    their result is yielded, so logging is the same as in one process. ``expected``: the exception
    types the caller reports as a task's failure; others raised in a worker carry its traceback.
    """
    if n_jobs == 1 or len(tasks) < 2:
        for task in tasks:
            try:
                yield function(*task)
            except Exception as error:
                yield error
        return
    from joblib import Parallel, delayed

    parallel = Parallel(n_jobs=min(n_jobs, len(tasks)), backend="loky", return_as="generator")
    level = log.getEffectiveLevel()
    for result, records in parallel(delayed(_in_worker)(function, level, expected, *task) for task in tasks):
        for record in records:
            log.handle(record)
        yield result
