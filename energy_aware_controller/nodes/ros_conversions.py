"""Plain values ⇄ messages, for the nodes (no control logic here)."""
from __future__ import annotations

import array

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose as PoseMsg, PoseStamped
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ..core.pose import Pose
from ..core.so3 import matrix_to_quaternion_xyzw


def labelled_array(labels: tuple[str, ...]) -> Float64MultiArray:
    """A Float64MultiArray whose layout.dim[0].label names the values, comma-separated."""
    message = Float64MultiArray()
    message.layout.dim = [MultiArrayDimension(label=",".join(labels), size=len(labels), stride=len(labels))]
    return message


def set_float64_data(message: Float64MultiArray, values: np.ndarray) -> None:
    message.data = array.array("d", np.ascontiguousarray(values, dtype=float).tobytes())


def seconds_to_time(seconds: float) -> Time:
    whole = int(np.floor(seconds))
    return Time(sec=whole, nanosec=int(round((seconds - whole) * 1e9)) % 1_000_000_000)


def time_to_seconds(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def pose_message(pose: Pose, frame_id: str, stamp: Time) -> PoseStamped:
    message = PoseStamped()
    message.header.frame_id = frame_id
    fill_pose_message(message, pose, stamp)
    return message


def fill_pose_message(message: PoseStamped, pose: Pose, stamp: Time) -> None:
    """Write ``pose`` into an existing message (cheaper than building one every tick)."""
    message.header.stamp = stamp
    position, orientation = message.pose.position, message.pose.orientation
    position.x, position.y, position.z = pose.position_m.tolist()
    orientation.x, orientation.y, orientation.z, orientation.w = matrix_to_quaternion_xyzw(pose.rotation).tolist()


def pose_from_message(message: PoseMsg) -> Pose:
    """Raises InputError on NaN position or a zero/NaN quaternion (normalised otherwise)."""
    p, o = message.position, message.orientation
    return Pose.from_position_quaternion([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])
