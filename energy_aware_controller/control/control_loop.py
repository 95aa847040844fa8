"""The stateful part of the controller around the pure tick of :mod:`.controller`.

* **Goal holding.** Until a goal is set, and again on every re-activation (after the
  watchdog or a restart of the state source), the goal is the flange pose found at
  that moment: no jump at start or after a restart. A goal set before the first state
  is kept; a goal set before a deactivation is dropped (send it again).
* **Scheduled goals.** :meth:`schedule_goal` gives a goal a time: it takes effect at the
  first step whose time reaches it (a goal stream sent ahead of time is applied at the
  same ticks in every run, whenever its messages arrive); a time already passed takes
  effect at the next step. Pending goals are dropped with a deactivation.
* **Goal filter.** The spring pulls to a filtered goal that follows the latest goal
  with the time constant ``goal_filter_time_constant_s`` (:mod:`.goal_filter`); a step
  the energy bound caps anyway is taken at once; on (re-)activation the filtered goal
  starts at the goal.
* **Stiffness ramp.** On (re-)activation the spring stiffness ramps linearly from 0 to
  full over ``stiffness_ramp_s``.
* **Torque shaping**, in this order: the task part of eq. (2) (motion, damping,
  Coriolis, gravity) → rate limit (each joint's task torque changes by at most
  ``torque_rate_limit_nm_per_s · dt`` per tick; the first command after activation is
  not limited, it is the holding torque since the spring starts at zero) → plus the
  constraint fields, never rate-limited (−τ_CC + τ_JLA and their damping) → per-joint
  saturation to the torque limits. The fields are exempt because a field that stiffens
  as 1/d³ but reaches the joints at only 1 N m per ms lets a shoved link deeper than
  the field allows and then throws it back: the safety Monte Carlo showed walls crossed
  by up to 0.19 m with the rate limit on the whole sum, none without
  (docs/safety.md).
* **Time.** Each step carries a time stamp (s). A step whose time does not advance
  (a duplicate or out-of-order state) is refused; a jump backwards by more than
  ``restart_jump_s`` (a restarted simulator) re-activates the loop.
* **Suspension.** :meth:`suspend` (the node's watchdog) pauses the loop. If the next
  state continues the state clock (it advanced by no more than the gap given to
  ``suspend``: a simulator that merely stalled, its time stopped with it) the loop
  carries on unchanged. Otherwise (robot time passed without states, or a restart)
  it re-activates: the goal is dropped and the pose it finds is held.
"""
from __future__ import annotations

import bisect

import numpy as np

from .controller import ControllerTick, EnergyAwareController
from ..errors import InputError
from .goal_filter import filtered_goal
from .loop_period import AssumedLoopPeriod
from ..model.pose import Pose

_NO_LAST_TASK = np.zeros(0)


class LoopStep:
    """One step of the loop: the command and the tick behind it (the shaping is the
    tick's own, computed in the same compiled call)."""

    __slots__ = ("tick", "activated")

    def __init__(self, tick: ControllerTick, activated: bool):
        self.tick = tick
        self.activated = activated  # this step (re-)activated the loop

    torque_nm = property(lambda self: self.tick.command_nm, doc="what to send: rate-limited, then saturated")
    rate_limited_joints = property(lambda self: self.tick.rate_limited_joints)
    saturated_joints = property(lambda self: self.tick.command_saturated_joints)


class ControlLoop:
    """Goal, ramp, rate limit and time bookkeeping around an :class:`EnergyAwareController`."""

    def __init__(self, controller: EnergyAwareController, restart_jump_s: float = 0.5):
        self.controller = controller
        self.restart_jump_s = restart_jump_s
        self._goal: Pose | None = None
        self._goal_from_user = False
        self._filtered_goal: Pose | None = None  # what the spring pulls to (control/goal_filter.py)
        self._active = False
        self._activated_at_s = 0.0
        self._last_time_s: float | None = None
        self._last_task_nm: np.ndarray | None = None  # the rate-limited task torque of the last step
        self._last_scales = _NO_LAST_TASK  # λ, the motion scale and β of the last step (their change is limited)
        self._last_motion_peak_nm = 0.0  # the largest joint entry of the last step's motion torque
        self._ramping_motion = False  # a new goal's motion torque still rising at its limit
        self._resume_within_s: float | None = None  # set while suspended
        self._pending: list[tuple[float, int, Pose]] = []  # scheduled goals, by time then arrival
        self._scheduled = 0
        # the period the stability caps assume follows states that come further apart (loop_period.py)
        self._period = AssumedLoopPeriod(controller.config.loop_period_s)

    # -- configuration changes keep the loop's state ----------------------------------------
    def replace_controller(self, controller: EnergyAwareController) -> None:
        """Swap in a re-configured controller (same robot) without re-activating."""
        if controller.n_joints != self.controller.n_joints:
            raise InputError(f"replacement controller has {controller.n_joints} joints, "
                             f"the loop runs {self.controller.n_joints}")
        self.controller = controller
        self._period = AssumedLoopPeriod(controller.config.loop_period_s)

    # -- goal --------------------------------------------------------------------------------
    @property
    def goal(self) -> Pose | None:
        return self._goal

    @property
    def filtered_goal(self) -> Pose | None:
        """The goal the last tick's spring pulled to (None before the first tick)."""
        return self._filtered_goal

    @property
    def ramping_motion(self) -> bool:
        """True while a new goal's motion torque still rises at its limit."""
        return self._ramping_motion

    @property
    def has_user_goal(self) -> bool:
        return self._goal_from_user

    def set_goal(self, goal: Pose) -> None:
        self._goal = goal
        self._goal_from_user = True
        # the motion torque this goal asks for rises at ``motion_torque_rise_nm_per_s`` until
        # it is reached (a push, a release or the arm's own motion are answered at once)
        self._ramping_motion = True

    def schedule_goal(self, goal: Pose, time_s: float) -> None:
        """``goal`` from the first step at or after ``time_s`` (see the module docstring)."""
        if not np.isfinite(time_s):
            raise InputError(f"goal time must be finite, got {time_s!r}")
        self._scheduled += 1
        bisect.insort(self._pending, (float(time_s), self._scheduled, goal), key=lambda entry: entry[:2])

    @property
    def pending_goals(self) -> int:
        return len(self._pending)

    def _apply_due_goals(self, time_s: float) -> None:
        due = 0
        while due < len(self._pending) and self._pending[due][0] <= time_s:
            due += 1
        if due:
            self.set_goal(self._pending[due - 1][2])
            del self._pending[:due]

    # -- activation ----------------------------------------------------------------------------
    @property
    def active(self) -> bool:
        return self._active

    def deactivate(self) -> None:
        """Stop: the next step re-activates, holding the pose it finds (the goal is dropped)."""
        self._active = False
        self._goal_from_user = False
        self._resume_within_s = None
        self._pending.clear()
        if self._period.reset():
            self.controller.assume_loop_period(self._period.assumed_s)

    def suspend(self, resume_within_s: float) -> None:
        """Pause (inputs stopped): see the module docstring."""
        if self._active:
            self._resume_within_s = resume_within_s

    @property
    def suspended(self) -> bool:
        return self._resume_within_s is not None

    def stiffness_scale(self, time_s: float) -> float:
        ramp = self.controller.config.stiffness_ramp_s
        if ramp <= 0.0:
            return 1.0
        return float(min(max((time_s - self._activated_at_s) / ramp, 0.0), 1.0))

    def step(self, q_rad, dq_rad_per_s, time_s: float) -> LoopStep:
        """One control step at ``time_s``.

        Raises:
            InputError: bad q/q̇, non-finite time, or a time that does not advance.
        """
        if not np.isfinite(time_s):
            raise InputError(f"state time must be finite, got {time_s!r}")
        q_rad = self.controller.checked_joint_vector(q_rad, "joint positions q")
        dq_rad_per_s = self.controller.checked_joint_vector(dq_rad_per_s, "joint velocities dq")
        activated = False
        if self._resume_within_s is not None:
            gap_s = time_s - self._last_time_s
            if not (0.0 < gap_s <= self._resume_within_s):
                self.deactivate()  # robot time passed without states, or a restart
            self._resume_within_s = None
        if self._last_time_s is not None and self._active:
            if time_s < self._last_time_s - self.restart_jump_s:
                self.deactivate()  # the source restarted: start over from its pose
            elif time_s <= self._last_time_s:
                raise InputError(f"state time {time_s:.6f} s does not advance past {self._last_time_s:.6f} s "
                                 "(duplicate or out-of-order message)")
        if self._pending:
            self._apply_due_goals(time_s)
        if not self._active:
            if not self._goal_from_user:
                self._goal = self.controller.ee_pose(q_rad)
            self._active = True
            self._activated_at_s = time_s
            self._last_task_nm = None
            self._last_scales = _NO_LAST_TASK
            self._filtered_goal = self._goal
            activated = True
        elif self._filtered_goal is not self._goal:  # once it has reached the goal it is the goal
            config = self.controller.config
            self._filtered_goal = filtered_goal(self._filtered_goal, self._goal, time_s - self._last_time_s,
                                                config.goal_filter_time_constant_s, config.energy_limit_j,
                                                *self.controller.spring_stiffness_maxima)
        period_s = None if activated or self._last_time_s is None else time_s - self._last_time_s
        if period_s is not None and self._period.add(period_s):
            self.controller.assume_loop_period(self._period.assumed_s)
        rate = self.controller.config.torque_rate_limit_nm_per_s
        last_task = _NO_LAST_TASK if self._last_task_nm is None else self._last_task_nm
        max_change = rate * (time_s - self._last_time_s) if rate > 0.0 and self._last_task_nm is not None else 0.0
        last_scales = self._last_scales
        if self._ramping_motion and last_scales.size:
            last_scales = np.append(last_scales, self._last_motion_peak_nm)
        tick = self.controller.compute_checked(q_rad, dq_rad_per_s, self._filtered_goal, self.stiffness_scale(time_s),
                                               period_s, last_task, max_change, last_scales)
        self._last_task_nm = tick.task_nm
        self._last_scales = np.array((tick.lam, tick.motion_scale, tick.beta))
        self._last_motion_peak_nm = tick.motion_peak_nm
        if tick.motion_rise_scale >= 1.0:
            self._ramping_motion = False
        self._last_time_s = time_s
        return LoopStep(tick, activated)
