"""Demonstration data: :class:`Demonstration` / :class:`DemoSet` (``.npz`` + JSON, no pickle) and ROS bag
import/export (:mod:`pbdpomdp.io.rosbag`, imported on use since it loads rosbags)."""
from pbdpomdp.io.dataset import DEFAULT_PRIOR, FORMAT_VERSION, DemoSet, Demonstration

__all__ = ["DEFAULT_PRIOR", "FORMAT_VERSION", "DemoSet", "Demonstration"]
