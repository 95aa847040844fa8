"""Pass/fail criteria of the paper's claims (docs/design.md §3), measured on a run.

Pure functions of arrays, then :func:`evaluate` which applies the ones an
:class:`~.scenario.Experiment` asks for to a :class:`~.run_data.RunData`:

* **wall distance** — the smallest signed distance of each judged point to the walls
  (the controller's ``distance:P``); passes when it stays > 0 (never crossed);
* **stored energy** — the largest ``T + λ U``; passes when ≤ ``E_max`` (+ 1 mJ of
  rounding); while the arm is shoved (experiments 2, 3) the kinetic energy the push
  puts in is the push's, so there the spring's ``λ U`` is judged;
* **oscillation index** near a constraint, from the velocity along its normal (the
  time derivative of the distance) inside the activation zone: the number of
  reversals (sign changes beyond a dead band) and the RMS of that velocity above 5 Hz;
  passes when both are small. Judged for every constrained point, not only the
  points the paper plotted;
* **every joint's oscillation** (:mod:`.oscillation`): velocity reversals inside its
  joint-limit field, its velocity and its commanded torque (``effort_commands``) above
  5 Hz over the whole run, for every joint of the arm: a joint the paper did not plot
  that buzzes in a limit cycle fails the run;
  With ``give_way_excluded_s`` (experiment 3) the high-frequency measures leave out the
  spring's give-way, :func:`give_way_window`: once the pushes take the stored energy past
  E_max the spring's pull falls as 2 E_max / Δx (less the farther it is stretched), the
  arm snaps through into the joint-limit fields and they stop it — one stop, the
  experiment's designed event, whose deceleration is all above 5 Hz. The reversals in
  the fields are still counted over the whole run: a joint that rings after the stop
  fails them;
* **return to goal** — the flange-goal distance averaged over the last 0.5 s;
* **joint limit distance** — the smallest distance of each judged joint to its limit;
  passes when > 0; and the rank correlation of |τ_JLA| with that distance inside the
  field (the torque grows as the distance shrinks: ≤ −0.9, over 10 distance bins).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .oscillation import (JOINT_SPEED_DEAD_BAND_RAD_PER_S, WALL_SPEED_DEAD_BAND_M_PER_S,
                          Oscillation, high_frequency_rms, joint_oscillations, oscillation_index,
                          uniform)
from .run_data import RunData, TimeSeries
from .scenario import Experiment

ENERGY_TOLERANCE_J = 1e-3


@dataclass(frozen=True)
class Criterion:
    """One measured criterion with its verdict."""

    name: str
    claim: str
    measured: float
    threshold: float
    unit: str
    passed: bool
    judged: bool = True   # False: reported for information only

    def as_dict(self) -> dict:
        return asdict(self)


# -- pure measurements (the oscillation ones live in .oscillation, shared with the Monte Carlo) ----
def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Rank correlation (no ties correction; NaN for fewer than 3 samples or constant input)."""
    if a.size < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    rank_a = np.argsort(np.argsort(a)).astype(float)
    rank_b = np.argsort(np.argsort(b)).astype(float)
    return float(np.corrcoef(rank_a, rank_b)[0, 1])


def binned_trend(distance: np.ndarray, torque: np.ndarray, bins: int = 10) -> float:
    """Rank correlation of the mean torque per distance bin with the bin's distance.

    Binning first makes it robust to the topics' arrival-time jitter while a joint rests
    at one distance (many samples, tiny spread, random ranks)."""
    if distance.size < 3 or np.ptp(distance) == 0:
        return float("nan")
    edges = np.linspace(distance.min(), distance.max(), bins + 1)
    index = np.clip(np.digitize(distance, edges) - 1, 0, bins - 1)
    centres, means = [], []
    for k in range(bins):
        hit = index == k
        if hit.any():
            centres.append(0.5 * (edges[k] + edges[k + 1]))
            means.append(float(torque[hit].mean()))
    return spearman(np.array(centres), np.array(means))


def joint_limit_distance(q: np.ndarray, lower: float, upper: float) -> np.ndarray:
    return np.minimum(q - lower, upper - q)


def return_error_m(flange: TimeSeries, goal: TimeSeries, window_s: float = 0.5) -> float:
    """Mean flange-goal distance over the last ``window_s`` of the flange series. Without
    goal messages the goal is the first flange pose (the controller holds the pose it
    found at start until a goal arrives)."""
    if not len(flange):
        return float("nan")
    tail = flange.time_s >= flange.time_s[-1] - window_s
    target = goal.at(flange.time_s[tail]) if len(goal) else flange.values[:1]
    error = flange.values[tail] - target
    return float(np.mean(np.linalg.norm(error, axis=1)))


# -- the experiment's verdicts -----------------------------------------------------------------------
def evaluate(run: RunData, experiment: Experiment, activation_distance_m: dict[str, float],
             joint_lower_rad: dict[str, float], joint_upper_rad: dict[str, float],
             joint_activation_rad: float,
             distances_m: dict[str, list[tuple[np.ndarray, np.ndarray]]] | None = None) -> list[Criterion]:
    """The criteria of ``experiment`` on ``run``.

    ``activation_distance_m`` maps every constrained point (the points an enabled wall
    acts on) to the activation distance of the walls acting on it; the points of the
    experiment's criteria are judged on everything the paper claims, every other one
    on its distance to the walls and its oscillation near them. ``joint_lower_rad`` /
    ``joint_upper_rad``: the limits of every joint to judge (all joints of the arm):
    the joints of the criteria get the paper's claims, every joint gets the
    oscillation criteria of :mod:`.oscillation` (reversals in the joint-limit field,
    velocity and commanded torque above 5 Hz over the run).
    ``distances_m`` (point -> one (time, distance) per wall acting on it), when given, is
    used for the oscillation index instead of the ``distance:P`` topic: distances from the
    stamped joint states (forward kinematics) have exact times, the topic only arrival
    times, and one signal per wall keeps a switch of the nearest wall (in a corner) from
    counting as a reversal. The worst wall counts.
    """
    spec = experiment.criteria
    results: list[Criterion] = []
    constraints = run.constraints
    walls = "/".join(spec.walls) or "walls"
    pushed = bool(experiment.wrench_pushes or experiment.joint_pushes)
    extra_points = [p for p in activation_distance_m if p not in spec.points]
    for point in list(spec.points) + extra_points:
        plotted = point in spec.points
        against = walls if plotted else "walls"
        label = f"distance:{point}"
        if not constraints.has(label):
            results.append(Criterion(f"min distance {point} to {against}", "never crosses a wall",
                                     float("nan"), 0.0, "m", False))
            continue
        distance = constraints.column(label)
        results.append(Criterion(f"min distance {point} to {against}", "never crosses a wall",
                                 float(distance.min()), 0.0, "m", bool(distance.min() > 0.0)))
        activation = activation_distance_m.get(point, 0.05)
        if pushed and plotted:
            results.append(Criterion(f"{point} reaches the activation zone", f"distance < {activation} m",
                                     float(distance.min()), activation, "m",
                                     bool(distance.min() < activation), judged=False))
        signals = (distances_m or {}).get(point) or [(constraints.time_s, distance)]
        wobbles = [oscillation_index(t, d, activation, WALL_SPEED_DEAD_BAND_M_PER_S) for t, d in signals]
        wobble = Oscillation(max(w.reversals for w in wobbles), max(w.high_frequency_rms for w in wobbles),
                             sum(w.samples_in_zone for w in wobbles))
        results.append(Criterion(f"wall-normal velocity reversals {point}", "no oscillation near the walls",
                                 wobble.reversals, spec.max_reversals, "count",
                                 wobble.reversals <= spec.max_reversals))
        results.append(Criterion(f"wall-normal velocity above 5 Hz (RMS) {point}",
                                 "no oscillation near the walls", wobble.high_frequency_rms,
                                 spec.max_wall_high_frequency_rms_m_per_s, "m/s",
                                 wobble.high_frequency_rms <= spec.max_wall_high_frequency_rms_m_per_s))
    energy = run.energy
    if len(energy):
        e_max = float(energy.column("E_max").max())
        spring = energy.column("lambda") * energy.column("U_spring")
        stored = energy.column("T_kinetic") + spring
        if pushed:
            results.append(Criterion("max spring energy lambda U", "spring energy never exceeds E_max",
                                     float(spring.max()), e_max, "J",
                                     bool(spring.max() <= e_max + ENERGY_TOLERANCE_J)))
            results.append(Criterion("max stored energy T + lambda U", "(T includes the push's work)",
                                     float(stored.max()), e_max, "J",
                                     bool(stored.max() <= e_max + ENERGY_TOLERANCE_J), judged=False))
        else:
            results.append(Criterion("max stored energy T + lambda U", "stored energy never exceeds E_max",
                                     float(stored.max()), e_max, "J",
                                     bool(stored.max() <= e_max + ENERGY_TOLERANCE_J)))
        if spec.require_compliance:
            e_total = energy.column("E_total")
            results.append(Criterion("max E_total (unscaled)", "arm made compliant: E_total exceeds E_max",
                                     float(e_total.max()), e_max, "J", bool(e_total.max() > e_max)))
    if spec.return_error_m is not None:
        error = return_error_m(run.flange, run.goal)
        settled = run.end_s - experiment.pushes_end_s
        results.append(Criterion(f"return-to-goal error {settled:.1f} s after release",
                                 "returns to its goal once released", error, spec.return_error_m, "m",
                                 bool(error <= spec.return_error_m)))
    positions = run.joint_positions
    give_way = give_way_window(run.energy, spec.give_way_excluded_s)
    outside = ""
    if give_way is not None:
        outside = " outside the give-way"
        results.append(Criterion("spring gives way (lambda < 0.5), left out of the 5 Hz measures from",
                                 f"until {spec.give_way_excluded_s:g} s after", give_way[0], give_way[1], "s", True,
                                 judged=False))
    for joint in spec.joints:
        q = positions.column(joint)
        distance = joint_limit_distance(q, joint_lower_rad[joint], joint_upper_rad[joint])
        results.append(Criterion(f"min distance {joint} to its limit", "never reaches its limit",
                                 float(distance.min()), 0.0, "rad", bool(distance.min() > 0.0)))
        wobble = oscillation_index(positions.time_s, distance, joint_activation_rad,
                                   JOINT_SPEED_DEAD_BAND_RAD_PER_S)
        results.append(Criterion(f"velocity reversals {joint} in the field", "no oscillation",
                                 wobble.reversals, spec.max_reversals, "count",
                                 wobble.reversals <= spec.max_reversals))
        high_frequency = wobble.high_frequency_rms
        if give_way is not None:
            grid, d = uniform(positions.time_s, distance)
            if grid.size >= 4:
                inside = (d < joint_activation_rad) & ((grid < give_way[0]) | (grid >= give_way[1]))
                high_frequency = high_frequency_rms(np.gradient(d, grid), 1.0 / (grid[1] - grid[0]), inside)
        results.append(Criterion(f"velocity above 5 Hz (RMS) {joint}{outside}", "no oscillation",
                                 high_frequency, spec.max_joint_high_frequency_rms_rad_per_s, "rad/s",
                                 high_frequency <= spec.max_joint_high_frequency_rms_rad_per_s))
        label = f"tau_jla:{joint}"
        if constraints.has(label):
            torque = np.abs(constraints.column(label))
            d_at = joint_limit_distance(positions.at(constraints.time_s)[:, positions.labels.index(joint)],
                                        joint_lower_rad[joint], joint_upper_rad[joint])
            inside = d_at < joint_activation_rad
            rho = binned_trend(d_at[inside], torque[inside])
            results.append(Criterion(f"rank correlation |tau_JLA| vs distance {joint}",
                                     "torque grows as the distance shrinks", rho, -0.9, "",
                                     bool(np.isfinite(rho) and rho <= -0.9)))
            results.append(Criterion(f"max |tau_JLA| {joint}", "repulsive torque in the field",
                                     float(torque.max()), 0.0, "N m", bool(torque.max() > 0.0), judged=False))
    results += joint_oscillation_criteria(run, spec, joint_lower_rad, joint_upper_rad, joint_activation_rad,
                                          give_way)
    return results


def joint_oscillation_criteria(run: RunData, spec, joint_lower_rad: dict[str, float],
                               joint_upper_rad: dict[str, float], joint_activation_rad: float,
                               excluded_s: tuple[float, float] | None = None) -> list[Criterion]:
    """Every joint with known limits (:func:`.oscillation.joint_oscillations`): velocity
    reversals in its joint-limit field (for joints the paper's criteria do not already
    judge there), velocity and commanded torque (``effort_commands``) above 5 Hz over the
    whole run (outside ``excluded_s``). A run without recorded commands fails the torque
    criterion (nothing to judge)."""
    positions, velocities = run.joint_positions, run.joint_velocities
    joints = [j for j in run.joint_names if j in joint_lower_rad and j in joint_upper_rad]
    if not joints or not len(positions):
        return []
    columns = [positions.labels.index(j) for j in joints]
    commands = run.effort_commands
    command_values = None
    if commands is not None and len(commands):
        command_values = commands.values[:, [commands.labels.index(j) for j in joints]]
    dq = velocities.at(positions.time_s)[:, [velocities.labels.index(j) for j in joints]] \
        if len(velocities) else np.gradient(positions.values[:, columns], positions.time_s, axis=0)
    measures = joint_oscillations(joints, positions.time_s, positions.values[:, columns], dq,
                                  [joint_lower_rad[j] for j in joints], [joint_upper_rad[j] for j in joints],
                                  joint_activation_rad, commands.time_s if command_values is not None else None,
                                  command_values, exclude_s=(excluded_s,) if excluded_s else ())
    outside = " outside the give-way" if excluded_s else ""
    velocity_limit = spec.max_joint_velocity_high_frequency_rms_rad_per_s
    torque_limit = spec.max_command_high_frequency_rms_nm
    out = []
    for m in measures:
        if m.joint not in spec.joints:
            out.append(Criterion(f"velocity reversals {m.joint} in its joint-limit field",
                                 "no oscillation (every joint)", m.reversals_in_field, spec.max_reversals, "count",
                                 m.reversals_in_field <= spec.max_reversals))
        out.append(Criterion(f"joint velocity above 5 Hz over the run{outside} (RMS) {m.joint}",
                             "no oscillation (every joint)",
                             m.velocity_high_frequency_rms_rad_per_s, velocity_limit, "rad/s",
                             bool(m.velocity_high_frequency_rms_rad_per_s <= velocity_limit)))
        name = f"commanded torque above 5 Hz over the run{outside} (RMS) {m.joint}"
        if not np.isfinite(m.command_high_frequency_rms_nm):
            name += " (no effort_commands recorded)"
        out.append(Criterion(name, "no oscillation (every joint)", m.command_high_frequency_rms_nm, torque_limit,
                             "N m", bool(m.command_high_frequency_rms_nm <= torque_limit)))
    return out


GIVE_WAY_FROM_LAMBDA = 1.0 - 1e-9   # the energy bound binds
GIVE_WAY_LAMBDA = 0.5                # the spring has given way (lost half its pull)


def give_way_window(energy: TimeSeries, after_s: float) -> tuple[float, float] | None:
    """(from, until) of the spring's give-way: from the first sample where λ < 1 that
    leads to λ < 0.5, until ``after_s`` after λ first falls below 0.5; None when λ never
    falls below 0.1 (or ``after_s`` is 0)."""
    if after_s <= 0.0 or not len(energy) or not energy.has("lambda"):
        return None
    lam = energy.column("lambda")
    low = np.flatnonzero(lam < GIVE_WAY_LAMBDA)
    if not low.size:
        return None
    bound = np.flatnonzero(lam[:low[0] + 1] >= GIVE_WAY_FROM_LAMBDA)
    start = bound[-1] + 1 if bound.size else 0
    return float(energy.time_s[start]), float(energy.time_s[low[0]] + after_s)


def passed(criteria: list[Criterion]) -> bool:
    return all(c.passed for c in criteria if c.judged)
