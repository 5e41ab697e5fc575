"""Where numba caches the package's compiled kernels: a folder keyed by the package's source.

numba invalidates a cached function only when its own source file changes, not when a kernel it
calls (and compiled into itself) does: after an edit of ``estimation/_pmf_step.py`` the agent's step
(``policy/_agent_step.py``) would load the old filter code from its cache. The package therefore
caches into ``<base>/<digest of every .py file of the package>``, so any change of the source starts
a fresh cache; ``<base>`` is ``$NUMBA_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/pbdpomdp/numba`` (by
default ``~/.cache/pbdpomdp/numba``). Set ``PBDPOMDP_NUMBA_CACHE=off`` to leave numba's own choice.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent


def source_digest() -> str:
    """A digest of every .py file of the package (paths and contents), 16 hex digits."""
    digest = hashlib.sha256()
    for path in sorted(PACKAGE.rglob("*.py")):
        digest.update(str(path.relative_to(PACKAGE)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def configure() -> None:
    """Point numba's cache at the source-keyed folder (before any kernel module is imported)."""
    if os.environ.get("PBDPOMDP_NUMBA_CACHE", "").lower() == "off":
        return
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "pbdpomdp", "numba")
    digest = source_digest()
    folder = base if os.path.basename(os.path.normpath(base)) == digest else os.path.join(base, digest)
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:  # an unwritable cache: numba's own choice (its cache falls back or compiles)
        return
    # Through the environment when numba is not imported yet (it reads NUMBA_CACHE_DIR then; worker
    # processes inherit it), else into its config.
    os.environ["NUMBA_CACHE_DIR"] = folder
    import sys

    if "numba" in sys.modules:
        from numba.core import config

        config.CACHE_DIR = folder
