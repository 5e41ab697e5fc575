"""Shared by the benchmark scripts: the package of a peer commit, to measure it side by side."""
from __future__ import annotations

import os
import subprocess


def tree_of(commit: str | None, into: str) -> str:
    """The package as of ``commit`` extracted (``git archive``) into ``into`` (created if missing),
    for a subprocess's PYTHONPATH; None: the working tree's root."""
    root = subprocess.run(["git", "rev-parse", "--show-toplevel"], capture_output=True, text=True, check=True,
                          cwd=os.path.dirname(os.path.abspath(__file__))).stdout.strip()
    if commit is None:
        return root
    archive = subprocess.run(["git", "archive", commit, "pbdpomdp"], capture_output=True, check=True, cwd=root)
    os.makedirs(into, exist_ok=True)
    subprocess.run(["tar", "-x", "-C", into], input=archive.stdout, check=True)
    return into
