"""One pbdpomdp run per results folder: an advisory lock file, ``DIR/pbdpomdp.lock``.

The lock is an exclusive ``fcntl.flock`` on that file, which holds the owner's pid, host and start
time. A second process asking for the same folder is refused at once with :class:`FolderInUse`
("DIR is in use by another pbdpomdp run (pid N since T); ..."), so two runs never duplicate work or
write the same files. The kernel drops a flock when its process dies, however it dies, so a lock
left by a killed run is *stale*: the next run takes it over and logs a note naming the old pid.
A clean release removes the file.

Within one process the lock is shared: every holder of the same folder (say two
:class:`~pbdpomdp.studies.common.runner.Runner` objects, or the CLI and its runner) counts once, and
the file goes when the last one releases it. POSIX only (``fcntl``).
"""
from __future__ import annotations

import errno
import fcntl
import json
import logging
import os
import socket
import threading
import time
import weakref
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

__all__ = ["LOCK_NAME", "FolderInUse", "FolderLock", "hold_folder"]

log = logging.getLogger(__name__)

#: Name of the lock file inside a locked folder.
LOCK_NAME = "pbdpomdp.lock"

_OWNER_WAIT = 0.5  # s: how long a refused run waits for the holder to write its pid into the file


class FolderInUse(ValueError):
    """The folder is locked by another live pbdpomdp process."""


@dataclass
class _Held:
    fd: int
    count: int
    pid: int  # the process that took the lock (a forked child must not release it)


_held: dict[Path, _Held] = {}
_guard = threading.Lock()


def _owner_text(owner: dict) -> str:
    pid, since = owner.get("pid", "unknown"), owner.get("since", "an unknown time")
    host = owner.get("host")
    where = f" on {host}" if host and host != socket.gethostname() else ""
    return f"pid {pid}{where} since {since}"


def _read_owner(fd: int) -> dict:
    try:
        owner = json.loads(os.pread(fd, 4096, 0) or b"null")
    except (OSError, ValueError):
        return {}
    return owner if isinstance(owner, dict) else {}


def _alive(pid: object) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def _refusal(folder: Path, fd: int) -> FolderInUse:
    deadline = time.monotonic() + _OWNER_WAIT
    owner = _read_owner(fd)
    while not owner and time.monotonic() < deadline:  # the holder has the lock but not yet its pid written
        time.sleep(0.01)
        owner = _read_owner(fd)
    message = (f"{folder} is in use by another pbdpomdp run ({_owner_text(owner)}); "
               "wait for it or choose another --out")
    if owner.get("host") in (None, socket.gethostname()) and "pid" in owner and not _alive(owner["pid"]):
        message += f" (pid {owner['pid']} has ended, but a process it started still holds the lock)"
    return FolderInUse(message)


def _take(folder: Path) -> int:
    """Open, flock and stamp ``folder/LOCK_NAME``; returns its descriptor, or raises FolderInUse."""
    path = folder / LOCK_NAME
    for _ in range(100):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o666)
        except OSError as error:
            if error.errno == errno.ELOOP:
                raise ValueError(f"{path} is a symbolic link: refusing to follow it (remove it)") from None
            raise
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            refusal = _refusal(folder, fd)
            os.close(fd)
            raise refusal from None
        try:  # the file may have been released and removed between our open and our flock
            same = os.path.samestat(os.stat(path, follow_symlinks=False), os.fstat(fd))
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            continue
        previous = _read_owner(fd)
        if previous:
            log.warning("%s: taking over a stale lock (%s; that run has ended)", folder, _owner_text(previous))
        stamp = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.strftime("%Y-%m-%d %H:%M:%S")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(stamp).encode(), 0)
        return fd
    raise FolderInUse(f"{folder} is in use by other pbdpomdp runs (its lock keeps changing hands); "
                      "wait for them or choose another --out")


def _release(key: Path) -> None:
    with _guard:
        held = _held.get(key)
        if held is None:
            return
        held.count -= 1
        if held.count > 0:
            return
        del _held[key]
        if held.pid != os.getpid():  # inherited through fork: the parent still owns it
            return
        path = key / LOCK_NAME
        try:
            if os.path.samestat(os.stat(path, follow_symlinks=False), os.fstat(held.fd)):
                os.unlink(path)  # while still locked, so nobody stamps the file we remove
        except OSError:
            pass
        os.close(held.fd)


class FolderLock:
    """This process's hold on ``folder`` (created if missing) until :meth:`release`, the object's
    deletion or the interpreter's exit, whichever comes first.

    Raises
    ------
    FolderInUse
        Another live process holds the folder.
    """

    def __init__(self, folder: Path) -> None:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.folder = folder
        self._key = folder.resolve()
        with _guard:
            held = _held.get(self._key)
            if held is not None and held.pid == os.getpid():
                held.count += 1
            else:
                _held[self._key] = _Held(_take(folder), 1, os.getpid())
        self._release = weakref.finalize(self, _release, self._key)  # also on deletion and at exit

    def release(self) -> None:
        """Give up this hold (the file is removed when the process's last hold goes); idempotent."""
        self._release()


@contextmanager
def hold_folder(folder: Path) -> Iterator[FolderLock]:
    """``with hold_folder(out):`` — lock ``out`` for the block, released also on exceptions."""
    lock = FolderLock(folder)
    try:
        yield lock
    finally:
        lock.release()
