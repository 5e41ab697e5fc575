"""What a bag import is told and how it fails: :class:`ImportOptions` and :class:`BagError`.

Shared by the reading (:mod:`~pbdpomdp.io.rosbag.read`), the clean-up of the streams read
(:mod:`~pbdpomdp.io.rosbag.clean`) and the worker helper, which all raise or pass on a
:class:`BagError` naming the file.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pbdpomdp.io.rosbag.codec import META_TOPIC, WRENCH_TOPIC

__all__ = ["BagError", "ImportOptions", "COLLECTED_ERRORS", "ON_GAP"]

#: What :attr:`ImportOptions.on_gap` may say: split the demonstration at a gap, cut it there, or refuse.
ON_GAP = ("split", "cut", "error")


class BagError(ValueError):
    """A bag that cannot be imported; the message starts with the file's path."""

    def __init__(self, path: Path | str, message: str) -> None:
        self.path = Path(path)
        # One line: a reader's error can quote a YAML document or a whole message definition.
        self.detail = " ".join(str(message).split())
        super().__init__(f"{self.path}: {self.detail}")

    def __reduce__(self):  # pickled back from an import_bags worker process
        return type(self), (self.path, self.detail)


#: The failures :func:`~pbdpomdp.io.rosbag.read.import_bags` collects per file (a bad or missing bag);
#: any other exception is a bug and is raised, with the worker's traceback when it ran in one.
COLLECTED_ERRORS: tuple[type[Exception], ...] = (BagError, FileNotFoundError)


def _rigid(transform: Any) -> np.ndarray | None:
    """A validated 4x4 rigid transform from a 4x4 array or a (rotation (3,3), translation (3,)) pair."""
    if transform is None:
        return None
    if isinstance(transform, (tuple, list)) and len(transform) == 2:
        rotation, translation = (np.asarray(a, dtype=float) for a in transform)
        if rotation.shape != (3, 3) or translation.shape != (3,):
            raise ValueError(f"transform (rotation, translation) must have shapes (3, 3) and (3,), got "
                             f"{rotation.shape} and {translation.shape}")
        matrix = np.eye(4)
        matrix[:3, :3], matrix[:3, 3] = rotation, translation
    else:
        matrix = np.array(transform, dtype=float)
        if matrix.shape != (4, 4):
            raise ValueError(f"transform must be a 4x4 matrix or (rotation, translation), got shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)) or not np.allclose(matrix[3], [0, 0, 0, 1]):
        raise ValueError(f"transform must be finite with last row [0, 0, 0, 1], got {matrix.tolist()}")
    rotation = matrix[:3, :3]
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
        raise ValueError("transform's rotation must be orthonormal with determinant +1 (a proper rotation)")
    matrix.setflags(write=False)
    return matrix


@dataclass(frozen=True)
class ImportOptions:
    """How to read a bag into a demonstration.

    Parameters
    ----------
    wrench_topic : str
        Topic of ``WrenchStamped`` (or ``Wrench``) messages; required. Its stamps are the clock.
    pose_topic : str, optional
        Topic of ``PoseStamped`` or ``TransformStamped`` messages. None: ``/optitrack/plug/pose`` if
        the bag has it. A topic named here must exist.
    twist_topic : str, optional
        Topic of ``TwistStamped`` messages (expressed in the motion-capture frame). None:
        ``/optitrack/plug/twist`` if the bag has it, else velocities are differentiated from poses.
    meta_topic : str, optional
        ``std_msgs/String`` topic holding the trial's JSON metadata (read if present).
    transform : (4, 4) array or (rotation (3, 3), translation (3,)), optional
        Rigid transform from the motion-capture frame to the target (wall) frame: p ← R p + t.
    remove_bias : bool, optional
        Subtract the sensor's bias estimated from the first still samples. None (default): unless the
        bag's metadata says the wrench is already tared.
    bias_window : float
        Seconds from the first wrench sample in which still samples are looked for (default 0.2 s).
    still_speed : float
        Speed (m/s) at or below which a sample counts as still (default 0.01 m/s).
    rotate_wrench : bool
        The wrench is in the sensor frame, rigidly attached to the tracked body: rotate it by the
        tracked orientation into the target frame (needs poses). Default False (already in the wall frame).
    smoothing : float
        Half-width (s) of the local quadratic fit used to differentiate poses (default 0.05 s).
    differentiate : bool
        Ignore any twist topic and differentiate the poses (default False).
    truncate : bool
        When the motion stream does not cover the wrench stream, cut the demonstration to the covered
        span (and record it in ``meta["import"]["truncated"]``) instead of raising (default False).
    on_gap : {"split", "cut", "error"}
        What a gap in time does (a step of a stream longer than 10 of its median periods and 0.5 s: a
        paused recording, a clock stepped forward; :mod:`~pbdpomdp.io.rosbag.gaps`): ``"split"``
        (default) makes one demonstration of each part between the gaps, ``"cut"`` keeps the first
        part, ``"error"`` refuses the bag. Each is said in one warning naming the streams and times.
    meta : dict
        Extra metadata merged over the bag's (e.g. ``{"socket": "B"}``).
    """

    wrench_topic: str = WRENCH_TOPIC
    pose_topic: str | None = None
    twist_topic: str | None = None
    meta_topic: str | None = META_TOPIC
    transform: Any = None
    remove_bias: bool | None = None
    bias_window: float = 0.2
    still_speed: float = 0.01
    rotate_wrench: bool = False
    smoothing: float = 0.05
    differentiate: bool = False
    truncate: bool = False
    on_gap: str = "split"
    meta: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("wrench_topic", "pose_topic", "twist_topic", "meta_topic"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, str) or not value):
                raise ValueError(f"{name} must be a non-empty topic name or None, got {value!r}")
        for name in ("bias_window", "still_speed", "smoothing"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite non-negative number, got {value!r}")
        if self.on_gap not in ON_GAP:
            raise ValueError(f"on_gap must be one of {', '.join(ON_GAP)}, got {self.on_gap!r}")
        if self.differentiate and self.twist_topic is not None:
            raise ValueError("differentiate=True ignores twists: do not name a twist_topic as well")
        object.__setattr__(self, "transform", _rigid(self.transform))
        try:
            object.__setattr__(self, "meta", json.loads(json.dumps(dict(self.meta))))
        except (TypeError, ValueError) as error:
            raise ValueError(f"meta must be a JSON-able dict: {error}") from None
