"""Oscillation measures shared by the experiments, the safety Monte Carlo and the
closed-loop tests: velocity reversals inside a field's zone, and the RMS of a signal's
content above 5 Hz. Pure numpy, no ROS.

* **High-frequency content** of a signal x sampled at rate f_s: the signal minus its
  centred running median over one period of the cutoff, w = f_s / f_c samples (odd),

      x_hf[k] = x[k] − median(x[k − w//2 … k + w//2]),      RMS = sqrt(mean(x_hf²)).

  A running median is a low-pass that keeps steps and ramps: a push's start, a goal
  jump or a torque ramp stays in the low band (x_hf ≈ 0 on a step, exactly 0 on a ramp
  away from its corners), while any oscillation whose period is shorter than the window
  has a median near its centre line and passes whole into x_hf. A linear filter (a
  moving average, a Butterworth, an FFT of the record) turns a step of height A into
  x_hf of amplitude A/2 for one window, and an FFT of a record that does not end where
  it began spreads the jump from its end to its start over every band. The RMS is
  absolute (in the signal's unit), not a share of the signal's power: a joint that
  barely moves must not count as oscillating because its few µrad/s are not smooth.

* **Reversals**: sign changes of a velocity, counting only excursions beyond a dead
  band, summed over each contiguous stay inside a zone (a wall's activation zone, a
  joint-limit field).

* :func:`joint_oscillations`: for every joint, the reversals of its velocity inside its
  joint-limit field, the RMS of its velocity above 5 Hz over the whole run and the RMS
  of its commanded torque above 5 Hz over the whole run. :class:`OscillationLimits`
  holds the thresholds; the README ("Oscillation criteria") gives what each means on
  the real arm.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

HIGH_FREQUENCY_HZ = 5.0
JOINT_SPEED_DEAD_BAND_RAD_PER_S = 2e-2
WALL_SPEED_DEAD_BAND_M_PER_S = 5e-3


@dataclass(frozen=True)
class OscillationLimits:
    """Pass thresholds for every joint and every constrained point (README, "Oscillation
    criteria")."""

    max_reversals: int = 4                                   # in a zone, per run
    max_joint_velocity_high_frequency_rms_rad_per_s: float = 0.02
    max_command_high_frequency_rms_nm: float = 0.5
    max_wall_high_frequency_rms_m_per_s: float = 0.005


def uniform(time_s, values, rate_hz: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Resample a (possibly irregular) signal (N,) or (N, K) to a uniform grid at
    ``rate_hz`` (default: its median sample rate)."""
    time_s = np.asarray(time_s, dtype=float)
    values = np.asarray(values, dtype=float)
    if time_s.size < 2:
        return time_s, values
    if rate_hz is None:
        step = float(np.median(np.diff(time_s)))
        rate_hz = 1.0 / step if step > 0 else 1000.0
    grid = np.arange(time_s[0], time_s[-1], 1.0 / rate_hz)
    if values.ndim == 1:
        return grid, np.interp(grid, time_s, values)
    return grid, np.column_stack([np.interp(grid, time_s, values[:, k]) for k in range(values.shape[1])])


def count_reversals(velocity, dead_band: float) -> int:
    """Sign changes of ``velocity``, counting only excursions beyond ±``dead_band``."""
    velocity = np.asarray(velocity, dtype=float)
    sign = np.where(velocity > dead_band, 1, np.where(velocity < -dead_band, -1, 0))
    sign = sign[sign != 0]
    return int(np.count_nonzero(sign[1:] != sign[:-1]))


def reversals_in_zone(velocity, inside, dead_band: float) -> int:
    """:func:`count_reversals` summed over each contiguous run of ``inside``."""
    velocity = np.asarray(velocity, dtype=float)
    inside = np.asarray(inside, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], inside.astype(np.int8), [0]))))
    return sum(count_reversals(velocity[start:stop], dead_band) for start, stop in zip(edges[::2], edges[1::2]))


def high_pass(signal, rate_hz: float, cutoff_hz: float = HIGH_FREQUENCY_HZ) -> np.ndarray:
    """``signal`` (N,) or (N, K) minus its centred running median over one period of
    ``cutoff_hz`` (see the module docstring)."""
    signal = np.asarray(signal, dtype=float)
    if not (np.isfinite(rate_hz) and rate_hz > 0.0 and np.isfinite(cutoff_hz) and cutoff_hz > 0.0):
        raise ValueError(f"rate_hz and cutoff_hz must be finite and > 0, got {rate_hz!r}, {cutoff_hz!r}")
    width = max(int(round(rate_hz / cutoff_hz)), 1) | 1
    n = signal.shape[0]
    if n < 2 or width == 1:
        return np.zeros_like(signal)
    half = min(width // 2, n - 1)
    width = 2 * half + 1
    pad = [(half, half)] + [(0, 0)] * (signal.ndim - 1)
    # point reflection at each end (2 x[0] − x[k]): a ramp continues as a ramp, so the
    # ends of the record are not mistaken for a corner
    padded = np.pad(signal, pad, mode="reflect", reflect_type="odd")
    windows = sliding_window_view(padded, width, axis=0)      # (N, [K,] width)
    return signal - np.median(windows, axis=-1)


def high_frequency_rms(signal, rate_hz: float, mask=None, cutoff_hz: float = HIGH_FREQUENCY_HZ):
    """RMS of ``signal``'s content above ``cutoff_hz`` (:func:`high_pass`) over the
    samples where ``mask`` holds (all when None); per column for a 2-D signal. 0 where
    no sample counts."""
    signal = np.asarray(signal, dtype=float)
    if signal.shape[0] < 4:
        return 0.0 if signal.ndim == 1 else np.zeros(signal.shape[1])
    high = high_pass(signal, rate_hz, cutoff_hz)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if not mask.any():
            return 0.0 if signal.ndim == 1 else np.zeros(signal.shape[1])
        high = high[mask]
    rms = np.sqrt(np.mean(high ** 2, axis=0))
    return float(rms) if signal.ndim == 1 else rms


@dataclass(frozen=True)
class Oscillation:
    reversals: int
    high_frequency_rms: float
    samples_in_zone: int


def oscillation_index(time_s, distance, activation_distance: float, dead_band: float) -> Oscillation:
    """Oscillation of a distance signal (to a wall, to a joint limit) inside its zone
    (distance < activation): reversals of its time derivative and that derivative's RMS
    above 5 Hz, both over the samples in the zone."""
    grid, d = uniform(time_s, distance)
    if grid.size < 4:
        return Oscillation(0, 0.0, 0)
    rate_hz = 1.0 / (grid[1] - grid[0])
    velocity = np.gradient(d, grid)
    inside = d < activation_distance
    return Oscillation(reversals_in_zone(velocity, inside, dead_band),
                       high_frequency_rms(velocity, rate_hz, inside), int(inside.sum()))


@dataclass(frozen=True)
class JointOscillation:
    """One joint's oscillation measures over a run."""

    joint: str
    reversals_in_field: int                    # velocity reversals inside the joint-limit field
    samples_in_field: int
    velocity_high_frequency_rms_rad_per_s: float   # whole run
    command_high_frequency_rms_nm: float           # whole run; NaN without commands

    def as_dict(self) -> dict:
        return asdict(self)

    def failures(self, limits: OscillationLimits) -> list[str]:
        """What exceeds ``limits`` (empty: passes); a missing command counts as a failure."""
        out = []
        if self.reversals_in_field > limits.max_reversals:
            out.append(f"{self.joint}: {self.reversals_in_field} velocity reversals in the joint-limit field "
                       f"(> {limits.max_reversals})")
        if not self.velocity_high_frequency_rms_rad_per_s <= limits.max_joint_velocity_high_frequency_rms_rad_per_s:
            out.append(f"{self.joint}: velocity above 5 Hz {self.velocity_high_frequency_rms_rad_per_s:.4f} rad/s RMS "
                       f"(> {limits.max_joint_velocity_high_frequency_rms_rad_per_s})")
        if not self.command_high_frequency_rms_nm <= limits.max_command_high_frequency_rms_nm:
            out.append(f"{self.joint}: commanded torque above 5 Hz {self.command_high_frequency_rms_nm:.3f} N m RMS "
                       f"(> {limits.max_command_high_frequency_rms_nm})")
        return out


def _outside(grid_s: np.ndarray, exclude_s) -> np.ndarray | None:
    if not exclude_s:
        return None
    keep = np.ones(grid_s.shape, dtype=bool)
    for start, stop in exclude_s:
        keep &= ~((grid_s >= start) & (grid_s < stop))
    return keep


def joint_oscillations(joint_names, time_s, q_rad, dq_rad_per_s, lower_rad, upper_rad, activation_rad,
                       command_time_s=None, command_nm=None, exclude_s=()) -> list[JointOscillation]:
    """:class:`JointOscillation` of every joint.

    ``q_rad``, ``dq_rad_per_s`` (N, n) at ``time_s`` (N,); the measured velocity is used
    as it is (resampled to a uniform grid), the reversals in the field come from the
    derivative of the distance to the nearer limit. ``command_nm`` (M, n) at
    ``command_time_s`` (M,): the commanded torques (``effort_commands``).
    ``activation_rad``: one value or one per joint. ``exclude_s``: (from, until) time
    intervals left out of the RMS (the signal is filtered whole, then the samples in
    them are dropped), e.g. while someone shoves the arm.

    Raises:
        ValueError: arrays whose shapes do not match the joint names.
    """
    names = tuple(joint_names)
    n = len(names)
    q = np.asarray(q_rad, dtype=float)
    dq = np.asarray(dq_rad_per_s, dtype=float)
    time_s = np.asarray(time_s, dtype=float)
    if q.ndim != 2 or q.shape[1] != n or dq.shape != q.shape or time_s.shape != (q.shape[0],):
        raise ValueError(f"joint_oscillations: q {q.shape}, dq {dq.shape}, time {time_s.shape} "
                         f"do not match {n} joints")
    lower = np.broadcast_to(np.asarray(lower_rad, dtype=float), (n,))
    upper = np.broadcast_to(np.asarray(upper_rad, dtype=float), (n,))
    activation = np.broadcast_to(np.asarray(activation_rad, dtype=float), (n,))
    grid, dq_uniform = uniform(time_s, dq)
    rate_hz = 1.0 / (grid[1] - grid[0]) if grid.size > 1 else 1000.0
    velocity_rms = (np.atleast_1d(high_frequency_rms(dq_uniform, rate_hz, _outside(grid, exclude_s)))
                    if grid.size >= 4 else np.zeros(n))
    command_rms = np.full(n, np.nan)
    if command_nm is not None and len(command_nm):
        commands = np.asarray(command_nm, dtype=float)
        command_time_s = np.asarray(command_time_s, dtype=float)
        if commands.ndim != 2 or commands.shape[1] != n or command_time_s.shape != (commands.shape[0],):
            raise ValueError(f"joint_oscillations: commands {commands.shape} at {command_time_s.shape} times "
                             f"do not match {n} joints")
        c_grid, c_uniform = uniform(command_time_s, commands)
        if c_grid.size >= 4:
            command_rms = np.atleast_1d(high_frequency_rms(c_uniform, 1.0 / (c_grid[1] - c_grid[0]),
                                                           _outside(c_grid, exclude_s)))
        else:
            command_rms = np.zeros(n)
    out = []
    for j, name in enumerate(names):
        distance = np.minimum(q[:, j] - lower[j], upper[j] - q[:, j])
        field = oscillation_index(time_s, distance, activation[j], JOINT_SPEED_DEAD_BAND_RAD_PER_S)
        out.append(JointOscillation(name, field.reversals, field.samples_in_zone, float(velocity_rms[j]),
                                    float(command_rms[j])))
    return out
