"""Creating and saving the studies' figures: the PNG path, a size-checked figure, the atomic write.

Figures are built on :class:`matplotlib.figure.Figure` directly, never through ``pyplot``, so no
global state or GUI backend is touched. A PNG is rendered in memory, then written to a temporary
file renamed over the target (:func:`pbdpomdp._atomic.write_bytes`; a symlinked target is refused).
"""
from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pbdpomdp._atomic import write_bytes

#: Default resolution, dots per inch: a PNG is ``figsize * DPI`` pixels.
DPI = 100


def png_path(path: str | os.PathLike) -> Path:
    """``path`` as a Path; it must name a .png file."""
    try:
        out = Path(path)
    except TypeError:
        raise ValueError(f"path must be a file path, got {path!r}") from None
    if out.suffix.lower() != ".png":
        raise ValueError(f"path must name a .png file, got {str(out)!r}")
    return out


def new_figure(figsize: tuple[float, float] | None, default: tuple[float, float]) -> Figure:
    """An empty constrained-layout figure of ``figsize`` inches (``default`` when None), each side in (0, 50]."""
    size = default if figsize is None else figsize
    try:
        width, height = (float(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"figsize must be (width, height) in inches, got {figsize!r}") from None
    if not (0 < width <= 50 and 0 < height <= 50):
        raise ValueError(f"figsize must be positive and at most 50 inches, got {figsize!r}")
    return Figure(figsize=(width, height), layout="constrained")


def save_png(figure: Figure, path: Path, dpi: int) -> Path:
    """Render ``figure`` at ``dpi`` (an int in [10, 600]) and write it atomically to ``path``; returns ``path``."""
    if isinstance(dpi, bool) or not isinstance(dpi, (int, np.integer)) or not 10 <= dpi <= 600:
        raise ValueError(f"dpi must be an int in [10, 600], got {dpi!r}")
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=int(dpi))
    return write_bytes(path, buffer.getvalue())
