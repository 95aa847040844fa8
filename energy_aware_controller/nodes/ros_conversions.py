"""Plain values ⇄ messages, for the nodes (no control logic here).

The per-tick messages do not go through Python message objects at all: see
ros_wire/per_tick_messages.py.
"""
from __future__ import annotations

from geometry_msgs.msg import Pose as PoseMsg

from ..core.pose import Pose


def pose_from_message(message: PoseMsg) -> Pose:
    """Raises InputError on NaN position or a zero/NaN quaternion (normalised otherwise)."""
    p, o = message.position, message.orientation
    return Pose.from_position_quaternion([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])
