"""Offscreen frames of a rollout with the belief beside the scene (EGL through Mesa)."""
import numpy as np
import pytest
from PIL import Image

from pbdpomdp.envs.kuka import make_env
from pbdpomdp.envs.kuka.render import BeliefView, RolloutRenderer, belief_panel, save_gif
from pbdpomdp.world import World


def test_rollout_frames_png_and_gif(tmp_path):
    env = make_env("kuka-socket", socket="A", seed=0)
    env.reset()
    renderer = RolloutRenderer(env, camera="side", width=160, height=120)
    rng = np.random.default_rng(0)
    for k in range(3):
        env.step(np.array([-0.01, 0.0, 0.0]))
        renderer.capture(BeliefView(points=rng.normal([0.03, -0.08, 0.0], 0.02, (50, 3)),
                                    map_position=np.array([0.03, -0.08, 0.0]), direction=np.array([0.0, 1.0, 0.0])))
    frames = renderer.frames_
    assert len(frames) == 3 and frames[0].shape == (120, 280, 3) and frames[0].dtype == np.uint8
    assert frames[0][:, :160].std() > 5  # the scene is not blank
    paths = renderer.save_pngs(tmp_path / "png")
    assert Image.open(paths[0]).size == (280, 120)
    renderer.save_gif(tmp_path / "rollout.gif", fps=5)
    with Image.open(tmp_path / "rollout.gif") as gif:
        assert gif.n_frames == 3


def test_belief_panel_from_a_grid_pdf():
    world = World.default("C")
    pdf = np.zeros((4, 20, 20))
    pdf[:, 15, 5] = 1.0
    view = BeliefView(pdf=pdf, lower=np.array([0.0, -0.1, -0.1]), upper=np.array([0.05, 0.1, 0.1]))
    panel = belief_panel(view, world, np.array([0.05, 0.0, 0.0]), width=120, height=120)
    assert panel.shape == (120, 120, 3)
    reds = (panel[..., 0] > 80) & (panel[..., 1] < 60) & (panel[..., 2] < 80)
    assert reds.any()  # the mass is drawn
    with pytest.raises(ValueError, match="lower"):
        BeliefView(pdf=pdf)
    with pytest.raises(ValueError, match="frames"):
        save_gif("unused.gif", [])
