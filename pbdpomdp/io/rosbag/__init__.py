"""ROS 1 / ROS 2 bag export and import of demonstrations (rosbags 0.11, explicit typestores).

A lab records a demonstration (§4.3) as a bag with the force/torque sensor's wrench φ and the motion
capture's pose of the plug. This package writes each :class:`~pbdpomdp.io.dataset.Demonstration` as
such a bag and reads such bags — ours or another tool's — back into demonstrations. Its modules, by job:

* :mod:`~pbdpomdp.io.rosbag.codec` — the topics, message types and metadata/index formats of our
  bags, and the whole-stream codec: the geometry messages are not (de)serialised one object at a
  time but a whole stream's bytes at once with NumPy (the same bytes as rosbags' serialisers), and
  decoded at once when it can vouch for them (the bag defines the type with the known layout, every
  message is the first one's bytes but for its numbers, and rosbags reads the first and last to the
  same bits); anything else is deserialised by rosbags message by message;
* :mod:`~pbdpomdp.io.rosbag.export` — :func:`export_bag`, :func:`export_bags` (the topics written);
* :mod:`~pbdpomdp.io.rosbag.read` — :func:`import_bag`, :func:`import_bag_parts`, :func:`import_bags`, :func:`find_bags`,
  :class:`ImportResult` (what is read, and every error a bad bag raises);
* :mod:`~pbdpomdp.io.rosbag.clean` — the import's post-processing of the streams read: NaN samples
  dropped, stamps checked (a clock jumping back is refused), coverage of the wrench stream, poses and
  twists in the target frame at the wrench stamps, velocities as the slope of a local fit of the
  poses, the sensor's bias;
* :mod:`~pbdpomdp.io.rosbag.gaps` — gaps in time (a paused recording, a clock jumping forward): the
  demonstration is split there, or cut, or the bag refused (``ImportOptions.on_gap``);
* :mod:`~pbdpomdp.io.rosbag.options` — :class:`ImportOptions` and :class:`BagError`;
* :mod:`~pbdpomdp.io.rosbag._parallel` — the one helper both :func:`export_bags` and
  :func:`import_bags` run their bags through on ``n_jobs`` worker processes (joblib), with the same
  files, demonstrations, order, errors and log records whatever it is.

Every module logs to the one logger ``pbdpomdp.io.rosbag`` (:data:`log`).
"""
from pbdpomdp.io.rosbag.codec import (
    INDEX_FORMAT, INDEX_NAME, META_FORMAT, META_TOPIC, META_VERSION, POSE_STAMPED, POSE_TOPIC, POSE_TYPES, STRING,
    TRANSFORM_STAMPED, TWIST_STAMPED, TWIST_TOPIC, TWIST_TYPES, WRENCH, WRENCH_STAMPED, WRENCH_TOPIC, WRENCH_TYPES,
    BagFormat, Storage, bag_format, log,
)
from pbdpomdp.io.rosbag.export import export_bag, export_bags
from pbdpomdp.io.rosbag.options import BagError, ImportOptions
from pbdpomdp.io.rosbag.read import ImportResult, find_bags, import_bag, import_bag_parts, import_bags

__all__ = [
    "BagError", "ImportOptions", "ImportResult", "WRENCH_TOPIC", "POSE_TOPIC", "TWIST_TOPIC", "META_TOPIC",
    "export_bag", "export_bags", "find_bags", "import_bag", "import_bag_parts", "import_bags", "bag_format",
]
