"""The Monte Carlo's cases: one random goal and one random shove, drawn from an integer seed."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ...model.pose import Pose

SHOVE_LINKS = ("link_3", "link_4", "link_5", "link_6", "link_7")
SHOVE_MAX_FORCE_N = 150.0
SHOVE_DURATION_S = (0.2, 3.0)
GOAL_KINDS = ("inside", "beyond_C1", "beyond_C2", "beyond_C3")
GOAL_KIND_PROBABILITIES = (0.4, 0.2, 0.2, 0.2)
# position boxes (base frame, m) the goals are drawn from, by kind; the walls of Table I
GOAL_BOXES_M = {
    "inside": ((0.20, -0.35, 0.20), (0.45, 0.35, 0.80)),
    "beyond_C1": ((0.55, -0.30, 0.20), (0.75, 0.30, 0.80)),
    "beyond_C2": ((0.10, -0.30, 0.95), (0.45, 0.30, 1.15)),
    "beyond_C3": ((0.25, -0.30, -0.15), (0.50, 0.30, 0.05)),
}
GOAL_MAX_TILT_RAD = 0.5


@dataclass(frozen=True)
class Shove:
    """A push on one link's origin: linear ramp up, hold, linear ramp down."""

    link: str
    direction: tuple[float, float, float]   # unit, world frame
    peak_force_n: float
    start_s: float
    duration_s: float
    ramp_s: float

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def force_world_n(self, time_s: float) -> np.ndarray:
        into = time_s - self.start_s
        if into <= 0.0 or time_s >= self.end_s:
            return np.zeros(3)
        scale = min(1.0, into / self.ramp_s, (self.end_s - time_s) / self.ramp_s)
        return scale * self.peak_force_n * np.asarray(self.direction)


@dataclass(frozen=True)
class Case:
    """One Monte Carlo case, entirely determined by ``seed`` and the run length."""

    seed: int
    goal_kind: str
    goal_position_m: tuple[float, float, float]
    goal_quaternion_xyzw: tuple[float, float, float, float]
    goal_time_s: float
    shove: Shove

    @property
    def goal(self) -> Pose:
        return Pose.from_position_quaternion(self.goal_position_m, self.goal_quaternion_xyzw)


def _random_unit_vector(rng: np.random.Generator) -> np.ndarray:
    vector = rng.normal(size=3)
    return vector / np.linalg.norm(vector)


def _rotation_about(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    x, y, z = axis
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle_rad) * skew + (1.0 - math.cos(angle_rad)) * skew @ skew


def make_case(seed: int, seconds: float, start_rotation: np.ndarray) -> Case:
    """Draw the case of ``seed`` for a run of ``seconds`` (≥ 2.5 s).

    The shove fits in the run with at least 1 s before its start and 0.5 s after its
    end to see the arm recover; its duration is shortened when the run is too short.

    Raises:
        InputError: ``seed`` negative or ``seconds`` too short.
    """
    if not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise InputError(f"seed must be an integer >= 0, got {seed!r}")
    if not (np.isfinite(seconds) and seconds >= 2.5):
        raise InputError(f"a case needs at least 2.5 s, got seconds = {seconds!r}")
    rng = np.random.default_rng(int(seed))
    kind = str(rng.choice(GOAL_KINDS, p=GOAL_KIND_PROBABILITIES))
    low, high = GOAL_BOXES_M[kind]
    position = rng.uniform(low, high)
    tilt = _rotation_about(_random_unit_vector(rng), rng.uniform(0.0, GOAL_MAX_TILT_RAD))
    goal = Pose(position, tilt @ start_rotation)
    goal_time_s = float(rng.uniform(0.0, 0.5))

    link = str(rng.choice(SHOVE_LINKS))
    direction = _random_unit_vector(rng)
    peak = float(rng.uniform(0.0, SHOVE_MAX_FORCE_N))
    duration = float(rng.uniform(*SHOVE_DURATION_S))
    earliest, latest_end = 1.0, seconds - 0.5
    duration = min(duration, latest_end - earliest)
    start = float(rng.uniform(earliest, latest_end - duration))
    ramp = min(0.2, duration / 4.0)
    shove = Shove(link, tuple(float(v) for v in direction), peak, start, duration, ramp)
    return Case(int(seed), kind, tuple(float(v) for v in position),
                tuple(float(v) for v in goal.quaternion_xyzw), goal_time_s, shove)
