"""The paper's experiments as data: what runs, for how long, and who pushes where.

One YAML file per experiment in ``config/experiments/`` (each file comments its
fields and numbers). This module reads and validates them into frozen value
types and evaluates the "human" pushes over time; it knows nothing of ROS.

A push is a trapezoid in time: zero before ``start_s``, rising linearly over
``ramp_in_s``, held for ``hold_s``, falling linearly over ``ramp_out_s``, zero after.
A wrench push acts on a link origin in the world frame (the sim's ``external_wrench``),
a joint push adds a torque to joints (the sim's ``external_joint_torques``).

``--quick`` runs a shortened form: every time in the experiment (its duration, the
push times, the trajectory's waypoint times) is multiplied by ``quick_time_scale``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ...errors import ConfigError
from ...config.yaml_file import read_yaml_mapping
from ...description import config_path

JOINT_COUNT = 7


def _finite(value: Any, name: str, source: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{source}: {name} must be a number, got {value!r}") from exc
    if not math.isfinite(number):
        raise ConfigError(f"{source}: {name} must be finite, got {value!r}")
    return number


def _non_negative(value: Any, name: str, source: str) -> float:
    number = _finite(value, name, source)
    if number < 0.0:
        raise ConfigError(f"{source}: {name} must be >= 0, got {value!r}")
    return number


def _vector(value: Any, length: int, name: str, source: str) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise ConfigError(f"{source}: {name} must be a list of {length} numbers, got {value!r}")
    return tuple(_finite(v, f"{name}[{i}]", source) for i, v in enumerate(value))


@dataclass(frozen=True)
class PushProfile:
    """Trapezoidal amplitude in [0, 1] over time (s)."""

    start_s: float
    ramp_in_s: float
    hold_s: float
    ramp_out_s: float

    @property
    def full_from_s(self) -> float:
        return self.start_s + self.ramp_in_s

    @property
    def full_until_s(self) -> float:
        return self.full_from_s + self.hold_s

    @property
    def end_s(self) -> float:
        return self.full_until_s + self.ramp_out_s

    def amplitude(self, time_s: float) -> float:
        """0 before the start and after the end, 1 while held, linear on the ramps."""
        if time_s <= self.start_s or time_s >= self.end_s:
            return 0.0
        if time_s < self.full_from_s:
            return (time_s - self.start_s) / self.ramp_in_s
        if time_s <= self.full_until_s:
            return 1.0
        return (self.end_s - time_s) / self.ramp_out_s

    def scaled(self, factor: float) -> "PushProfile":
        return PushProfile(self.start_s * factor, self.ramp_in_s * factor, self.hold_s * factor,
                           self.ramp_out_s * factor)

    @classmethod
    def from_mapping(cls, entry: Mapping, source: str) -> "PushProfile":
        values = {key: _non_negative(entry.get(key, 0.0), key, source)
                  for key in ("start_s", "ramp_in_s", "hold_s", "ramp_out_s")}
        if values["ramp_in_s"] <= 0.0 or values["ramp_out_s"] <= 0.0:
            raise ConfigError(f"{source}: ramp_in_s and ramp_out_s must be > 0 (pushes are ramped), "
                              f"got {values['ramp_in_s']!r} and {values['ramp_out_s']!r}")
        return cls(**values)


@dataclass(frozen=True)
class WrenchPush:
    """A world-frame force (N) on the origin of ``link``, shaped by ``profile``."""

    link: str
    force_world_n: tuple[float, float, float]
    profile: PushProfile

    def force_at(self, time_s: float) -> np.ndarray:
        return self.profile.amplitude(time_s) * np.asarray(self.force_world_n)


@dataclass(frozen=True)
class JointPush:
    """External joint torques (N m, one per joint), shaped by ``profile``."""

    torque_nm: tuple[float, ...]
    profile: PushProfile

    def torque_at(self, time_s: float) -> np.ndarray:
        return self.profile.amplitude(time_s) * np.asarray(self.torque_nm)


@dataclass(frozen=True)
class Criteria:
    """Pass thresholds of one experiment (docs/design.md §3); see :mod:`.criteria`."""

    walls: tuple[str, ...] = ()                # walls whose distances are judged
    points: tuple[str, ...] = ()               # constrained points judged against those walls
    max_reversals: int = 4                     # wall-normal velocity reversals inside the zone
    max_wall_high_frequency_rms_m_per_s: float = 0.005    # wall-normal velocity above 5 Hz, RMS
    max_joint_high_frequency_rms_rad_per_s: float = 0.02  # judged joints' velocity above 5 Hz in the field, RMS
    # every joint, over the whole run (README, "Oscillation criteria"):
    max_joint_velocity_high_frequency_rms_rad_per_s: float = 0.02   # joint velocity above 5 Hz, RMS
    max_command_high_frequency_rms_nm: float = 0.5                 # commanded torque above 5 Hz, RMS
    return_error_m: float | None = None        # flange-goal distance after release
    return_after_s: float = 3.0                # ... measured this long after the last push ends
    joints: tuple[str, ...] = ()               # joints judged against their limits
    require_compliance: bool = False           # E_total must exceed E_max during the pushes
    # > 0: the high-frequency criteria leave out the spring's give-way (from λ < 1 until this
    # long after λ < 0.5): a single stop by design, judged by the reversals (criteria.py)
    give_way_excluded_s: float = 0.0


@dataclass(frozen=True)
class Experiment:
    """One experiment (see the module docstring)."""

    key: str                                   # file stem, e.g. "multi_cartesian_constraints"
    number: int
    title: str
    duration_s: float
    initial_positions_rad: tuple[float, ...]
    trajectory: str | None                     # packaged trajectory name, or None: hold the start pose
    controller_overrides: Mapping[str, Any]
    wrench_pushes: tuple[WrenchPush, ...]
    joint_pushes: tuple[JointPush, ...]
    criteria: Criteria
    quick_time_scale: float
    time_scale: float = 1.0                    # 1 for the full run, quick_time_scale for --quick
    source: str = ""

    @property
    def pushes_end_s(self) -> float:
        """When the last push has ramped out (0 without pushes)."""
        ends = [p.profile.end_s for p in self.wrench_pushes] + [p.profile.end_s for p in self.joint_pushes]
        return max(ends, default=0.0)

    @property
    def push_window_s(self) -> tuple[float, float] | None:
        """(from, until) when every push is at full strength together, or None."""
        profiles = [p.profile for p in self.wrench_pushes] + [p.profile for p in self.joint_pushes]
        if not profiles:
            return None
        start = max(p.full_from_s for p in profiles)
        end = min(p.full_until_s for p in profiles)
        return (start, end) if end > start else None

    def quick(self) -> "Experiment":
        """The shortened form: every time multiplied by ``quick_time_scale``."""
        factor = self.quick_time_scale
        return replace(
            self, duration_s=self.duration_s * factor, time_scale=self.time_scale * factor,
            wrench_pushes=tuple(replace(p, profile=p.profile.scaled(factor)) for p in self.wrench_pushes),
            joint_pushes=tuple(replace(p, profile=p.profile.scaled(factor)) for p in self.joint_pushes),
            criteria=replace(self.criteria, return_after_s=self.criteria.return_after_s * factor),
        )

    def external_wrenches(self, time_s: float) -> dict[str, np.ndarray]:
        """Force on each pushed link at ``time_s`` (wrenches on the same link add up)."""
        forces: dict[str, np.ndarray] = {}
        for push in self.wrench_pushes:
            forces[push.link] = forces.get(push.link, np.zeros(3)) + push.force_at(time_s)
        return forces

    def external_joint_torques(self, time_s: float) -> np.ndarray:
        total = np.zeros(JOINT_COUNT)
        for push in self.joint_pushes:
            total += push.torque_at(time_s)
        return total


EXPERIMENT_KEYS = ("multi_cartesian_constraints", "multiple_link_restriction", "joint_limit_avoidance")
"""The packaged experiments, in the paper's order (numbers 1, 2, 3)."""


def experiment_path(key: str) -> Path:
    return config_path(f"experiments/{key}.yaml")


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate one experiment file.

    Raises:
        ConfigError: unreadable file, unknown or missing keys, bad values (the message
            names the file and the value).
    """
    path = Path(path)
    source = str(path)
    document = read_yaml_mapping(path, "experiment")
    known = {"number", "title", "duration_s", "initial_positions_rad", "trajectory", "controller_overrides",
             "wrench_pushes", "joint_pushes", "criteria", "quick_time_scale", "description"}
    unknown = sorted(set(document) - known)
    if unknown:
        raise ConfigError(f"{source}: unknown keys {unknown}; known are {sorted(known)}")
    for key in ("number", "title", "duration_s", "initial_positions_rad"):
        if key not in document:
            raise ConfigError(f"{source}: missing key {key!r}")
    duration = _finite(document["duration_s"], "duration_s", source)
    if duration <= 0.0:
        raise ConfigError(f"{source}: duration_s must be > 0, got {duration!r}")
    quick_scale = _finite(document.get("quick_time_scale", 0.5), "quick_time_scale", source)
    if not 0.0 < quick_scale <= 1.0:
        raise ConfigError(f"{source}: quick_time_scale must be in (0, 1], got {quick_scale!r}")
    wrenches = []
    for i, entry in enumerate(document.get("wrench_pushes") or []):
        where = f"{source}: wrench_pushes[{i}]"
        if not isinstance(entry, Mapping) or "link" not in entry or "force_n" not in entry:
            raise ConfigError(f"{where} needs link and force_n, got {entry!r}")
        wrenches.append(WrenchPush(str(entry["link"]), _vector(entry["force_n"], 3, "force_n", where),
                                   PushProfile.from_mapping(entry, where)))
    joints = []
    for i, entry in enumerate(document.get("joint_pushes") or []):
        where = f"{source}: joint_pushes[{i}]"
        if not isinstance(entry, Mapping) or "torque_nm" not in entry:
            raise ConfigError(f"{where} needs torque_nm, got {entry!r}")
        joints.append(JointPush(_vector(entry["torque_nm"], JOINT_COUNT, "torque_nm", where),
                                PushProfile.from_mapping(entry, where)))
    criteria_entry = document.get("criteria") or {}
    if not isinstance(criteria_entry, Mapping):
        raise ConfigError(f"{source}: criteria must be a mapping, got {criteria_entry!r}")
    criteria_fields = set(Criteria.__dataclass_fields__)
    unknown = sorted(set(criteria_entry) - criteria_fields)
    if unknown:
        raise ConfigError(f"{source}: unknown criteria {unknown}; known are {sorted(criteria_fields)}")
    criteria_values = _criteria_values(criteria_entry, f"{source}: criteria")
    overrides = document.get("controller_overrides") or {}
    if not isinstance(overrides, Mapping):
        raise ConfigError(f"{source}: controller_overrides must be a mapping of parameter names")
    trajectory = document.get("trajectory")
    return Experiment(
        key=path.stem, number=int(document["number"]), title=str(document["title"]), duration_s=duration,
        initial_positions_rad=_vector(document["initial_positions_rad"], JOINT_COUNT, "initial_positions_rad",
                                      source),
        trajectory=None if trajectory in (None, "") else str(trajectory),
        controller_overrides=dict(overrides), wrench_pushes=tuple(wrenches), joint_pushes=tuple(joints),
        criteria=Criteria(**criteria_values), quick_time_scale=quick_scale, source=source,
    )


def _criteria_values(entry: Mapping, where: str) -> dict:
    """Typed and range-checked :class:`Criteria` fields of a ``criteria:`` mapping."""
    values: dict[str, Any] = {}
    for key, value in entry.items():
        name = f"{where}.{key}"
        if key in ("walls", "points", "joints"):
            if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) and v for v in value):
                raise ConfigError(f"{name} must be a list of names, got {value!r}")
            values[key] = tuple(value)
        elif key == "require_compliance":
            if not isinstance(value, bool):
                raise ConfigError(f"{name} must be true or false, got {value!r}")
            values[key] = value
        elif key == "max_reversals":
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ConfigError(f"{name} must be a whole number >= 0, got {value!r}")
            values[key] = value
        elif key == "return_error_m" and value is None:
            values[key] = None
        else:
            values[key] = _non_negative(value, key, where)
            if key not in ("return_after_s", "give_way_excluded_s") and values[key] == 0.0:
                raise ConfigError(f"{name} must be > 0, got {value!r}")
    return values


def packaged_experiments() -> list[Experiment]:
    """The three experiments of the paper, in order."""
    return [load_experiment(experiment_path(key)) for key in EXPERIMENT_KEYS]


def scaled_trajectory_document(trajectory_file: str | Path, factor: float, delay_s: float = 0.0) -> dict:
    """A trajectory YAML document with every waypoint time multiplied by ``factor`` and
    shifted by ``delay_s`` (the first pose holds before its time)."""
    document = read_yaml_mapping(trajectory_file, "trajectory")
    waypoints = []
    for waypoint in document["waypoints"]:
        waypoint = dict(waypoint)
        waypoint["time"] = float(waypoint["time"]) * factor + delay_s
        waypoints.append(waypoint)
    return {**document, "waypoints": waypoints}


__all__ = ["Criteria", "EXPERIMENT_KEYS", "Experiment", "JointPush", "PushProfile", "WrenchPush",
           "experiment_path", "load_experiment", "packaged_experiments", "scaled_trajectory_document"]
