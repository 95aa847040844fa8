"""Per-joint torque saturation and the control loop's torque shaping (the last stages
of eq. 2's command)."""
from __future__ import annotations

import numpy as np

from .jit import inlined_kernel, kernel


@kernel
def saturate_torque(torque_nm, limit_nm, torque_out, saturated_out):
    """Clip each joint torque to ±limit into ``torque_out``; ``saturated_out`` = 1.0 where clipped."""
    for i in range(torque_nm.shape[0]):
        value = min(max(torque_nm[i], -limit_nm[i]), limit_nm[i])
        torque_out[i] = value
        saturated_out[i] = 1.0 if value != torque_nm[i] else 0.0


def saturate_torque_nm(torque_nm: np.ndarray, limit_nm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clip each joint torque to ±limit; returns (clipped torque, bool mask of clipped joints)."""
    torque, saturated = np.empty(len(torque_nm)), np.empty(len(torque_nm))
    saturate_torque(np.asarray(torque_nm, dtype=float), np.asarray(limit_nm, dtype=float), torque, saturated)
    return torque, saturated.astype(bool)


@kernel
def shape_torque_into(unsaturated_nm, joint_limit_nm, field_damping_nm, wall_nm, last_task_nm, max_change_nm,
                      limit_nm, command_out, task_out, limited_out, saturated_out):
    """The loop's command from a tick's unsaturated torque: the task part (everything but
    the constraint fields ``τ_JLA + field damping − τ_CC``) rate-limited against
    ``last_task_nm`` (each joint changes by at most ``max_change_nm``; no limit when it
    is ≤ 0 or there is no last task, an empty array), plus the fields (never limited),
    then saturated. Fills the command, the limited task and the rate-limited and
    saturated masks (1.0 where so)."""
    n = unsaturated_nm.shape[0]
    limit_rate = max_change_nm > 0.0 and last_task_nm.shape[0] == n
    for i in range(n):
        fields = joint_limit_nm[i] + field_damping_nm[i] - wall_nm[i]
        task = unsaturated_nm[i] - fields
        limited_out[i] = 0.0
        if limit_rate:
            change = task - last_task_nm[i]
            if abs(change) > max_change_nm:
                task = last_task_nm[i] + min(max(change, -max_change_nm), max_change_nm)
                limited_out[i] = 1.0
        task_out[i] = task
        value = task + fields
        command_out[i] = min(max(value, -limit_nm[i]), limit_nm[i])
        saturated_out[i] = 1.0 if command_out[i] != value else 0.0


@kernel
def largest_magnitude(values):
    """max |v_i| (0 for no values)."""
    peak = 0.0
    for i in range(values.shape[0]):
        peak = max(peak, abs(values[i]))
    return peak


@inlined_kernel
def limit_motion_rise(motion_nm, last_scales, period_s, settings):
    """The motion torque's rise limit, in place on ``motion_nm``: its largest joint entry
    rises at most ``settings.motion_rise_nm_per_s`` over the step's ``period_s`` (the
    configured one when 0, unknown) beyond ``settings.motion_rise_free_nm``, from the last
    tick's peak (``last_scales[3]``), and falls at once. One scale on the whole vector, ≤ 1
    like λ, so the energy bound still holds. Below the free size it is not limited: a rate
    limit on small torques around an equilibrium is a lag in the spring's loop (a limit
    cycle where the spring is stiff). Returns (the scale, the peak after it: where the next
    tick's rise starts, before the power cap's scale, which has its own rate; compounding
    the two would hold the torque down)."""
    scale = 1.0
    if last_scales.shape[0] >= 4 and settings.motion_rise_nm_per_s > 0.0:
        peak = largest_magnitude(motion_nm)
        allowed = max(last_scales[3] + settings.motion_rise_nm_per_s
                      * (period_s if period_s > 0.0 else settings.loop_period_s), settings.motion_rise_free_nm)
        if peak > allowed:
            scale = allowed / peak
            for i in range(motion_nm.shape[0]):
                motion_nm[i] *= scale
    return scale, largest_magnitude(motion_nm)


@kernel
def all_finite(values):
    """True when every value is finite."""
    for i in range(values.shape[0]):
        if not np.isfinite(values[i]):
            return False
    return True
