"""Reading ``.npz`` archives: never unpickling, and one clear line for a file that is not one.

:func:`numpy.load` guesses the format from the first bytes: a ``.npy`` array renamed ``.npz`` comes
back as an ``ndarray`` (which the callers' ``with`` then rejects with a ``TypeError``), and any other
content is taken for a pickle (``allow_pickle=False`` then says "contains pickled (object) data",
which misleads). :func:`load_npz` reads the magic bytes first and names what the file actually is.
"""
from __future__ import annotations

import os
import zipfile
import zlib
from pathlib import Path

import numpy as np

__all__ = ["load_npz", "load_npy"]

#: First bytes of a zip archive (``.npz``): a local file header, or the end record of an empty archive.
ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
#: First bytes of a single ``.npy`` array.
NPY_MAGIC = b"\x93NUMPY"

#: What zipfile, zlib and numpy raise for damaged archives and members.
_DAMAGED = (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, zlib.error, NotImplementedError,
            RuntimeError)


def _what_it_is(head: bytes) -> str | None:
    """Why a file starting with ``head`` is no ``.npz`` archive, or None when it may be one."""
    if head.startswith(ZIP_MAGIC):
        return None
    if not head:
        return "the file is empty"
    if head.startswith(NPY_MAGIC):
        return "it holds a single .npy array, not an .npz archive (renamed?)"
    if head[:1] in (b"[", b"{") or head.isascii():
        return "it is text, not an .npz (zip) archive"
    return f"it is not an .npz (zip) archive (it starts with {head[:4]!r})"


def _check_file(path: Path, what: str) -> None:
    if path.is_dir():
        raise ValueError(f"{what} {path} is a directory, not a file")
    if not path.is_file():
        raise FileNotFoundError(f"{what} {path} does not exist")


def load_npz(path: str | os.PathLike, what: str) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` archive at ``path``, read without pickle (a dict, member -> array).

    ``what`` names the kind of file in the messages (e.g. ``"DemoSet file"``). Raises
    ``FileNotFoundError`` if ``path`` does not exist, ``ValueError`` (one line naming ``path``) if it is not
    a directory, not an ``.npz`` archive, or a member cannot be read (truncated, corrupt, object arrays).
    """
    path = Path(path)
    _check_file(path, what)
    try:
        with open(path, "rb") as stream:
            head = stream.read(8)
    except OSError as error:
        raise ValueError(f"{path}: cannot read the {what}: {error.strerror or error}") from None
    problem = _what_it_is(head)
    if problem is not None:
        raise ValueError(f"{path} is not a readable {what}: {problem}")
    try:
        with np.load(path, allow_pickle=False) as archive:
            return {name: archive[name] for name in archive.files}
    except _DAMAGED as error:
        reason = " ".join(str(error).split()) or type(error).__name__
        raise ValueError(f"{path} is not a readable {what} (corrupt or truncated?): {reason}") from None


def load_npy(path: str | os.PathLike, what: str) -> np.ndarray:
    """The single array of the ``.npy`` file at ``path``, read without pickle; one-line ``ValueError``
    (naming ``path`` and ``what``) if it is an ``.npz`` archive, text, or damaged."""
    path = Path(path)
    _check_file(path, what)
    with open(path, "rb") as stream:
        head = stream.read(8)
    if not head.startswith(NPY_MAGIC):
        problem = ("it is an .npz archive, not a single .npy array (renamed?)" if head.startswith(ZIP_MAGIC)
                   else (_what_it_is(head) or "").replace(".npz (zip) archive", ".npy array"))
        raise ValueError(f"{path} is not a readable {what}: {problem}")
    try:
        return np.load(path, allow_pickle=False)
    except _DAMAGED as error:
        reason = " ".join(str(error).split()) or type(error).__name__
        raise ValueError(f"{path} is not a readable {what} (corrupt or truncated?): {reason}") from None
