"""What the controller node reports on ``/diagnostics`` (ROS-free): the key/value pairs,
the level and the message.

The values: the counts of :class:`~.controller_session.ControllerSession`, the largest
gap between states and the tick times of the report period, the matched readers of the
optional topics, the median state period against the period the stability caps assume,
and of the last tick the energy quantities (``ENERGY_LABELS``), the stored energy, the
goal and the spring's stability scale. The level and the message:
:mod:`.controller_health`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..controller import ENERGY_LABELS
from .controller_health import health, late_states_warning, tick_warnings
from .controller_session import ControllerSession


@dataclass(frozen=True)
class ControllerReport:
    """One ``/diagnostics`` status, and what to log with it: a state-period mismatch
    that started (a warning) or ended (an info line), each once."""

    level: int
    message: str
    values: dict[str, str]
    period_warning: str = ""
    period_info: str = ""


def controller_report(session: ControllerSession, pose_subscribers: int,
                      constraints_subscribers: int) -> ControllerReport:
    """The report that closes the session's current period (its tick times and largest
    gap start over). ``*_subscribers``: the readers the node's ``~/current_pose`` and
    ``~/constraints`` writers have matched (they are computed only while > 0)."""
    controller = session.loop.controller
    step = session.last_step
    values = {k: str(v) for k, v in session.counts.items()}
    times, gap_s = session.take_period()
    values["max_state_gap_ms"] = f"{1000 * gap_s:.1f}"
    values["current_pose_subscribers"] = str(pose_subscribers)
    values["constraints_subscribers"] = str(constraints_subscribers)
    if times.size:
        values["tick_time_median_us"] = f"{1e6 * np.median(times):.0f}"
        values["tick_time_max_us"] = f"{1e6 * times.max():.0f}"
    warnings = []
    # the state period against loop_period_s; a mismatch is logged once when it starts and once when it ends
    verdict = session.state_periods.verdict(controller.config.loop_period_s, controller.assumed_loop_period_s)
    if verdict.median_s is not None:
        values["state_period_median_ms"] = f"{1000 * verdict.median_s:.4g}"
    values["assumed_loop_period_ms"] = f"{1000 * controller.assumed_loop_period_s:.4g}"
    if verdict.warning:
        warnings.append(verdict.warning)
    late = late_states_warning(gap_s, session.settings["watchdog_timeout_s"])
    if late:
        warnings.append(late)
    if step is not None:
        tick = step.tick
        values.update({label: f"{value:.6g}" for label, value in zip(ENERGY_LABELS, tick.energy)})
        values["stored_energy_j"] = f"{tick.stored_energy_j:.6g}"
        values["goal"] = "user" if session.loop.has_user_goal else "holding pose"
        values["pending_goals"] = str(session.loop.pending_goals)
        values["spring_stability_scale"] = f"{tick.spring_stability_scale:.4g}"
        warnings += tick_warnings(step)
    level, message = health(session.stale, session.last_problem, warnings)
    period_info = (f"joint_states period {1000 * verdict.median_s:.3g} ms matches loop_period_s again"
                   if verdict.ended else "")
    return ControllerReport(level, message, values, verdict.warning if verdict.started else "", period_info)
