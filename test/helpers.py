"""Shared test fixtures: model paths and small builders (no ROS)."""
from __future__ import annotations

import os
import re
import time
from pathlib import Path

import numpy as np

# every repository path a test uses is built from here, so that the tests run from any
# working directory
REPO = Path(__file__).resolve().parents[1]
IIWA_CONFIG = REPO / "config" / "iiwa7.yaml"
IIWA_URDF = REPO / "urdf" / "iiwa7.urdf"  # the controller's model of config/iiwa7.yaml (robot_description_file "")
FASTDDS_UDP_PROFILE = REPO / "config" / "fastdds_udp_localhost.xml"
FASTDDS_WRITER_PROFILE = REPO / "config" / "fastdds_writer_heartbeat.xml"


def panda_urdf() -> Path:
    """example-robot-data's Panda, installed by the cmeel wheel."""
    import site

    for base in [*site.getsitepackages()]:
        path = Path(base) / "cmeel.prefix" / "share" / "example-robot-data" / "robots" / "panda_description" \
            / "urdf" / "panda.urdf"
        if path.is_file():
            return path
    raise FileNotFoundError("example-robot-data's panda.urdf not found")


def joint_space_inertia(controller, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M(q) from pinocchio's CRBA, symmetrised; M⁻¹; each joint's inertia 1 / (M⁻¹)_ii
    with the other joints free), for the stability oracles."""
    import pinocchio as pin

    model = controller.robot.model
    mass = pin.crba(model, model.createData(), np.asarray(q, dtype=float))
    mass = np.triu(mass) + np.triu(mass, 1).T
    mass_inverse = np.linalg.inv(mass)
    return mass, mass_inverse, 1.0 / np.diag(mass_inverse)


def random_configuration(rng: np.random.Generator, lower: np.ndarray, upper: np.ndarray,
                         margin: float = 0.3) -> np.ndarray:
    return rng.uniform(lower + margin, upper - margin)


def random_spd(rng: np.random.Generator, scale: float, anisotropy: float = 3.0) -> np.ndarray:
    """A random symmetric positive definite 3x3 with eigenvalues in [scale, anisotropy*scale]."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q @ np.diag(rng.uniform(scale, anisotropy * scale, 3)) @ q.T


def mixed_chain():
    """A pinocchio model with unaligned revolute, prismatic (aligned and not) joints,
    offsets and rotated placements, for the kernels' oracles beyond the iiwa's chain."""
    import pinocchio as pin

    model = pin.Model()
    rng = np.random.default_rng(11)
    parent = 0
    joints = [pin.JointModelRevoluteUnaligned(np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])),
              pin.JointModelPZ(), pin.JointModelRX(),
              pin.JointModelPrismaticUnaligned(np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])),
              pin.JointModelRY()]
    for i, joint in enumerate(joints):
        placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.2)
        parent = model.addJoint(parent, joint, placement, f"j{i}")
        model.addJointFrame(parent)
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
        model.addBodyFrame(f"b{i}", parent, pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.1), -1)
    return model


def power_capped_state(controller):
    """(q, dq, goal) of the iiwa whose motion power is far beyond P_max (β capped, s < 1)."""
    from energy_aware_controller.model.pose import Pose

    q = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])
    ee = controller.ee_pose(q)
    goal = Pose(ee.position_m + np.array([0.03, 0.0, -0.02]), ee.rotation)
    motion = controller.compute(q, np.zeros(7), goal).motion_torque_nm
    return q, motion / np.linalg.norm(motion) * 0.3, goal


def crc32_bitwise(data: bytes) -> int:
    """CRC-32 bit by bit: reflected polynomial 0xEDB88320, init and final XOR 0xFFFFFFFF
    (independent of zlib's, the oracle of the FRI 2.7 framing)."""
    crc = 0xFFFFFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF


# -- the controller node's watchdog, read from its log ---------------------------------------
WATCHDOG_LINE = re.compile(r"joint_states stopped (\d+) ms ago \(watchdog (\d+) ms\): stopped commanding")
# the watchdog looks every quarter of its timeout; a timer callback on a loaded machine may
# run late by up to this much more
WATCHDOG_LATENESS_S = 0.25


def wait_for_watchdog_trip(process, probe, trips_before: int, timeout_s: float) -> tuple[float, float]:
    """(age of the last state when the watchdog tripped, its timeout), both in s, read from
    the node's log line (its steady clock, the one the watchdog runs on)."""
    assert probe.spin_until(lambda: len(WATCHDOG_LINE.findall(process.output())) > trips_before, timeout_s), \
        process.output()[-2000:]
    age_ms, timeout_ms = WATCHDOG_LINE.findall(process.output())[trips_before]
    return int(age_ms) / 1000.0, int(timeout_ms) / 1000.0


def assert_trip_within_bounds(age_s: float, timeout_s: float) -> None:
    """The watchdog trips no sooner than its timeout and no later than one check period
    (a quarter of the timeout) plus WATCHDOG_LATENESS_S after it."""
    from energy_aware_controller.control.node_policies.state_watchdog import watchdog_period_s

    latest_s = timeout_s + watchdog_period_s(timeout_s) + WATCHDOG_LATENESS_S
    assert timeout_s <= age_s <= latest_s, f"watchdog {timeout_s} s tripped {age_s} s after the last state"


def wait_until(predicate, timeout_s: float, what, period_s: float = 0.005):
    """Poll ``predicate`` until it returns a true value, and return that value; fail
    (AssertionError) naming ``what`` (a string, or a callable giving one at the time of the
    failure, for a diagnosis of the state) if it has not within ``timeout_s`` (monotonic).
    The predicate is evaluated once more after the deadline, so a slow poll never fails a
    condition that holds."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            detail = what() if callable(what) else what
            raise AssertionError(f"timed out after {timeout_s} s waiting for {detail}")
        time.sleep(period_s)


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` still exists; a child of this process that has ended is
    reaped (a zombie would otherwise still answer signal 0)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        if os.waitpid(pid, os.WNOHANG)[0] == pid:
            return False
    except ChildProcessError:  # not our child: its parent reaps it
        pass
    return True
