"""dm-control / MuJoCo KUKA LWR4 with a wrist F/T sensor, sockets A/B/C and the §4.5 control loop.

``make_env("kuka-socket", socket="A")`` (the arm) and ``make_env("handheld-socket", ...)`` (a free
hand-held plug for the simulated teachers) return dm_env environments with the observation contract
of the kinematic search world. Rendering helpers live in :mod:`pbdpomdp.envs.kuka.render`; the robot's
angular command in :mod:`pbdpomdp.envs.kuka.orientation` (:class:`OrientationHold`) and the contact a
person feels on the hand-held plug in :mod:`pbdpomdp.envs.kuka.features` (:class:`FeltFeature`).

MuJoCo renders offscreen through EGL on headless machines: ``MUJOCO_GL`` defaults to ``egl`` here
unless the caller has set it (it must be set before dm_control is first imported).
"""
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from .env import CONTROL_TIMESTEP, ENV_NAMES, OBSERVATION_KEYS, SocketEnvironment, SocketPhysics, SocketTask, make_env  # noqa: E402
from .model import ModelConfig, build_mjcf, load_model  # noqa: E402
from .control import HybridForceConfig, ImpedanceGains, SensorNoise  # noqa: E402
from .features import FeltFeature  # noqa: E402
from .orientation import OrientationHold  # noqa: E402

__all__ = ["make_env", "ENV_NAMES", "OBSERVATION_KEYS", "CONTROL_TIMESTEP", "SocketEnvironment", "SocketPhysics",
           "SocketTask", "ModelConfig", "build_mjcf", "load_model", "HybridForceConfig", "ImpedanceGains",
           "SensorNoise", "FeltFeature", "OrientationHold"]
