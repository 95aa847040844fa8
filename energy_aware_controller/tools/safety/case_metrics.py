"""What one Monte Carlo case measured: penetration and clearance per wall, stored energy, torque,
and the wall-normal and every joint's oscillation."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..experiments.oscillation import OscillationLimits, joint_oscillations

if TYPE_CHECKING:
    from .case_runner import CaseRunner
    from .case_sampling import Shove

OSCILLATION_DEADBAND_M_PER_S = 0.005   # wall-normal speeds below this are not a direction
HIGH_FREQUENCY_HZ = 5.0
OSCILLATION_LIMITS = OscillationLimits()
SHOVE_SETTLE_S = 0.5   # after a shove ends, the arm's rebound off a field is still the shove's


def _wall_geometry(wall, positions: np.ndarray):
    """(normal coordinate (T, P), on-the-rectangle mask (T, P)) of points (T, P, 3)."""
    local = np.einsum("ij,tpj->tpi", wall.axes, positions - wall.center_m)
    on_rectangle = np.all(np.abs(local[..., :2]) <= wall.half_extents_m, axis=-1)
    return local[..., 2], on_rectangle


def _extra_reversals(normal_m: np.ndarray, zone: np.ndarray, dt: float) -> int:
    """Wall-normal velocity reversals inside the zone beyond one per zone visit."""
    velocity = np.diff(normal_m) / dt
    inside = zone[1:] & zone[:-1]
    direction = np.where(np.abs(velocity) > OSCILLATION_DEADBAND_M_PER_S, np.sign(velocity), 0.0)
    extra = 0
    # visits = maximal runs of consecutive in-zone velocity samples
    edges = np.flatnonzero(np.diff(np.concatenate(([0], inside.astype(np.int8), [0]))))
    for begin, end in zip(edges[::2], edges[1::2]):
        signs = direction[begin:end]
        signs = signs[signs != 0.0]
        reversals = int(np.count_nonzero(signs[1:] != signs[:-1]))
        extra += max(0, reversals - 1)
    return extra


def _fft_high_frequency_rms_nm(torques: np.ndarray, dt: float) -> float:
    """Largest RMS, over joints, of the command's content above 5 Hz by an FFT of the
    whole record (the definition of earlier reports, kept for comparison). A record that
    does not end where it began — a goal reached, a posture changed — spreads its
    end-to-start jump over every band: a jump of A N m alone reads about A/25 N m here
    in a 6 s case. The criteria use :func:`..experiments.oscillation.high_frequency_rms`."""
    n = torques.shape[0]
    if n < 16:
        return 0.0
    spectrum = np.fft.rfft(torques - torques.mean(axis=0), axis=0)
    high = np.fft.rfftfreq(n, dt) > HIGH_FREQUENCY_HZ
    # Parseval: mean square of the signal = (2 / n^2) sum |X_k|^2 over positive frequencies
    mean_square = 2.0 * (np.abs(spectrum[high]) ** 2).sum(axis=0) / n ** 2
    return float(np.sqrt(mean_square.max()))


def case_metrics(runner: CaseRunner, positions, torques, stored, kinetic, shoved, dt) -> dict:
    """Penetration and clearance per wall, energy, torque and oscillation of one run.

    Ticks never reached (a run stopped by an error) are NaN and left out; a non-finite
    command is kept, so it shows as ``all_torques_finite: false``.
    """
    reached = np.isfinite(stored)
    positions = positions[reached]
    names = [p.name for p in runner.points]
    penetration, clearance, deepest_point, extra_reversals, approach = {}, {}, {}, 0, {}
    zone_samples = 0
    for wall in runner.walls:
        columns = [names.index(p) for p in wall.point_names]
        normal, on_rectangle = _wall_geometry(wall, positions[:, columns])
        depth = np.where(on_rectangle, -normal, -np.inf)
        worst = np.unravel_index(np.argmax(depth), depth.shape) if depth.size else None
        penetration[wall.name] = float(max(0.0, depth[worst])) if worst is not None else 0.0
        deepest_point[wall.name] = wall.point_names[worst[1]] if penetration[wall.name] > 0.0 else None
        clearance[wall.name] = float(np.where(on_rectangle, normal, np.inf).min(initial=np.inf))
        zone = on_rectangle & (normal < wall.activation_distance_m)
        zone_samples += int(zone.sum())
        # fastest approach inside the zone: what the field has to stop within its depth
        closing = -np.diff(normal, axis=0) / dt
        inside = zone[1:] & zone[:-1]
        approach[wall.name] = float(closing[inside].max(initial=0.0)) if closing.size else 0.0
        for column in range(zone.shape[1]):
            extra_reversals += _extra_reversals(normal[:, column], zone[:, column], dt)
    zone_s = zone_samples * dt
    finite_torque = bool(np.all(np.isfinite(torques[reached])))
    limits = runner.controller.torque_limits_nm
    torque_ratio = (np.nanmax(np.abs(torques[reached]), axis=0) / limits) if reached.any() \
        else np.full(limits.shape, np.nan)
    outside = reached & ~shoved
    during = reached & shoved
    # after a shove the arm keeps the kinetic energy the shove put in; the controller's
    # bound applies again from the first tick at which T is back at or below E_max
    e_max = runner.controller.config.energy_limit_j
    recovering = np.zeros_like(shoved)
    release_indices = np.flatnonzero(shoved[:-1] & ~shoved[1:]) + 1
    release = int(release_indices[0]) if release_indices.size else None
    recovery_s = None
    if shoved.any():
        first_shoved = int(np.flatnonzero(shoved)[0])
        if release is None:
            recovering[first_shoved:] = True
        else:
            back = np.flatnonzero(reached[release:] & (kinetic[release:] <= e_max))
            end = release + int(back[0]) if back.size else len(shoved)
            recovering[first_shoved:end] = True
            recovery_s = float((end - release) * dt) if back.size else None
    settled = reached & ~recovering
    after_release = reached[release:] & ~shoved[release:] if release is not None else np.zeros(0, dtype=bool)
    kinetic_after = kinetic[release:][after_release] if release is not None else np.zeros(0)
    return {
        "simulated_s": float(reached.sum() * dt),
        "penetration_m": penetration,
        "deepest_point": deepest_point,
        "clearance_m": {k: (v if np.isfinite(v) else None) for k, v in clearance.items()},
        "max_stored_energy_outside_shoves_j": float(stored[outside].max(initial=0.0)),
        "max_stored_energy_after_recovery_j": float(stored[settled].max(initial=0.0)),
        "max_kinetic_energy_outside_shoves_j": float(kinetic[outside].max(initial=0.0)),
        "max_stored_energy_during_shoves_j": float(stored[during].max(initial=0.0)),
        "kinetic_energy_at_release_j": float(kinetic_after[0]) if kinetic_after.size else None,
        "kinetic_energy_gain_after_release_j": (float(kinetic_after.max() - kinetic_after[0])
                                                if kinetic_after.size else None),
        "recovery_s": recovery_s,
        "all_torques_finite": finite_torque,
        "max_torque_over_limit": [float(v) for v in torque_ratio],
        "in_zone_point_s": zone_s,
        "max_approach_speed_in_zone_m_per_s": approach,
        "extra_wall_normal_reversals": int(extra_reversals),
        "oscillation_index_per_s": float(extra_reversals / zone_s) if zone_s > 0.0 else 0.0,
        "high_frequency_torque_rms_fft_nm": _fft_high_frequency_rms_nm(torques[reached], dt),
    }


def joint_metrics(runner: CaseRunner, q_rad, dq_rad_per_s, torques_nm, dt: float, shove: Shove | None = None) -> dict:
    """Every joint's oscillation (:func:`..experiments.oscillation.joint_oscillations`)
    from the plant's q, q̇ and the commanded torques, over the ticks the run reached:
    velocity reversals in the joint-limit field, velocity and command above 5 Hz over
    the whole run, and the same RMS outside the shove (before it, and from
    :data:`SHOVE_SETTLE_S` after its end): a shove that throws the arm against a field
    makes a thump, a limit cycle goes on after it. What exceeds :data:`OSCILLATION_LIMITS`
    outside the shove is the case's ``oscillation_failures``."""
    reached = np.all(np.isfinite(q_rad), axis=1) & np.all(np.isfinite(torques_nm), axis=1)
    names = runner.controller.joint_names
    field = runner.controller.joint_limit_field
    time_s = np.flatnonzero(reached) * dt
    n = len(names)
    if time_s.size < 4:
        return {"joint_reversals_in_field": [0] * n, "joint_velocity_high_frequency_rms_rad_per_s": [0.0] * n,
                "joint_command_high_frequency_rms_nm": [0.0] * n, "high_frequency_torque_rms_nm": 0.0,
                "joint_velocity_high_frequency_rms_outside_shove_rad_per_s": [0.0] * n,
                "joint_command_high_frequency_rms_outside_shove_nm": [0.0] * n,
                "high_frequency_torque_rms_outside_shove_nm": 0.0, "oscillation_failures": []}
    arguments = (names, time_s, q_rad[reached], dq_rad_per_s[reached], field.lower_rad, field.upper_rad,
                 field.activation_distance_rad, time_s, torques_nm[reached])
    whole = joint_oscillations(*arguments)
    exclude = ((shove.start_s, shove.end_s + SHOVE_SETTLE_S),) if shove is not None else ()
    quiet = joint_oscillations(*arguments, exclude_s=exclude)
    command = [m.command_high_frequency_rms_nm for m in whole]
    command_quiet = [m.command_high_frequency_rms_nm for m in quiet]
    return {
        "joint_reversals_in_field": [m.reversals_in_field for m in whole],
        "joint_velocity_high_frequency_rms_rad_per_s": [m.velocity_high_frequency_rms_rad_per_s for m in whole],
        "joint_command_high_frequency_rms_nm": command,
        "high_frequency_torque_rms_nm": float(max(command)),
        "joint_velocity_high_frequency_rms_outside_shove_rad_per_s": [m.velocity_high_frequency_rms_rad_per_s
                                                                       for m in quiet],
        "joint_command_high_frequency_rms_outside_shove_nm": command_quiet,
        "high_frequency_torque_rms_outside_shove_nm": float(max(command_quiet)),
        "oscillation_failures": [f for m in quiet for f in m.failures(OSCILLATION_LIMITS)],
    }
