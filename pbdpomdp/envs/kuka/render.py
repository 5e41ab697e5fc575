"""Offscreen rendering of the KUKA / hand-held socket scenes, with the belief drawn beside the scene.

A frame is the MuJoCo camera image (EGL offscreen: ``MUJOCO_GL=egl``) next to a panel in the style
of the Rviz view of Fig. 4.24: the belief over the plug position projected on the wall plane (y, z)
as seen by the teacher (+y to the left), the socket's outline, the true plug position, and the belief's
most likely position; optionally the policy's direction as an arrow. The belief is given either as a
pdf on a regular grid (``pdf`` (nx, ny, nz) with the grid's ``lower``/``upper`` corners, marginalised
over x) or as points (N, 3) with optional weights (a particle filter). Frames are composed with
matplotlib (Agg) and Pillow, and written as PNG files or an animated GIF.
"""
from __future__ import annotations

import io
import os
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from pbdpomdp._atomic import write_bytes

__all__ = ["BeliefView", "render_scene", "belief_panel", "compose", "save_png", "save_gif", "RolloutRenderer"]


@dataclass(frozen=True)
class BeliefView:
    """What the belief panel shows at one instant.

    Parameters
    ----------
    pdf : (nx, ny, nz) array, optional
        Cell masses of a grid belief; needs ``lower`` and ``upper``.
    lower, upper : (3,) arrays, optional
        Corners of the pdf's grid, m (wall or socket frame, as the positions below).
    points : (N, 3) array, optional
        Particles (alternative to ``pdf``); ``weights`` (N,) optional.
    weights : (N,) array, optional
    map_position : (3,) array, optional
        The belief's most likely position, m.
    direction : (3,) array, optional
        The policy's direction (drawn from the true position, y-z components).
    """

    pdf: np.ndarray | None = None
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    points: np.ndarray | None = None
    weights: np.ndarray | None = None
    map_position: np.ndarray | None = None
    direction: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.pdf is not None:
            pdf = np.asarray(self.pdf, dtype=float)
            if pdf.ndim != 3:
                raise ValueError(f"pdf must have shape (nx, ny, nz), got {pdf.shape}")
            if self.lower is None or self.upper is None:
                raise ValueError("pdf needs the grid's lower and upper corners")
            if np.shape(self.lower) != (3,) or np.shape(self.upper) != (3,):
                raise ValueError("lower and upper must have shape (3,)")
        if self.points is not None:
            points = np.asarray(self.points, dtype=float)
            if points.ndim != 2 or points.shape[1] != 3:
                raise ValueError(f"points must have shape (N, 3), got {points.shape}")
            if self.weights is not None and np.shape(self.weights) != (len(points),):
                raise ValueError(f"weights must have shape ({len(points)},), got {np.shape(self.weights)}")


def render_scene(physics, width: int = 480, height: int = 360, camera: str | int = "side") -> np.ndarray:
    """The MuJoCo image (height, width, 3) uint8 of ``physics`` from ``camera``.

    Raises
    ------
    ValueError
        If ``camera`` does not exist in the model or the size exceeds the offscreen buffer.
    """
    try:
        return np.asarray(physics.render(height=height, width=width, camera_id=camera))
    except (ValueError, KeyError) as error:
        raise ValueError(f"cannot render camera {camera!r} at {width}x{height}: {error}") from error


def belief_panel(view: BeliefView | None, world, true_position: np.ndarray | None = None, width: int = 360,
                 height: int = 360, title: str = "belief (wall plane)", span: float = 0.12) -> np.ndarray:
    """The belief panel (height, width, 3) uint8: y-z projection seen from the teacher (+y to the left).

    Parameters
    ----------
    view : BeliefView or None
    world : pbdpomdp.world.World
        For the socket's outline (its boxes) and holes.
    true_position : (3,) array, optional
        The plug centre, drawn as a cross.
    span : float
        Half-width of the shown window around the socket centre, m.
    """
    import matplotlib
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    dpi = 100
    figure = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    axes = figure.add_axes([0.14, 0.1, 0.82, 0.8])
    centre = np.asarray(world.socket_position, dtype=float)
    if view is not None and view.pdf is not None:
        pdf = np.asarray(view.pdf, dtype=float).sum(axis=0)  # marginal over x: (ny, nz)
        lower, upper = np.asarray(view.lower, float), np.asarray(view.upper, float)
        if pdf.max() > 0:
            axes.imshow(pdf.T, origin="lower", extent=(lower[1], upper[1], lower[2], upper[2]), cmap="Reds",
                        aspect="auto", interpolation="nearest", vmin=0.0, vmax=pdf.max())
    if view is not None and view.points is not None:
        points = np.asarray(view.points, dtype=float)
        sizes = 4.0 if view.weights is None else 2 + 60 * np.asarray(view.weights) / max(np.max(view.weights), 1e-300)
        axes.scatter(points[:, 1], points[:, 2], s=sizes, c="red", alpha=0.5, linewidths=0)
    for box in world.socket_boxes:
        axes.add_patch(Rectangle((box.lower[1], box.lower[2]), box.size[1], box.size[2], fill=False,
                                 edgecolor="0.3", linewidth=0.8))
    axes.scatter(world.holes[:, 1], world.holes[:, 2], s=8, c="black", marker="o")
    if true_position is not None:
        axes.scatter([true_position[1]], [true_position[2]], s=60, c="blue", marker="x", label="plug")
        if view is not None and view.direction is not None:
            direction = np.asarray(view.direction, dtype=float)
            axes.annotate("", xy=(true_position[1] + 0.03 * direction[1], true_position[2] + 0.03 * direction[2]),
                          xytext=(true_position[1], true_position[2]),
                          arrowprops=dict(arrowstyle="->", color="gold", linewidth=2))
    if view is not None and view.map_position is not None:
        axes.scatter([view.map_position[1]], [view.map_position[2]], s=40, facecolors="none", edgecolors="green",
                     label="MAP")
    axes.set_xlim(centre[1] + span, centre[1] - span)  # +y to the left, as the teacher sees the wall
    axes.set_ylim(centre[2] - span, centre[2] + span)
    axes.set_xlabel("y [m]")
    axes.set_ylabel("z [m]")
    axes.set_title(title, fontsize=9)
    axes.tick_params(labelsize=7)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    from PIL import Image
    buffer.seek(0)
    image = np.asarray(Image.open(buffer).convert("RGB"))
    return image


def compose(scene: np.ndarray, panel: np.ndarray) -> np.ndarray:
    """Scene and panel side by side (same height; the shorter is padded with white)."""
    height = max(scene.shape[0], panel.shape[0])

    def pad(image: np.ndarray) -> np.ndarray:
        out = np.full((height, image.shape[1], 3), 255, dtype=np.uint8)
        out[:image.shape[0]] = image[..., :3]
        return out

    return np.concatenate([pad(scene), pad(panel)], axis=1)


def save_png(path: str | os.PathLike, frame: np.ndarray) -> None:
    """Write ``frame`` (H, W, 3) uint8 as a PNG file."""
    from PIL import Image
    buffer = io.BytesIO()
    Image.fromarray(np.asarray(frame, dtype=np.uint8)).save(buffer, format="PNG")
    write_bytes(path, buffer.getvalue())  # atomic; a symlinked target is refused


def save_gif(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float = 10.0) -> None:
    """Write ``frames`` (each (H, W, 3) uint8) as an animated GIF at ``fps`` frames per second.

    Raises
    ------
    ValueError
        No frames, or fps not positive.
    """
    from PIL import Image
    if len(frames) == 0:
        raise ValueError("frames is empty")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps!r}")
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    buffer = io.BytesIO()
    images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:],
                   duration=int(round(1000 / fps)), loop=0)
    write_bytes(path, buffer.getvalue())  # atomic; a symlinked target is refused


class RolloutRenderer:
    """Collects composed frames of a rollout: ``renderer.capture(view)`` after each step you keep.

    Parameters
    ----------
    env : SocketEnvironment
    camera : str
        MJCF camera ("side", "front" or "close").
    width, height : int
        Scene image size; the belief panel is ``height`` square.
    """

    def __init__(self, env, camera: str = "close", width: int = 480, height: int = 360) -> None:
        self.env = env
        self.camera = camera
        self.width = width
        self.height = height
        self.frames_: list[np.ndarray] = []

    def capture(self, view: BeliefView | None = None) -> np.ndarray:
        """Render the current state with ``view`` beside it; store and return the frame."""
        physics = self.env.physics
        scene = render_scene(physics, self.width, self.height, self.camera)
        panel = belief_panel(view, physics.world, physics.plug_position(), width=self.height, height=self.height,
                             title=f"t = {physics.data.time:.2f} s")
        frame = compose(scene, panel)
        self.frames_.append(frame)
        return frame

    def save_gif(self, path: str | os.PathLike, fps: float = 10.0) -> None:
        save_gif(path, self.frames_, fps)

    def save_pngs(self, directory: str | os.PathLike, prefix: str = "frame") -> list[str]:
        """Write every frame as ``directory/prefix_0000.png``...; returns the paths."""
        os.makedirs(directory, exist_ok=True)
        paths = []
        for i, frame in enumerate(self.frames_):
            path = os.path.join(os.fspath(directory), f"{prefix}_{i:04d}.png")
            save_png(path, frame)
            paths.append(path)
        return paths
