"""Pass/fail criteria of the paper's claims (DESIGN §5), measured on a run.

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
  passes when both are small;
* **return to goal** — the flange-goal distance averaged over the last 0.5 s;
* **joint limit distance** — the smallest distance of each judged joint to its limit;
  passes when > 0; and the rank correlation of |τ_JLA| with that distance inside the
  field (the torque grows as the distance shrinks: ≤ −0.9, over 10 distance bins).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .run_data import RunData, TimeSeries
from .scenario import Experiment

HIGH_FREQUENCY_HZ = 5.0
ENERGY_TOLERANCE_J = 1e-3
WALL_SPEED_DEAD_BAND_M_PER_S = 5e-3
JOINT_SPEED_DEAD_BAND_RAD_PER_S = 2e-2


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


# -- pure measurements ---------------------------------------------------------------------------
def uniform(time_s: np.ndarray, values: np.ndarray, rate_hz: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Resample a (possibly irregular) signal to a uniform grid at ``rate_hz`` (default:
    its median sample rate)."""
    time_s = np.asarray(time_s, dtype=float)
    values = np.asarray(values, dtype=float)
    if time_s.size < 2:
        return time_s, values
    if rate_hz is None:
        step = float(np.median(np.diff(time_s)))
        rate_hz = 1.0 / step if step > 0 else 1000.0
    grid = np.arange(time_s[0], time_s[-1], 1.0 / rate_hz)
    return grid, np.interp(grid, time_s, values)


def count_reversals(velocity: np.ndarray, dead_band: float) -> int:
    """Sign changes of ``velocity``, counting only excursions beyond ±``dead_band``."""
    sign = np.where(velocity > dead_band, 1, np.where(velocity < -dead_band, -1, 0))
    sign = sign[sign != 0]
    return int(np.count_nonzero(sign[1:] != sign[:-1]))


def high_frequency_rms(velocity: np.ndarray, rate_hz: float, mask: np.ndarray,
                       cutoff_hz: float = HIGH_FREQUENCY_HZ) -> float:
    """RMS of ``velocity`` above ``cutoff_hz``, over the samples where ``mask`` holds
    (in the velocity's unit). An absolute measure: a relative share of the energy would
    call a point that barely moves (a link resting at a wall) "oscillating" whenever its
    few µm/s are not smooth. For scale: 0.1 mm of vibration at 10 Hz is ~4.4 mm/s RMS.
    """
    if not mask.any() or velocity.size < 4:
        return 0.0
    # high-pass = signal minus its centred moving average over one period of the cutoff
    # (no FFT: a non-periodic record would leak its end-to-start jump into every band)
    width = max(int(round(rate_hz / cutoff_hz)), 1)
    padded = np.pad(velocity, (width, width), mode="reflect")
    low = np.convolve(padded, np.ones(width) / width, mode="same")[width:-width]
    high = velocity - low
    return float(np.sqrt(np.mean(high[mask] ** 2)))


@dataclass(frozen=True)
class Oscillation:
    reversals: int
    high_frequency_rms: float
    samples_in_zone: int


def oscillation_index(time_s: np.ndarray, distance: np.ndarray, activation_distance: float,
                      dead_band: float) -> Oscillation:
    """Oscillation of a distance signal inside its activation zone (distance < activation).

    The velocity is the derivative of the distance on a uniform grid; reversals are
    counted per contiguous stay in the zone and summed."""
    grid, d = uniform(time_s, distance)
    if grid.size < 4:
        return Oscillation(0, 0.0, 0)
    rate_hz = 1.0 / (grid[1] - grid[0])
    velocity = np.gradient(d, grid)
    inside = d < activation_distance
    reversals = 0
    edges = np.flatnonzero(np.diff(np.concatenate(([0], inside.astype(int), [0]))))
    for start, stop in zip(edges[::2], edges[1::2]):
        reversals += count_reversals(velocity[start:stop], dead_band)
    return Oscillation(reversals, high_frequency_rms(velocity, rate_hz, inside), int(inside.sum()))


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

    ``activation_distance_m`` maps each judged point to the activation distance of the
    walls acting on it; joint limits and the joint-limit field's activation by joint name.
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
    for point in spec.points:
        label = f"distance:{point}"
        if not constraints.has(label):
            results.append(Criterion(f"min distance {point} to {walls}", "never crosses a wall",
                                     float("nan"), 0.0, "m", False))
            continue
        distance = constraints.column(label)
        results.append(Criterion(f"min distance {point} to {walls}", "never crosses a wall",
                                 float(distance.min()), 0.0, "m", bool(distance.min() > 0.0)))
        activation = activation_distance_m.get(point, 0.05)
        if pushed:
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
        results.append(Criterion(f"velocity above 5 Hz (RMS) {joint}", "no oscillation",
                                 wobble.high_frequency_rms, spec.max_joint_high_frequency_rms_rad_per_s, "rad/s",
                                 wobble.high_frequency_rms <= spec.max_joint_high_frequency_rms_rad_per_s))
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
    return results


def passed(criteria: list[Criterion]) -> bool:
    return all(c.passed for c in criteria if c.judged)
