"""Atomic, symlink-safe file writes: every file the library writes goes through this module.

A write goes to a unique temporary file in the target's own directory (:func:`tempfile.mkstemp`,
created with ``O_EXCL``, so a file or symlink planted under any fixed name is never opened), is
flushed to disk, given the mode an ordinary ``open(path, "w")`` would give it (``0o666`` minus the
user's umask; ``mkstemp`` creates 0600), then renamed over the target (:func:`os.replace`). A crash
or an exception mid-write leaves the target as it was and removes the temporary file.

Symbolic links planted in an output folder are refused, never written through:

* the target itself must not be a symlink (nor a directory);
* with ``root`` (the output folder the caller was given, e.g. ``--out``), no directory between
  ``root`` and the target may be a symlink either, so ``DIR/figures`` linked elsewhere is refused
  rather than followed outside ``DIR``. ``root`` itself may be a symlink: the user named it.

The refusal is an :class:`UnsafePathError` (a ``ValueError``: one line for the command line).
"""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

__all__ = ["UnsafePathError", "check_target", "make_dirs", "open_atomic", "write_bytes", "write_text",
           "staging_dir", "move_into_place", "file_mode", "writable_dir_error"]


class UnsafePathError(ValueError):
    """A write would go through a symbolic link, or onto a directory."""


def _umask() -> int:
    """The process's umask (read from /proc on Linux, else set and restored at once)."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The permission bits a new file gets from ``open(path, "w")``: ``0o666 & ~umask``."""
    return 0o666 & ~_umask()


def _inside(path: Path, root: Path) -> tuple[str, ...]:
    """The parts of ``path`` below ``root`` (both made absolute, not resolved); error if not below."""
    path, root = Path(os.path.abspath(path)), Path(os.path.abspath(root))
    try:
        return path.relative_to(root).parts
    except ValueError:
        raise UnsafePathError(f"{path} is not inside the output folder {root}") from None


def _refuse_links_below(root: Path, parts: tuple[str, ...]) -> None:
    current = Path(os.path.abspath(root))
    for part in parts:
        current = current / part
        if current.is_symlink():
            raise UnsafePathError(f"{current} is a symbolic link inside the output folder {root}: "
                                  "refusing to write through it")


def check_target(path: str | os.PathLike, root: str | os.PathLike | None = None) -> Path:
    """``path`` as a Path, after checking it is no symlink or directory (and, with ``root``, that no
    directory between ``root`` and it is a symlink). Raises :class:`UnsafePathError`."""
    path = Path(path)
    if path.is_symlink():
        raise UnsafePathError(f"{path} is a symbolic link: refusing to write through it")
    if path.is_dir():
        raise UnsafePathError(f"{path} is a directory, not a file")
    if root is not None:
        _refuse_links_below(Path(root), _inside(path, Path(root))[:-1])
    return path


def make_dirs(directory: str | os.PathLike, root: str | os.PathLike | None = None) -> Path:
    """Create ``directory`` and its missing parents; with ``root``, refuse a symlink between ``root``
    and ``directory`` (``directory`` included), before and after creating them. Returns the Path."""
    directory = Path(directory)
    parts = None if root is None else _inside(directory, Path(root))
    if parts is not None:
        _refuse_links_below(Path(root), parts)
    if directory.exists() and not directory.is_dir():
        raise UnsafePathError(f"{directory} exists and is not a directory")
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise UnsafePathError(f"{directory} exists and is not a directory") from None
    if parts is not None:
        _refuse_links_below(Path(root), parts)  # nothing was swapped in while creating them
    return directory


@contextlib.contextmanager
def open_atomic(path: str | os.PathLike, *, root: str | os.PathLike | None = None,
                mkdir: bool = True) -> Iterator[BinaryIO]:
    """A binary file object whose content replaces ``path`` when the ``with`` block ends without error.

    For writers that need a file object (``np.savez(stream, ...)``). The parent directory is created
    when missing (``mkdir``; with ``root`` its path is checked for symlinks as in :func:`make_dirs`).
    On an exception the temporary file is removed and ``path`` is untouched.
    """
    path = check_target(path, root)
    if mkdir:
        make_dirs(path.parent, root)
    elif not path.parent.is_dir():
        raise FileNotFoundError(f"cannot write {path}: directory {path.parent} does not exist")
    handle, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(tmp, file_mode())
        check_target(path, root)  # a symlink planted while we wrote is refused too
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_bytes(path: str | os.PathLike, data: bytes, *, root: str | os.PathLike | None = None,
                mkdir: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (see the module docstring); returns the Path written."""
    with open_atomic(path, root=root, mkdir=mkdir) as stream:
        stream.write(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str, *, root: str | os.PathLike | None = None,
               encoding: str = "utf-8", mkdir: bool = True) -> Path:
    """Write ``text`` (encoded with ``encoding``) to ``path`` atomically; returns the Path written."""
    return write_bytes(path, text.encode(encoding), root=root, mkdir=mkdir)


@contextlib.contextmanager
def staging_dir(directory: str | os.PathLike, *, root: str | os.PathLike | None = None) -> Iterator[Path]:
    """A fresh private folder inside ``directory`` (:func:`tempfile.mkdtemp`: a unique name, mode 0700)
    for writers that need a path rather than a stream (a ROS bag, a folder of bags). It is removed,
    with whatever is left in it, when the block ends; move results out with :func:`move_into_place`.
    ``directory`` is created when missing (with ``root``, checked for symlinks as in :func:`make_dirs`).
    """
    staging = Path(tempfile.mkdtemp(prefix=".staging-", dir=make_dirs(directory, root)))
    try:
        yield staging
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def move_into_place(staged: str | os.PathLike, target: str | os.PathLike, *,
                    root: str | os.PathLike | None = None) -> Path:
    """Rename ``staged`` (a file or a folder written in ``target``'s directory) to ``target``.

    A symlink at ``target`` (or, with ``root``, between ``root`` and it) is refused, never replaced or
    followed. A file replaces a file atomically (:func:`os.replace`); a folder (a ROS 2 bag) or a
    file over a folder first removes the old one, which :func:`os.replace` cannot overwrite. The mode
    is the one ``staged``'s writer gave it (``open``/``mkdir``: the umask's). Returns ``target``.
    """
    staged, target = Path(staged), Path(target)
    if target.is_symlink():
        raise UnsafePathError(f"{target} is a symbolic link: refusing to replace it")
    if root is not None:
        _refuse_links_below(Path(root), _inside(target, Path(root))[:-1])
    if target.is_dir():
        shutil.rmtree(target)
    elif staged.is_dir() and target.exists():
        target.unlink()
    os.replace(staged, target)
    return target


def writable_dir_error(directory: str | os.PathLike) -> str | None:
    """Why files cannot be created in ``directory`` (an existing folder or one that would be created),
    or None when they can. Checks the nearest existing ancestor when ``directory`` is missing."""
    directory = Path(directory)
    probe = directory
    while not probe.exists() and not probe.is_symlink():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        return f"{probe} is a file, not a directory"
    try:
        with tempfile.TemporaryFile(dir=probe):  # O_TMPFILE where available: no name is ever visible
            pass
    except OSError as error:
        return f"{probe} is not writable ({error.strerror or error})"
    return None
