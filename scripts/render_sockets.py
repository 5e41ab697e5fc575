"""Render sockets A, B and C as the MuJoCo scene has them (the one geometry of pbdpomdp.sockets).

Run: ``python scripts/render_sockets.py [OUT_DIR]`` (default docs/sockets); writes A.png, B.png, C.png,
each a close view of the socket from the front-left and from the front.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

from pbdpomdp.envs.kuka.model import ModelConfig, static_xml  # noqa: E402
from pbdpomdp.world import World  # noqa: E402


def scene(world: World) -> mujoco.MjModel:
    assets, static = static_xml(world, ModelConfig())
    xml = f"""<mujoco><visual><global offwidth="640" offheight="480"/></visual>
  <default><default class="socket"/></default>
  <asset>{assets}</asset>
  <worldbody>
    <light pos="0.3 0.2 0.3" dir="-1 -0.6 -0.8" diffuse="0.8 0.8 0.8"/>
    <light pos="0.3 -0.3 0.1" dir="-1 1 -0.2" diffuse="0.4 0.4 0.4"/>
    {static}
  </worldbody></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def render(world: World, azimuth: float, elevation: float, width: int = 480, height: int = 360) -> np.ndarray:
    model = scene(world)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    camera = mujoco.MjvCamera()
    camera.lookat[:] = world.socket_position + [0.01, 0.0, 0.0]
    camera.distance, camera.azimuth, camera.elevation = 0.17, azimuth, elevation
    with mujoco.Renderer(model, height, width) as renderer:
        renderer.update_scene(data, camera)
        return renderer.render()


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for kind in ("A", "B", "C"):
        world = World.default(kind)
        views = [render(world, azimuth=150.0, elevation=-25.0), render(world, azimuth=180.0, elevation=0.0)]
        Image.fromarray(np.concatenate(views, axis=1)).save(out / f"{kind}.png")
        print(out / f"{kind}.png")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("docs/sockets"))
