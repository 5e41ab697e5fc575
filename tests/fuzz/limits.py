"""Time limits of the fuzz cases: a soft one (hypothesis ``deadline``) and a hard one (a watchdog).

Hypothesis' ``deadline`` fails a case that returns late but cannot stop one that never returns (a
compiled kernel caught in a loop does not even see Python's signals). :func:`hard_limit` arms
``faulthandler``'s watchdog thread: past ``seconds`` it prints every thread's stack — where it hung —
and ends the process, so the run fails (under ``-n 2`` the worker's crash fails the test) instead of
waiting forever. A case known to hang runs in a forked child instead (:func:`in_child_within`), which
is killed at its limit, so that it fails as one test and the run goes on (a strict ``xfail``).
"""
from __future__ import annotations

import faulthandler
import multiprocessing
import sys
import warnings
from contextlib import contextmanager
from datetime import timedelta
from typing import Any, Callable, Iterator

from hypothesis import HealthCheck, settings

#: A fuzz case's soft limit: slower than this fails the case (each case is ~0.01-0.3 s on 2 busy cores).
DEADLINE = timedelta(seconds=10)
#: A fuzz case's hard limit, s: past it the process is ended with the stacks printed (a hang).
HARD_LIMIT = 120.0


def fuzz_settings(max_examples: int) -> settings:
    """Settings of one fuzz test: ``max_examples`` cases, each within :data:`DEADLINE`, and the
    module-scoped fixtures (real bags, a saved set) allowed.

    Derandomized, without the example database: every run (CI's, a developer's, any worker's) draws
    the same cases from the test's name, so a failure is reproduced by running the test again.
    """
    return settings(max_examples=max_examples, deadline=DEADLINE, derandomize=True, database=None, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
                    report_multiple_bugs=False)


@contextmanager
def hard_limit(seconds: float = HARD_LIMIT) -> Iterator[None]:
    """End the process (stacks printed to stderr) if the block runs longer than ``seconds``."""
    faulthandler.dump_traceback_later(seconds, exit=True, file=sys.__stderr__)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


def _child(send, function: Callable[[], Any]) -> None:
    try:
        send.send(("returned", function()))
    except BaseException as error:  # reported to the parent, which re-raises it
        send.send(("raised", error))


def in_child_within(seconds: float, function: Callable[[], Any]) -> Any:
    """``function()`` run in a forked child process (which inherits the parent's compiled kernels):
    its result, or its exception re-raised; an AssertionError if it has not returned after
    ``seconds`` (the child is killed)."""
    context = multiprocessing.get_context("fork")
    receive, send = context.Pipe(duplex=False)
    with warnings.catch_warnings():  # Python ≥ 3.12 warns that forking a threaded process may deadlock
        warnings.simplefilter("ignore", DeprecationWarning)
        child = context.Process(target=_child, args=(send, function), daemon=True)
        child.start()
    send.close()
    try:
        if not receive.poll(seconds):
            raise AssertionError(f"did not return within {seconds} s (a hang)")
        try:
            kind, value = receive.recv()
        except EOFError:
            raise AssertionError(f"the child process died (exit code {child.exitcode})") from None
    finally:
        child.kill()
        child.join()
        receive.close()
    if kind == "raised":
        raise value
    return value
