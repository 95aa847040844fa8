"""A desired flange pose over time, through waypoints.

Between waypoints the position is interpolated linearly and the orientation by slerp
(shortest arc); before the first waypoint the first pose holds, after the last one the
last pose holds, or, with ``loop``, the trajectory starts over (the jump from the last
waypoint back to the first is the user's to avoid, e.g. by ending where it starts).

YAML format (``config/trajectories/<name>.yaml``)::

    description: free text                 # optional
    orientation: [x, y, z, w]              # optional default for waypoints without one
    waypoints:                             # at least one; times strictly increasing
      - {time: 0.0, position: [0.2, -0.4, 0.6], orientation: [0, 0.7071068, 0, 0.7071068]}
      - {time: 3.0, position: [0.3, -0.25, 0.95]}

``time`` in s from the start (>= 0), ``position`` in m and ``orientation`` as a unit
quaternion (x, y, z, w), both in the robot's base frame. Quaternions are normalised;
one whose norm is off by more than 1 % is refused as a typo.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from energy_aware_controller.config.yaml_file import read_yaml

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.description import config_path

QUATERNION_NORM_TOLERANCE = 0.01


def slerp(q0_xyzw: np.ndarray, q1_xyzw: np.ndarray, s: float) -> np.ndarray:
    """Unit quaternion a fraction ``s`` in [0, 1] of the way from ``q0`` to ``q1`` (shortest arc)."""
    q0 = np.asarray(q0_xyzw, dtype=float)
    q1 = np.asarray(q1_xyzw, dtype=float)
    dot = float(np.dot(q0, q1))
    if dot < 0.0:  # q and -q are the same rotation: take the short way
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly equal: lerp is exact to rounding and avoids 0/0
        q = q0 + s * (q1 - q0)
        return q / np.linalg.norm(q)
    angle = math.acos(dot)
    return (math.sin((1.0 - s) * angle) * q0 + math.sin(s * angle) * q1) / math.sin(angle)


@dataclass(frozen=True)
class Waypoint:
    """One desired pose: ``time_s`` from the start, ``position_m`` and ``orientation_xyzw``
    in the base frame."""

    time_s: float
    position_m: tuple[float, float, float]
    orientation_xyzw: tuple[float, float, float, float]


@dataclass(frozen=True)
class PoseTrajectory:
    """Waypoints validated once; :meth:`sample` gives the desired pose at any time."""

    waypoints: tuple[Waypoint, ...]
    description: str = ""

    def __post_init__(self):
        if not self.waypoints:
            raise ConfigError("a trajectory needs at least one waypoint")
        times = [w.time_s for w in self.waypoints]
        for index, (earlier, later) in enumerate(zip(times, times[1:]), start=1):
            if not later > earlier:
                raise ConfigError(f"waypoint {index}: time {later} s is not after the previous "
                                  f"waypoint's {earlier} s (times must increase strictly)")

    @property
    def duration_s(self) -> float:
        return self.waypoints[-1].time_s

    def sample(self, t_s: float, loop: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Desired ``(position_m, orientation_xyzw)`` at ``t_s`` seconds after the start."""
        points = self.waypoints
        if loop and self.duration_s > 0.0:
            t_s = math.fmod(t_s, self.duration_s) if t_s >= 0.0 else t_s
        if t_s <= points[0].time_s:
            return np.array(points[0].position_m), np.array(points[0].orientation_xyzw)
        if t_s >= points[-1].time_s:
            return np.array(points[-1].position_m), np.array(points[-1].orientation_xyzw)
        times = [w.time_s for w in points]
        upper = int(np.searchsorted(times, t_s, side="right"))
        a, b = points[upper - 1], points[upper]
        s = (t_s - a.time_s) / (b.time_s - a.time_s)
        position = np.array(a.position_m) + s * (np.array(b.position_m) - np.array(a.position_m))
        return position, slerp(a.orientation_xyzw, b.orientation_xyzw, s)

    @classmethod
    def from_dict(cls, data: object, source: str = "trajectory") -> "PoseTrajectory":
        """Build from the YAML structure (see the module docstring).

        Raises:
            ConfigError: naming ``source``, the waypoint and the offending value.
        """
        if not isinstance(data, dict) or not isinstance(data.get("waypoints"), list):
            raise ConfigError(f"{source}: expected a mapping with a 'waypoints' list")
        unknown = set(data) - {"description", "orientation", "waypoints"}
        if unknown:
            raise ConfigError(f"{source}: unknown keys {sorted(unknown)}")
        default_orientation = data.get("orientation")
        waypoints = []
        for index, entry in enumerate(data["waypoints"]):
            where = f"{source}: waypoint {index}"
            if not isinstance(entry, dict):
                raise ConfigError(f"{where}: expected a mapping, got {entry!r}")
            unknown = set(entry) - {"time", "position", "orientation"}
            if unknown:
                raise ConfigError(f"{where}: unknown keys {sorted(unknown)}")
            time_s = _finite_vector(entry.get("time"), 1, f"{where} time")[0]
            if time_s < 0.0:
                raise ConfigError(f"{where}: time must be >= 0 s, got {time_s}")
            position = _finite_vector(entry.get("position"), 3, f"{where} position")
            orientation = entry.get("orientation", default_orientation)
            waypoints.append(Waypoint(time_s, position,
                                      _unit_quaternion(orientation, f"{where} orientation")))
        try:
            return cls(tuple(waypoints), str(data.get("description", "")))
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None


def load_trajectory(path: str | Path) -> PoseTrajectory:
    """Read and validate a trajectory YAML file.

    Raises:
        ConfigError: the file is missing, not YAML, or invalid (message names the file).
    """
    path = Path(path)
    return PoseTrajectory.from_dict(read_yaml(path, "trajectory"), source=str(path))


def named_trajectory_path(name: str) -> Path:
    """``config/trajectories/<name>.yaml`` of the package.

    Raises:
        ConfigError: no such trajectory (the message lists the available ones).
    """
    path = config_path(f"trajectories/{name}.yaml")
    if not path.is_file():
        available = sorted(p.stem for p in path.parent.glob("*.yaml"))
        raise ConfigError(f"no trajectory named {name!r} (available: {', '.join(available)})")
    return path


def _finite_vector(value: object, size: int, what: str) -> tuple[float, ...]:
    items = [value] if size == 1 and not isinstance(value, (list, tuple)) else value
    if not isinstance(items, (list, tuple)) or len(items) != size:
        raise ConfigError(f"{what}: expected {size} number(s), got {value!r}")
    try:
        numbers = tuple(float(v) for v in items)
    except (TypeError, ValueError):
        raise ConfigError(f"{what}: expected numbers, got {value!r}") from None
    if not all(math.isfinite(v) for v in numbers) or any(isinstance(v, bool) for v in items):
        raise ConfigError(f"{what}: expected finite numbers, got {value!r}")
    return numbers


def _unit_quaternion(value: object, what: str) -> tuple[float, float, float, float]:
    if value is None:
        raise ConfigError(f"{what}: missing (give it here or as the top-level 'orientation')")
    q = np.array(_finite_vector(value, 4, what + " [x, y, z, w]"))
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ConfigError(f"{what}: {list(value)} is not a unit quaternion (norm {norm:.4g})")
    return tuple(float(v) for v in q / norm)
