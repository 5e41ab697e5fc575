"""The contact feature of a plug's tips as MuJoCo's own collision of the scene's solids reports it.

For checking the kinematic world (:meth:`pbdpomdp.world.World.contact_feature`, boxes rasterised at
:data:`pbdpomdp.sockets.RESOLUTION`) against the physics scene (:func:`pbdpomdp.envs.kuka.model.
build_mjcf`, the true solids): a model of the wall and socket as the MJCF has them, and a sphere of
radius ``band`` on each of the plug's three tips (a free body; a mocap body would count as static
and MuJoCo does not collide static geoms with each other). A tip is within ``band`` of a surface
exactly when its sphere collides (the holes are not cut: the kinematic world has none, its plug
connects on the face); MuJoCo's contact normal u (from the surface toward the tip) then
gives the feature's bits by the rule of h(φ) (:func:`pbdpomdp.world.feature_from_wrench`) under the
task's 3 N contact force along u: a bit is set when the directed force component 3 N |u_axis| passes
the sigmoid's centre c = 1 N, i.e. |u_axis| > 1/3 (SURFACE for u_x > 1/3, EDGE_POS_Y — the obstacle on
the +y side — for u_y < −1/3, and so on). On a box's face u is axis-aligned and the rule gives the
kinematic world's bit; on round and sloped parts and off a box's edges it gives what a pressed
plug would feel.
"""
from __future__ import annotations

import mujoco
import numpy as np

from pbdpomdp.envs.kuka.model import ModelConfig, static_xml
from pbdpomdp.world import PLUG_TIPS, ContactFeature, World

__all__ = ["ProbeScene", "HOLD_FORCE"]

#: The hybrid force law's contact force (N) under which the bits are read.
HOLD_FORCE = 3.0
_CENTRE = 1.0  # N, the sigmoid centre c of h(φ)


class ProbeScene:
    """The static scene of ``world`` with three probe spheres of radius ``band`` m on the plug's tips."""

    def __init__(self, world: World, band: float = 0.001, config: ModelConfig | None = None) -> None:
        if not (np.isfinite(band) and band > 0):
            raise ValueError(f"band must be positive, got {band}")
        assets, static = static_xml(world, config or ModelConfig(), cut_holes=False)
        probes = "\n".join(
            f'<geom name="probe{i}" type="sphere" pos="{t[0]:.9g} {t[1]:.9g} {t[2]:.9g}" size="{band:.9g}" '
            f'contype="2" conaffinity="0"/>' for i, t in enumerate(PLUG_TIPS))
        xml = f"""<mujoco><option timestep="0.001"/>
  <default><geom margin="0" gap="0"/><default class="socket"/></default>
  <asset>{assets}</asset>
  <worldbody>{static}
    <body name="plug" pos="0 0 0"><freejoint/>{probes}</body>
  </worldbody></mujoco>"""
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self._probes = {self.model.geom(f"probe{i}").id for i in range(len(PLUG_TIPS))}
        self.band = float(band)

    def feature(self, position: np.ndarray) -> int:
        """The feature code (0..31) a plug centred at ``position`` (3,) m feels by MuJoCo's collision."""
        self.data.qpos[:3] = position
        self.data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)
        threshold = _CENTRE / HOLD_FORCE
        code = 0
        for i in range(self.data.ncon):
            contact = self.data.contact[i]
            normal = np.array(contact.frame[:3])  # from geom1 toward geom2
            toward_tip = normal if contact.geom2 in self._probes else -normal
            if toward_tip[0] > threshold:
                code |= ContactFeature.SURFACE
            if toward_tip[1] < -threshold:
                code |= ContactFeature.EDGE_POS_Y
            if toward_tip[1] > threshold:
                code |= ContactFeature.EDGE_NEG_Y
            if toward_tip[2] < -threshold:
                code |= ContactFeature.EDGE_POS_Z
            if toward_tip[2] > threshold:
                code |= ContactFeature.EDGE_NEG_Z
        return int(code)

    def features(self, positions: np.ndarray) -> np.ndarray:
        """Codes (N,) int64 for plug centres ``positions`` (N, 3) m."""
        return np.array([self.feature(p) for p in np.asarray(positions, dtype=float)], dtype=np.int64)
