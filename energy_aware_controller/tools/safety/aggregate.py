"""A Monte Carlo run's worst numbers over its cases, and every case that penetrated or failed."""
from __future__ import annotations

from dataclasses import asdict

import numpy as np

from .case_metrics import OSCILLATION_LIMITS
from .resistibility import RESISTIBILITY_MARGIN


def _worst_and_centre(results: list[dict], key: str, centre=np.median, centre_name: str = "median") -> dict:
    """The largest value of a per-case metric, its case's seed, and the median (or mean) over the cases."""
    worst = max(results, key=lambda r: r[key])
    return {"max": worst[key], "seed": worst["seed"], centre_name: float(centre([r[key] for r in results]))}


def _per_joint_summary(results: list[dict], key: str) -> dict:
    """Per joint: the median and the largest of a per-joint metric over the cases, and the largest's seed."""
    values = np.array([r[key] for r in results])
    return {"median": [float(v) for v in np.median(values, axis=0)], "max": [float(v) for v in values.max(axis=0)],
            "seed": [int(results[i]["seed"]) for i in values.argmax(axis=0)]}


def aggregate(results: list[dict], e_max_j: float) -> dict:
    """The run's worst numbers, and every case that penetrated or failed, with its seed."""
    walls = list(results[0]["penetration_m"]) if results else []
    summary = {"cases": len(results), "e_max_j": e_max_j}
    summary["max_penetration_m"] = {}
    summary["min_clearance_m"] = {}
    for wall in walls:
        worst = max(results, key=lambda r: r["penetration_m"][wall])
        summary["max_penetration_m"][wall] = {"value": worst["penetration_m"][wall], "seed": worst["seed"]}
        clear = [r["clearance_m"][wall] for r in results if r["clearance_m"][wall] is not None]
        closest = min((r for r in results if r["clearance_m"][wall] is not None),
                      key=lambda r: r["clearance_m"][wall], default=None)
        summary["min_clearance_m"][wall] = (
            {"value": min(clear), "seed": closest["seed"]} if closest is not None else None)
    summary["penetrating_cases"] = [
        {"seed": r["seed"], "penetration_m": {w: v for w, v in r["penetration_m"].items() if v > 0.0},
         "deepest_point": {w: p for w, p in r["deepest_point"].items() if p}, "shove": r["shove"],
         "goal_kind": r["goal_kind"]}
        for r in results if any(v > 0.0 for v in r["penetration_m"].values())]
    summary["failed_cases"] = [{"seed": r["seed"], "error": r["error"]} for r in results if r["error"]]
    energy = max(results, key=lambda r: r["max_stored_energy_outside_shoves_j"])
    summary["max_stored_energy_outside_shoves_j"] = {
        "value": energy["max_stored_energy_outside_shoves_j"], "seed": energy["seed"]}
    summary["cases_over_e_max_outside_shoves"] = [
        r["seed"] for r in results if r["max_stored_energy_outside_shoves_j"] > e_max_j * (1.0 + 1e-9)]
    settled = max(results, key=lambda r: r["max_stored_energy_after_recovery_j"])
    summary["max_stored_energy_after_recovery_j"] = {
        "value": settled["max_stored_energy_after_recovery_j"], "seed": settled["seed"]}
    summary["cases_over_e_max_after_recovery"] = [
        r["seed"] for r in results if r["max_stored_energy_after_recovery_j"] > e_max_j * (1.0 + 1e-9)]
    gains = [r for r in results if r["kinetic_energy_gain_after_release_j"] is not None]
    gain = max(gains, key=lambda r: r["kinetic_energy_gain_after_release_j"], default=None)
    summary["max_kinetic_energy_gain_after_release_j"] = (
        {"value": gain["kinetic_energy_gain_after_release_j"], "seed": gain["seed"]} if gain else None)
    recoveries = [r["recovery_s"] for r in results if r["recovery_s"] is not None]
    summary["max_recovery_s"] = max(recoveries, default=0.0)
    summary["max_stored_energy_during_shoves_j"] = max(r["max_stored_energy_during_shoves_j"] for r in results)
    summary["all_torques_finite"] = all(r["all_torques_finite"] for r in results)
    ratios = np.array([r["max_torque_over_limit"] for r in results])
    summary["max_torque_over_limit_per_joint"] = [float(v) for v in np.nanmax(ratios, axis=0)]
    summary["cases_at_a_torque_limit"] = int(sum(max(r["max_torque_over_limit"]) >= 1.0 - 1e-9 for r in results))
    summary["oscillation_index_per_s"] = _worst_and_centre(results, "oscillation_index_per_s", np.mean, "mean")
    summary["high_frequency_torque_rms_nm"] = _worst_and_centre(results, "high_frequency_torque_rms_nm")
    summary["joint_command_high_frequency_rms_nm"] = _per_joint_summary(results, "joint_command_high_frequency_rms_nm")
    summary["joint_velocity_high_frequency_rms_rad_per_s"] = _per_joint_summary(
        results, "joint_velocity_high_frequency_rms_rad_per_s")
    summary["max_joint_reversals_in_field"] = [int(v) for v in
                                               np.array([r["joint_reversals_in_field"] for r in results]).max(axis=0)]
    summary["high_frequency_torque_rms_outside_shove_nm"] = _worst_and_centre(
        results, "high_frequency_torque_rms_outside_shove_nm")
    fft = _worst_and_centre(results, "high_frequency_torque_rms_fft_nm")
    summary["high_frequency_torque_rms_fft_nm"] = {"max": fft["max"], "median": fft["median"]}
    summary["oscillation_limits"] = asdict(OSCILLATION_LIMITS)
    summary["oscillating_cases"] = [{"seed": r["seed"], "failures": r["oscillation_failures"]}
                                    for r in results if r["oscillation_failures"]]
    # penetration judged on the shoves the joints can resist (classify_shove)
    resistible = [r for r in results if r["shove_resistible"]]
    summary["resistibility_margin"] = RESISTIBILITY_MARGIN
    summary["resistible_cases"] = len(resistible)
    summary["irresistible_cases"] = [
        {"seed": r["seed"], "holding_torque_over_limit": r["shove_holding_torque_over_limit"],
         "joint": r["shove_worst_joint"], "penetration_m": max(r["penetration_m"].values(), default=0.0)}
        for r in results if not r["shove_resistible"]]
    summary["penetrating_resistible_cases"] = [
        {"seed": r["seed"], "penetration_m": {w: v for w, v in r["penetration_m"].items() if v > 0.0},
         "holding_torque_over_limit": r["shove_holding_torque_over_limit"],
         "max_approach_speed_in_zone_m_per_s": r["max_approach_speed_in_zone_m_per_s"]}
        for r in resistible if any(v > 0.0 for v in r["penetration_m"].values())]
    deepest = max(results, key=lambda r: max(r["penetration_m"].values(), default=0.0), default=None)
    summary["worst_case"] = None if deepest is None else {
        "seed": deepest["seed"], "penetration_m": max(deepest["penetration_m"].values(), default=0.0),
        "wall": max(deepest["penetration_m"], key=deepest["penetration_m"].get) if deepest["penetration_m"] else None,
        "resistible": deepest["shove_resistible"],
        "holding_torque_over_limit": deepest["shove_holding_torque_over_limit"],
        "high_frequency_torque_rms_nm": deepest["high_frequency_torque_rms_nm"]}
    summary["command_delay_ticks"] = results[0]["command_delay_ticks"] if results else None
    summary["controller_loop_delay_ticks"] = results[0]["controller_loop_delay_ticks"] if results else None
    summary["encoder_resolution_rad"] = results[0]["encoder_resolution_rad"] if results else None
    summary["rate_limited_ticks_with_wall_active"] = int(sum(r["rate_limited_ticks_with_wall_active"]
                                                             for r in results))
    summary["wall_active_ticks"] = int(sum(r["wall_active_ticks"] for r in results))
    summary["max_rate_deficit_with_wall_active_nm"] = max(r["max_rate_deficit_with_wall_active_nm"]
                                                          for r in results)
    return summary
