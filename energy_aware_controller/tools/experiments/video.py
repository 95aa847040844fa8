"""Short videos of the experiments: the arm as recorded, the walls and their activation
zones, the pushes as arrows and the goal, rendered with MuJoCo's offscreen renderer.

The arm is the sim's own MuJoCo model of the URDF (its collision cylinders) posed at the
recorded joint positions; the walls come from the experiment's controller configuration
(each wall a thin red plate, its activation zone a transparent slab on the allowed side,
``activation_distance_m`` thick); a push on a link is an arrow at that link's origin,
pointing along the force and ending there (the push comes from outside), 1 cm per newton
(capped at 40 cm); a joint-torque push is an arrow along the joint's axis (right-hand
rule), from 10 cm off the joint, 1 cm per N m; the goal is a green sphere (4 cm). The
output is an animated GIF (plays in any browser and in Markdown), plus a still PNG of the frame
with the strongest push.

Offscreen rendering needs an OpenGL context without a display: ``MUJOCO_GL=egl``
(Mesa's EGL works headless) unless the environment says otherwise; set before MuJoCo is
imported. Without one, :func:`render_experiment_video` raises :class:`VideoError`
naming the problem.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

WALL_RGBA = (0.85, 0.15, 0.15, 0.3)
ZONE_RGBA = (1.0, 0.85, 0.2, 0.15)
PUSH_RGBA = (0.1, 0.45, 1.0, 1.0)
GOAL_RGBA = (0.1, 0.8, 0.25, 1.0)
ARROW_M_PER_N = 0.01
ARROW_MAX_M = 0.4
WALL_THICKNESS_M = 0.004
ARM_RGBA = (0.93, 0.45, 0.1, 1.0)    # KUKA orange
FLOOR_RGBA = (0.55, 0.57, 0.6, 1.0)
SKY_RGB = (236, 238, 242)            # where nothing was drawn


class VideoError(RuntimeError):
    """The video cannot be rendered; the message says why."""


@dataclass(frozen=True)
class Camera:
    """A free camera looking at ``lookat_m`` (world frame)."""

    lookat_m: tuple[float, float, float] = (0.25, 0.0, 0.45)
    distance_m: float = 2.3
    azimuth_deg: float = 75.0
    elevation_deg: float = -12.0


@dataclass(frozen=True)
class Frame:
    """What one video frame shows."""

    q_rad: np.ndarray
    link_forces_n: dict[str, np.ndarray]     # link name → world-frame force (N)
    joint_torques_nm: np.ndarray | None      # one per joint, or None
    goal_m: np.ndarray | None


class ArmRenderer:
    """Renders frames of the arm of ``urdf_path`` with ``walls`` (core VirtualWall)."""

    def __init__(self, urdf_path: str | Path, joint_names: tuple[str, ...], walls=(), width: int = 480,
                 height: int = 360, camera: Camera = Camera()):
        try:
            import mujoco

            from ...sim.simulation import Simulation

            self._mujoco = mujoco
            self.sim = Simulation.from_urdf(urdf_path, joint_names=joint_names)
            self.sim.model.vis.global_.offwidth = max(int(self.sim.model.vis.global_.offwidth), width)
            self.sim.model.vis.global_.offheight = max(int(self.sim.model.vis.global_.offheight), height)
            self.sim.model.geom_rgba[:] = ARM_RGBA
            self.sim.model.vis.headlight.ambient[:] = 0.45
            self.sim.model.vis.headlight.diffuse[:] = 0.6
            self._renderer = mujoco.Renderer(self.sim.model, height, width)
        except Exception as exc:  # noqa: BLE001 - no GL context, bad model: say which
            raise VideoError(f"cannot render with MuJoCo (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}): {exc}") from exc
        self.walls = [w for w in walls if w.enabled]
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.lookat[:] = camera.lookat_m
        self._camera.distance = camera.distance_m
        self._camera.azimuth = camera.azimuth_deg
        self._camera.elevation = camera.elevation_deg

    def close(self) -> None:
        self._renderer.close()

    def render(self, frame: Frame) -> np.ndarray:
        """One RGB image (height, width, 3), uint8."""
        mujoco, sim = self._mujoco, self.sim
        sim.reset(frame.q_rad)
        mujoco.mj_kinematics(sim.model, sim.data)
        self._renderer.update_scene(sim.data, camera=self._camera)
        scene = self._renderer.scene
        for wall in self.walls:
            self._wall(scene, wall)
        for link, force in frame.link_forces_n.items():
            force = np.asarray(force, dtype=float)
            norm = float(np.linalg.norm(force))
            if norm > 1e-6:  # the arrow ends at the link: the push comes from outside
                end = sim.body_position_m(link)
                self._arrow(scene, end - force / norm * min(norm * ARROW_M_PER_N, ARROW_MAX_M), end)
        if frame.joint_torques_nm is not None:
            for index, torque in enumerate(np.asarray(frame.joint_torques_nm, dtype=float)):
                if abs(torque) > 1e-6:
                    joint = sim.model.joint(sim.joint_names[index])
                    anchor = sim.data.xanchor[joint.id].copy()
                    axis = sim.data.xaxis[joint.id].copy()
                    start = anchor + np.sign(torque) * axis * 0.1  # outside the link's cylinder
                    self._arrow(scene, start, start + np.sign(torque) * axis
                                * min(abs(torque) * ARROW_M_PER_N, ARROW_MAX_M))
        if frame.goal_m is not None and np.all(np.isfinite(frame.goal_m)):
            self._geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [0.04, 0, 0], frame.goal_m, np.eye(3), GOAL_RGBA)
        self._geom(scene, mujoco.mjtGeom.mjGEOM_BOX, [1.2, 1.2, 0.002], [0.3, 0.0, -0.002], np.eye(3), FLOOR_RGBA)
        image = self._renderer.render().copy()
        image[(image == 0).all(axis=2)] = SKY_RGB
        return image

    # -- scene geoms -------------------------------------------------------------------
    def _geom(self, scene, kind, size, position, rotation, rgba):
        if scene.ngeom >= scene.maxgeom:
            return None
        geom = scene.geoms[scene.ngeom]
        self._mujoco.mjv_initGeom(geom, kind, np.asarray(size, dtype=float), np.asarray(position, dtype=float),
                                  np.asarray(rotation, dtype=float).reshape(9), np.asarray(rgba, dtype=np.float32))
        scene.ngeom += 1
        return geom

    def _wall(self, scene, wall) -> None:
        u, v, n = wall.axes
        rotation = np.column_stack((u, v, n))  # box axes: x along u, y along v, z along the normal
        half_u, half_v = wall.half_extents_m
        self._geom(scene, self._mujoco.mjtGeom.mjGEOM_BOX, [half_u, half_v, WALL_THICKNESS_M / 2],
                   wall.center_m, rotation, WALL_RGBA)
        zone = wall.activation_distance_m
        self._geom(scene, self._mujoco.mjtGeom.mjGEOM_BOX, [half_u, half_v, zone / 2],
                   wall.center_m + n * zone / 2, rotation, ZONE_RGBA)

    def _arrow(self, scene, start, end) -> None:
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        self._mujoco.mjv_initGeom(geom, self._mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3),
                                  np.eye(3).reshape(9), np.asarray(PUSH_RGBA, dtype=np.float32))
        self._mujoco.mjv_connector(geom, self._mujoco.mjtGeom.mjGEOM_ARROW, 0.012,
                                   np.asarray(start, dtype=float), np.asarray(end, dtype=float))
        scene.ngeom += 1


def frames_of_run(run, t0_s: float, duration_s: float, fps: float, speed: float) -> list[tuple[float, Frame]]:
    """(experiment time, frame) every 1/fps s of video, ``speed`` s of sim time per s."""
    times = t0_s + np.arange(0.0, duration_s + 1e-9, speed / fps)
    q = run.joint_positions.at(times)
    pushes = {link: series.at(times) if len(series) else np.zeros((times.size, 3))
              for link, series in run.wrench_pushes.items()}
    torques = (run.joint_torque_pushes.at(times)
               if run.joint_torque_pushes is not None and len(run.joint_torque_pushes) else None)
    goals = run.goal.at(times) if len(run.goal) else None
    frames = []
    for k, t in enumerate(times):
        frames.append((float(t - t0_s), Frame(q_rad=q[k], link_forces_n={link: f[k] for link, f in pushes.items()},
                                              joint_torques_nm=None if torques is None else torques[k],
                                              goal_m=None if goals is None else goals[k])))
    return frames


def write_gif(images: list[np.ndarray], path: Path, fps: float) -> Path:
    from PIL import Image

    pictures = [Image.fromarray(image) for image in images]
    palette = pictures[len(pictures) // 2].quantize(colors=128)  # one palette: no flicker between frames
    frames = [p.quantize(palette=palette, dither=Image.Dither.NONE) for p in pictures]
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(round(1000 / fps)), loop=0,
                   optimize=False)
    return path


def render_experiment_video(mcap: Path, experiment, output_dir: Path, t0_s: float | None = None, fps: float = 10.0,
                            speed: float = 2.0, width: int = 480, height: int = 360) -> tuple[Path, Path]:
    """``exp<N>_<key>.gif`` and a still ``exp<N>_still.png`` of the recording ``mcap``.

    Raises:
        VideoError: no GL context for offscreen rendering, or nothing to show.
    """
    from ...config.controller_config import load_controller_config
    from ...description import config_path, resolve_urdf
    from .mcap_input import read_run

    config = load_controller_config(config_path("iiwa7.yaml"), overrides=experiment.controller_overrides)
    run = read_run(mcap, config.joint_names)
    if not len(run.joint_positions):
        raise VideoError(f"{mcap}: no joint states to show")
    start = run.start_s if t0_s is None else max(t0_s, run.start_s)
    duration = min(experiment.duration_s, run.end_s - start)
    frames = frames_of_run(run, start, duration, fps, speed)
    renderer = ArmRenderer(resolve_urdf(config.robot_description_file), config.joint_names, config.walls,
                           width, height)
    try:
        images = [renderer.render(frame) for _, frame in frames]
    finally:
        renderer.close()
    output_dir.mkdir(parents=True, exist_ok=True)
    gif = write_gif(images, output_dir / f"exp{experiment.number}_{experiment.key}.gif", fps)
    strength = [sum(float(np.linalg.norm(f)) for f in frame.link_forces_n.values())
                + (float(np.abs(frame.joint_torques_nm).sum()) if frame.joint_torques_nm is not None else 0.0)
                for _, frame in frames]
    still_index = int(np.argmax(strength)) if max(strength) > 0 else len(frames) // 2
    from PIL import Image

    still = output_dir / f"exp{experiment.number}_still.png"
    Image.fromarray(images[still_index]).save(still)
    return gif, still
