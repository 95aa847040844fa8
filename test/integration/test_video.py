"""The experiment videos' frames (MuJoCo offscreen, EGL): they show the arm, its pixels
move when the joints do, and the walls, pushes and goal are drawn."""
from __future__ import annotations

import numpy as np
import pytest

from energy_aware_controller.config.controller_config import load_controller_config
from energy_aware_controller.model.iiwa7 import IIWA7_START_POSE_RAD
from energy_aware_controller.description import config_path, resolve_urdf
from energy_aware_controller.tools.experiments.video import ArmRenderer, Frame, write_gif

pytestmark = pytest.mark.integration

Q0 = np.array(IIWA7_START_POSE_RAD)
Q1 = np.array([0.8, 0.5, 0.0, -1.0, 0.0, 1.2, 0.0])


def orange(image: np.ndarray) -> np.ndarray:
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (r > 150) & (g > 50) & (g < 160) & (b < 90) & (r - g > 60)


def red(image):
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (r > 120) & (g < 70) & (b < 70)


def blue(image):
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (b > 150) & (r < 90) & (b - g > 40)


def green(image):
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (g > 120) & (g - r > 50) & (g - b > 30)


@pytest.fixture(scope="module")
def renderer():
    config = load_controller_config(config_path("iiwa7.yaml"))
    try:
        renderer = ArmRenderer(resolve_urdf(""), config.joint_names, config.walls, width=320, height=240)
    except Exception as exc:  # noqa: BLE001
        pytest.fail(f"offscreen rendering unavailable: {exc}")
    yield renderer
    renderer.close()


def frame(q, forces=None, torques=None, goal=None) -> Frame:
    return Frame(q_rad=np.asarray(q, dtype=float), link_forces_n=forces or {}, joint_torques_nm=torques,
                 goal_m=goal)


def test_frames_show_the_arm_and_its_pixels_move_with_the_joints(renderer):
    first = renderer.render(frame(Q0))
    again = renderer.render(frame(Q0))
    moved = renderer.render(frame(Q1))
    assert first.shape == (240, 320, 3) and first.dtype == np.uint8
    assert first.std() > 10, "blank frame"
    arm0, arm1 = orange(first), orange(moved)
    assert arm0.sum() > 500 and arm1.sum() > 500, (arm0.sum(), arm1.sum())
    assert np.array_equal(first, again)  # same joints, same picture
    assert (arm0 ^ arm1).sum() > 0.3 * arm0.sum(), "the arm's pixels did not move with the joints"


def test_walls_pushes_and_goal_are_drawn(renderer):
    plain = renderer.render(frame(Q0))
    assert red(plain).sum() > 200, "walls C1-C3 not visible"
    pushed = renderer.render(frame(Q0, forces={"link_4": np.array([0.0, 0.0, -25.0])},
                                   torques=np.array([0.0, 30.0, 0.0, 0.0, 0.0, 0.0, 0.0])))
    assert blue(pushed).sum() > blue(plain).sum() + 30, "push arrows not drawn"
    with_goal = renderer.render(frame(Q0, goal=np.array([0.45, 0.3, 0.6])))
    assert green(with_goal).sum() > green(plain).sum() + 20, "goal not drawn"


def test_gif_holds_every_frame(renderer, tmp_path):
    from PIL import Image

    images = [renderer.render(frame(Q0 + k * (Q1 - Q0) / 4)) for k in range(5)]
    path = write_gif(images, tmp_path / "arm.gif", fps=10)
    with Image.open(path) as gif:
        assert gif.n_frames == 5
        gif.seek(4)
        last = np.asarray(gif.convert("RGB"))
    assert orange(last).sum() > 500
