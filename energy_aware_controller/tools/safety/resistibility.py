"""Whether the joints can resist a shove: the torques that hold the arm still against it, g(q) − J_p(q)ᵀ F,
against the torque limits."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ...errors import InputError

if TYPE_CHECKING:
    from .case_runner import CaseRunner
    from .case_sampling import Shove

RESISTIBILITY_MARGIN = 0.1
"""A shove is resistible when holding the arm still against it needs at most
(1 − margin) of every joint's torque limit: the rest is what the controller needs
beyond a static hold to stop the arm, which is moving when the shove peaks."""


def shove_holding_torque_nm(jacobian_p, force_world_n, gravity_nm) -> np.ndarray:
    """Joint torques that hold the arm still against a force ``force_world_n`` (3,) on a
    point whose world-frame position Jacobian is ``jacobian_p`` (3, n), with gravity
    torques ``gravity_nm`` (n,): τ = g(q) − J_pᵀ F (the plant's M q̈ + g = τ + J_pᵀ F at rest)."""
    jacobian_p = np.asarray(jacobian_p, dtype=float)
    return np.asarray(gravity_nm, dtype=float) - jacobian_p.T @ np.asarray(force_world_n, dtype=float)


def classify_shove(holding_torques_nm, torque_limits_nm, margin: float = RESISTIBILITY_MARGIN) -> dict:
    """Whether the joints can resist a shove, from the holding torques (T, n) at the
    configurations while it is at its peak (:meth:`.case_runner.CaseRunner.holding_torques_nm`):
    resistible when at every one of them every |τ_j| ≤ (1 − ``margin``) τ_limit,j.
    Also the worst ratio |τ_j| / τ_limit,j and its joint.

    Raises:
        InputError: no configuration, shapes that do not match, or a margin outside [0, 1).
    """
    holding = np.atleast_2d(np.asarray(holding_torques_nm, dtype=float))
    limits = np.asarray(torque_limits_nm, dtype=float)
    if holding.size == 0 or holding.shape[1] != limits.shape[0]:
        raise InputError(f"holding torques of shape {holding.shape} do not match {limits.shape[0]} torque limits")
    if not (0.0 <= margin < 1.0):
        raise InputError(f"resistibility margin must be in [0, 1), got {margin!r}")
    if not (np.all(np.isfinite(holding)) and np.all(limits > 0.0)):
        raise InputError("holding torques must be finite and torque limits > 0")
    ratio = np.abs(holding) / limits
    tick, joint = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    worst = float(ratio[tick, joint])
    return {"resistible": bool(worst <= 1.0 - margin), "holding_torque_over_limit": worst,
            "worst_joint": int(joint), "margin": float(margin)}


def resistibility_metrics(runner: CaseRunner, shove: Shove, q_rad: np.ndarray, dt: float,
                          max_configurations: int = 200) -> dict:
    """:func:`classify_shove` of ``shove`` at the plant configurations of the ticks at
    which it was at its peak (at most ``max_configurations`` of them, evenly spread)."""
    times = np.arange(q_rad.shape[0]) * dt
    magnitudes = np.array([np.linalg.norm(shove.force_world_n(t)) for t in times])
    reached = np.all(np.isfinite(q_rad), axis=1)
    if shove.peak_force_n <= 0.0 or not (reached & (magnitudes > 0.0)).any():
        return {"shove_resistible": True, "shove_holding_torque_over_limit": 0.0, "shove_worst_joint": None}
    at_peak = reached & (magnitudes >= magnitudes[reached].max() * (1.0 - 1e-9))
    ticks = np.flatnonzero(at_peak)
    ticks = ticks[np.unique(np.linspace(0, ticks.size - 1, min(ticks.size, max_configurations)).astype(int))]
    forces = np.array([shove.force_world_n(times[k]) for k in ticks])
    holding = runner.holding_torques_nm(q_rad[ticks], shove.link, forces)
    verdict = classify_shove(holding, runner.controller.torque_limits_nm)
    return {"shove_resistible": verdict["resistible"],
            "shove_holding_torque_over_limit": verdict["holding_torque_over_limit"],
            "shove_worst_joint": runner.controller.joint_names[verdict["worst_joint"]]}
