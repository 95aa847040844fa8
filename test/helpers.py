"""Shared test fixtures: model paths and small builders (no ROS)."""
from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
IIWA_CONFIG = REPO / "config" / "iiwa7.yaml"
IIWA_URDF = REPO / "urdf" / "iiwa7.urdf"  # the controller's model of config/iiwa7.yaml (robot_description_file "")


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
    from energy_aware_controller.core.state_watchdog import watchdog_period_s

    latest_s = timeout_s + watchdog_period_s(timeout_s) + WATCHDOG_LATENESS_S
    assert timeout_s <= age_s <= latest_s, f"watchdog {timeout_s} s tripped {age_s} s after the last state"


def wait_until(condition, timeout_s: float, period_s: float = 0.005) -> bool:
    """Poll ``condition`` until it holds or ``timeout_s`` (monotonic) has passed; its last value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(period_s)
    return bool(condition())
