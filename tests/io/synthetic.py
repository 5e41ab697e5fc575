"""Small synthetic demonstrations for the io tests (independent of the simulated teachers).

A scripted path (``run_script``) gives true positions and velocities; a simple wrench model turns the
geometric contact feature into forces — 3 N normal force when pressing on a surface and 2.5 N lateral
force against an edge, the environment's force on the plug — plus small torques and sensor noise.
"""
from __future__ import annotations

import numpy as np

from pbdpomdp.estimation.scripted import run_script, standard_script
from pbdpomdp.io.dataset import Demonstration
from pbdpomdp.world import ContactFeature, World, feature_from_wrench


def wrench_model(features: np.ndarray, rng: np.random.Generator, noise: float = 0.05) -> np.ndarray:
    """Wrenches (T, 6) in N and N m consistent with contact feature codes (T,)."""
    features = np.asarray(features)
    force = np.zeros((len(features), 3))
    force[:, 0] += 3.0 * ((features & ContactFeature.SURFACE) > 0)
    force[:, 1] -= 2.5 * ((features & ContactFeature.EDGE_POS_Y) > 0)
    force[:, 1] += 2.5 * ((features & ContactFeature.EDGE_NEG_Y) > 0)
    force[:, 2] -= 2.5 * ((features & ContactFeature.EDGE_POS_Z) > 0)
    force[:, 2] += 2.5 * ((features & ContactFeature.EDGE_NEG_Z) > 0)
    torque = 0.03 * np.cross(np.array([0.0, 0.0, 0.05]), force)
    wrench = np.hstack([force, torque])
    return wrench + noise * rng.standard_normal(wrench.shape)


def make_demo(seed: int = 0, *, start_y: float = 0.15, start_z: float = 0.10, speed: float = 0.05,
              spin: bool = False, meta: dict | None = None, steps: int | None = None,
              tracking_noise: float = 0.002) -> Demonstration:
    """A demonstration of the standard script on socket A at 100 Hz (true position included).

    The measured velocity is the true displacement over dt plus N(0, ``tracking_noise``²) (m/s) per axis.
    """
    rng = np.random.default_rng(seed)
    world = World.default("A")
    start, moves = standard_script(start_y, start_z)
    path = run_script(world, start, moves if steps is None else moves[:2], speed=speed, dt=0.01)
    n = len(path.positions) if steps is None else min(steps, len(path.positions))
    wrench = wrench_model(path.features[:n], rng)
    time = 3.0 + 0.01 * np.arange(n)
    omega = np.zeros((n, 3))
    if spin:  # a slow twist about x and a wobble about z (rad/s)
        omega[:, 0] = 0.3 * np.sin(2 * np.pi * 0.2 * (time - time[0]))
        omega[:, 2] = 0.1
    edge_bits = 2 | 4 | 8 | 16
    edge = np.flatnonzero(path.features[:n] & edge_bits)
    info = {"teacher": 1, "group": "A", "socket": "A", "trial": seed, "success": True, "source": "test"}
    info.update(meta or {})
    return Demonstration(
        time=time, velocity=path.velocities[:n] + tracking_noise * rng.standard_normal((n, 3)), angular_velocity=omega, wrench=wrench,
        feature=feature_from_wrench(wrench), true_position=path.positions[:n], meta=info,
        edge_at=int(edge[0]) if len(edge) else None, connected_at=None,
    )
