"""The controller node's health: OK, WARN or ERROR, and why (what its /diagnostics report).

ROS-free: the node (``nodes/controller_node.py``) hands in what it observed and publishes
the verdict. The levels are those of ``diagnostic_msgs/DiagnosticStatus``.

* ERROR while the node is not commanding (``joint_states`` stale, or none yet), with the
  last problem it met;
* WARN while any of: λ < 1 (the energy limit of eq. 12 acts), β > 1 (the power limit of
  eq. 15 acts), a wall field acts on a point, the joint-limit field acts, torques are
  rate-limited or saturated, states came late (a gap over half the watchdog time) or the
  median state period is off ``loop_period_s`` by more than :data:`PERIOD_TOLERANCE`;
* OK otherwise ("commanding").
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels

PERIOD_WINDOW = 200  # the state period is the median over this many ticks
MIN_PERIOD_SAMPLES = 20  # state periods needed to judge loop_period_s
PERIOD_TOLERANCE = 0.25  # median state period off loop_period_s by more than this share: WARN
LATE_STATE_SHARE = 0.5  # a gap between states longer than this share of the watchdog time: WARN


def tick_warnings(step) -> list[str]:
    """What the last control step (:class:`~.control_loop.ControlLoop`'s step, with its
    tick) says is limiting the controller, in words; empty when nothing is."""
    tick = step.tick
    warnings = []
    if tick.lam < 1.0:
        warnings.append(f"energy limit active (lambda {tick.lam:.3f})")
    if tick.beta > 1.0:
        warnings.append(f"power limit active (beta {tick.beta:.2f}"
                        + (", capped for digital stability)" if tick.beta_capped else ")"))
    if tick.wall_contacts:
        warnings.append("wall field active on " + ", ".join(sorted({c.point for c in tick.wall_contacts})))
    if tick.max_jla_torque_nm > 0.0:
        warnings.append(f"joint limit field active ({tick.max_jla_torque_nm:.2f} N m)")
    if step.rate_limited_joints.any():
        warnings.append("torque rate limited")
    if step.saturated_joints.any():
        warnings.append("torque saturated")
    return warnings


def late_states_warning(max_state_gap_s: float, watchdog_timeout_s: float) -> str:
    """A warning when the largest wall-time gap between states exceeds
    :data:`LATE_STATE_SHARE` of the watchdog time (the loop is degrading, e.g. CPU
    starvation), else ""."""
    if max_state_gap_s > LATE_STATE_SHARE * watchdog_timeout_s:
        return (f"joint_states late: {1000 * max_state_gap_s:.0f} ms gap (watchdog "
                f"{1000 * watchdog_timeout_s:.0f} ms)")
    return ""


def health(stale: bool, last_problem: str, warnings: list[str]) -> tuple[int, str]:
    """(level, message): ERROR while not commanding, naming ``last_problem``; WARN with
    the warnings joined; else OK."""
    if stale:
        return ERROR, f"not commanding: {last_problem}"
    if warnings:
        return WARN, "; ".join(warnings)
    return OK, "commanding"


@dataclass(frozen=True)
class PeriodVerdict:
    """The state period against ``loop_period_s``: the median (None until
    :data:`MIN_PERIOD_SAMPLES` periods were seen), the warning ("" when it matches), and
    whether a mismatch started or ended with this verdict (the node logs those once)."""

    median_s: float | None
    warning: str = ""
    started: bool = False
    ended: bool = False


class StatePeriodMonitor:
    """The median state-stamp step over the last :data:`PERIOD_WINDOW` ticks, against
    the period the stability caps are configured for.

    The caps (control/loop_stability.py) scale every feedback gain with the period they
    assume: states that come at twice ``loop_period_s`` would double every normalised
    gain, which with one tick of delay is the edge of stability. The control loop makes
    the caps assume the longer period while it lasts (control/loop_period.py); a mismatch is
    still reported: the period is a setting of the deployment, and states slower than it
    cost the stiffness and damping the caps then take away.
    """

    def __init__(self, window: int = PERIOD_WINDOW):
        self._periods_s: deque[float] = deque(maxlen=window)
        self._mismatch = False

    def add(self, period_s: float) -> None:
        self._periods_s.append(period_s)

    def verdict(self, configured_s: float, assumed_s: float) -> PeriodVerdict:
        """Judge the periods seen against ``configured_s`` (``loop_period_s``);
        ``assumed_s`` is the period the caps assume meanwhile (named in the warning)."""
        periods = np.asarray(self._periods_s)
        if periods.size < MIN_PERIOD_SAMPLES:
            return PeriodVerdict(None)
        median_s = float(np.median(periods))
        mismatch = abs(median_s / configured_s - 1.0) > PERIOD_TOLERANCE
        warning = ""
        if mismatch:
            warning = (f"joint_states arrive every {1000 * median_s:.3g} ms (median) but loop_period_s is "
                       f"{1000 * configured_s:.3g} ms: the stability caps assume {1000 * assumed_s:.3g} ms "
                       "meanwhile; set loop_period_s to the state period (FRI: the send period)")
        verdict = PeriodVerdict(median_s, warning, started=mismatch and not self._mismatch,
                                ended=self._mismatch and not mismatch)
        self._mismatch = mismatch
        return verdict
