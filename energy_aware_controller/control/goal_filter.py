"""The goal the spring pulls to, filtered: an addition to the paper.

The paper's spring (eqs. 4–7) pulls the flange to the goal pose H^0_d as it is given.
A goal stream arrives in steps (the experiments' trajectories at 100 Hz, a user's node
at whatever rate it runs), and every step makes the spring's wrench jump. The jump
reaches the joints through the torque rate limit as a 1 N m per ms ramp, the arm's
power τ_Mᵀ q̇ overshoots P_max, and the power cap (eq. 15 and the motion scale of
:mod:`.damping_injection`) answers with a jump of its own: with one tick of loop delay
the two beat into ~50 Hz bursts at every other goal step. Here the goal the tick sees,
H_f, follows the latest goal H_t as a first-order filter of time constant τ
(``goal_filter_time_constant_s``):

    p_f ← p_f + a (p_t − p_f),      R_f ← R_f exp(a log(R_fᵀ R_t)),      a = 1 − exp(−Δt / τ)

with Δt the time since the last tick: position along the straight line, rotation along
the geodesic, both the same share a of the way per tick, independent of the tick rate.
A step of the goal becomes a continuous goal that settles within a few τ; τ = 0 is the
paper's goal, used as given. The filter only moves the spring's rest pose: the energy
bound (eq. 12) and the power bound hold for whatever rest pose the tick sees.

Only steps the energy bound leaves alone are filtered. Stretched by Δx the spring pulls
with K Δx until its energy ½ K Δx² reaches E_max, and beyond with λ K Δx = 2 E_max / Δx,
less the farther the goal: a rest pose that moved continuously out to a far goal would
pass the peak √(2 E_max K) on its way, while the goal taken at once pulls with the
smaller 2 E_max / Δx at once. So a step whose own spring energy
``½ k_t |Δp|² + ½ k_r θ²`` (k the largest eigenvalues of K_t and K_r, θ the step's
angle) exceeds E_max is taken at once; at that boundary both pull with the same peak.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ..model.pose import Pose

SETTLED_M = 1e-9
"""Closer than this (m, and rad) the filtered goal is the goal itself."""


def filter_share(elapsed_s: float, time_constant_s: float) -> float:
    """a = 1 − exp(−Δt / τ): the share of the way to the goal one tick covers (1 when τ = 0)."""
    if time_constant_s <= 0.0:
        return 1.0
    return -math.expm1(-max(elapsed_s, 0.0) / time_constant_s)


def step_energy_j(offset_m: np.ndarray, angle_rad: float, translational_n_per_m: float,
                  rotational_nm_per_rad: float) -> float:
    """``½ k_t |Δp|² + ½ k_r θ²``: the spring energy of a step (see the module docstring)."""
    return 0.5 * translational_n_per_m * float(offset_m @ offset_m) + 0.5 * rotational_nm_per_rad * angle_rad ** 2


def filtered_goal(current: Pose, goal: Pose, elapsed_s: float, time_constant_s: float,
                  jump_energy_j: float = math.inf, translational_n_per_m: float = 0.0,
                  rotational_nm_per_rad: float = 0.0) -> Pose:
    """The filtered goal one tick of ``elapsed_s`` later; ``goal`` itself when the step
    from ``current`` has more spring energy than ``jump_energy_j`` (E_max), with the
    stiffnesses given (see the module docstring)."""
    share = filter_share(elapsed_s, time_constant_s)
    offset_m = goal.position_m - current.position_m
    rotation_vector = pin.log3(current.rotation.T @ goal.rotation)
    if share >= 1.0 or max(float(np.abs(offset_m).max()), float(np.abs(rotation_vector).max())) < SETTLED_M:
        return goal
    if step_energy_j(offset_m, float(np.linalg.norm(rotation_vector)), translational_n_per_m,
                     rotational_nm_per_rad) > jump_energy_j:
        return goal
    rotation = current.rotation @ pin.exp3(share * rotation_vector)
    return Pose.trusted(current.position_m + share * offset_m, rotation)
