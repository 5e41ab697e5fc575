"""Time limits of the fuzz cases: a soft one (hypothesis ``deadline``) and a hard one (a watchdog).

Hypothesis' ``deadline`` fails a case that returns late but cannot stop one that never returns (a
compiled kernel caught in a loop does not even see Python's signals). :func:`hard_limit` arms
``faulthandler``'s watchdog thread: past ``seconds`` it prints every thread's stack — where it hung —
and ends the process, so the run fails (under ``-n 2`` the worker's crash fails the test) instead of
waiting forever.
"""
from __future__ import annotations

import faulthandler
import sys
from contextlib import contextmanager
from datetime import timedelta
from typing import Iterator

from hypothesis import HealthCheck, settings

#: A fuzz case's soft limit: slower than this fails the case (each case is ~0.01-0.3 s on 2 busy cores).
DEADLINE = timedelta(seconds=10)
#: A fuzz case's hard limit, s: past it the process is ended with the stacks printed (a hang).
HARD_LIMIT = 120.0


def fuzz_settings(max_examples: int) -> settings:
    """Settings of one fuzz test: ``max_examples`` cases, each within :data:`DEADLINE`; no shrinking
    past 30 s, and the module-scoped fixtures (real bags, a saved set) allowed."""
    return settings(max_examples=max_examples, deadline=DEADLINE, print_blob=True,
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
