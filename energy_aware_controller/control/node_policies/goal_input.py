"""The controller's checks of a ``goal_pose`` (ROS-free).

* **Frame.** A goal is in the controller's base frame: a ``frame_id`` that is neither
  empty nor the base frame (a leading ``/`` ignored) is refused; there is no tf lookup.
* **Pose.** A non-finite position or a zero / non-finite quaternion is refused; a
  quaternion off unit norm by more than :data:`NORM_TOLERANCE` is normalised, with a
  warning.
* **Time.** A stamped goal is scheduled for its stamp on the state clock
  (:meth:`~.control_loop.ControlLoop.schedule_goal`), at most
  :data:`MAX_PENDING_GOALS` of them waiting; an unstamped one acts at the next tick.

Refusals raise :class:`~.refused_input.RefusedInput`.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from ..control_loop import ControlLoop
from ...errors import InputError
from ...model.pose import Pose
from .refused_input import RefusedInput

MAX_PENDING_GOALS = 10000  # goals stamped ahead of the state clock, waiting for their time
NORM_TOLERANCE = 1e-3  # |‖quaternion‖ - 1| above this: warned of (it is normalised either way)


def checked_goal(frame_id: str, base_frame: str, position_m: Sequence[float],
                 quaternion_xyzw: Sequence[float]) -> tuple[Pose, str]:
    """(the goal pose, a warning or ""): the frame and pose checks of the module docstring.

    Raises:
        RefusedInput: another frame than ``base_frame``, or an invalid pose.
    """
    if frame_id.lstrip("/") not in ("", base_frame):
        raise RefusedInput("goal-frame", f"goal_pose refused: frame_id {frame_id!r} is not the base frame "
                           f"{base_frame!r} (no tf lookup here: transform it before publishing)")
    try:
        goal = Pose.from_position_quaternion(position_m, quaternion_xyzw)
    except InputError as exc:
        raise RefusedInput("goal-input:" + str(exc).split(",")[0], f"goal_pose refused: {exc}") from exc
    x, y, z, w = quaternion_xyzw
    norm = float(np.sqrt(x * x + y * y + z * z + w * w))
    warning = f"goal_pose quaternion has norm {norm:.6g}: normalised" if abs(norm - 1.0) > NORM_TOLERANCE else ""
    return goal, warning


def submit_goal(loop: ControlLoop, goal: Pose, sec: int, nanosec: int,
                max_pending: int = MAX_PENDING_GOALS) -> str:
    """Give ``loop`` the goal stamped (``sec``, ``nanosec``): scheduled for that time, or
    at once when the stamp is zero. Returns the line to log for the first goal
    ("goal received: ..."), else "".

    Raises:
        RefusedInput: a stamped goal while ``max_pending`` goals already wait.
    """
    first = not loop.has_user_goal and not loop.pending_goals
    if sec or nanosec:
        if loop.pending_goals >= max_pending:
            raise RefusedInput("goal-queue", f"goal_pose refused: {max_pending} goals already wait for their "
                               "stamps (a publisher stamping goals far in the future?)")
        loop.schedule_goal(goal, sec + nanosec * 1e-9)
    else:
        loop.set_goal(goal)
    return f"goal received: {np.round(goal.position_m, 4).tolist()} m" if first else ""
