"""Checks every command runs on its flags before any work: one meaning per flag, one line per error.

Each check raises ``ValueError`` (or ``FileExistsError``) with one line naming the flag and what was
wrong; :func:`pbdpomdp.cli.main` prints it and returns 2. They run before any import, simulation or
learning, so a bad ``--out`` or ``--workers`` costs nothing and writes nothing.
"""
from __future__ import annotations

import math
import os
import socket
from pathlib import Path
from urllib.parse import urlsplit

from pbdpomdp._atomic import writable_dir_error

#: ``--workers`` may ask for at most this many processes per core.
WORKERS_PER_CORE = 4

#: Seconds ``--scheduler`` is given to accept a TCP connection.
SCHEDULER_TIMEOUT = 3.0


def cores() -> int:
    """CPU cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def workers(value: int | None, flag: str = "--workers") -> int | None:
    """``value`` as a number of processes: 1..(4 x cores), or -1 for one per core; None stays None."""
    if value is None:
        return None
    limit = WORKERS_PER_CORE * cores()
    if value == -1:
        return cores()
    if not 1 <= value <= limit:
        raise ValueError(f"{flag} must be between 1 and {limit} ({WORKERS_PER_CORE} x {cores()} cores) or -1 "
                         f"(all cores), got {value}")
    return int(value)


def runs_factor(value: float | None, flag: str = "--runs") -> float | None:
    """``value`` as a run-count factor: finite and positive; None stays None."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ValueError(f"{flag} must be positive and finite (a factor such as 0.2 or 2), got {value}")
    return value


def output_file(path: Path | None, overwrite: bool, flag: str = "--out") -> None:
    """``path`` can be written as a file: not a directory or symlink, its folder writable (or creatable),
    and not an existing file unless ``overwrite``."""
    if path is None:
        return
    if path.is_symlink():
        raise ValueError(f"{flag} {path} is a symbolic link: refusing to write through it")
    if path.is_dir():
        raise ValueError(f"{flag} {path} is a directory; it must name a file")
    problem = writable_dir_error(path.parent)
    if problem is not None:
        raise ValueError(f"{flag} {path}: cannot write there: {problem}")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{flag} {path} exists already (pass --overwrite to replace it)")


def output_dir(path: Path, flag: str = "--out") -> None:
    """``path`` can be a folder of outputs: an existing writable folder, or one that can be created."""
    if path.exists() and not path.is_dir():
        raise ValueError(f"{flag} {path} is a file; it must name a folder")
    problem = writable_dir_error(path)
    if problem is not None:
        raise ValueError(f"{flag} {path}: cannot write there: {problem}")


def scheduler(address: str | None, timeout: float = SCHEDULER_TIMEOUT) -> None:
    """Open (and close) a TCP connection to the ``--scheduler`` address within ``timeout`` seconds."""
    if address is None:
        return
    parts = urlsplit(str(address))
    if parts.scheme == "inproc":
        return
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host = port = None
    if parts.scheme not in ("tcp", "tls", "ws") or not host or port is None:  # the Runner's schemes
        raise ValueError(f"--scheduler must be an address like tcp://HOST:PORT, got {address!r}")
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as error:
        reason = f"no answer within {timeout:g} s" if isinstance(error, TimeoutError) else (error.strerror or str(error))
        raise ValueError(f"--scheduler {address}: cannot reach the Dask scheduler ({reason})") from None
