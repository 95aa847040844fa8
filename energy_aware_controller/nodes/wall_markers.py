"""RViz / Foxglove markers of the virtual walls (visualization_msgs/MarkerArray)."""
from __future__ import annotations

from geometry_msgs.msg import Point, Pose as PoseMsg, Quaternion, Vector3
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..model.so3 import matrix_to_quaternion_xyzw

WALL_THICKNESS_M = 0.002


def wall_markers(walls, frame_id: str, stamp) -> MarkerArray:
    """A DELETEALL, then per wall a thin box (grey when enabled, faint red when disabled),
    its activation zone (a translucent slab on the allowed side) and its name."""
    markers = [Marker(action=Marker.DELETEALL, ns="walls")]
    for index, wall in enumerate(walls):
        qx, qy, qz, qw = (float(v) for v in matrix_to_quaternion_xyzw(wall.axes.T))
        orientation = Quaternion(x=qx, y=qy, z=qz, w=qw)
        size_u, size_v = (2.0 * float(h) for h in wall.half_extents_m)
        center = wall.center_m
        plate = Marker(ns="walls", id=3 * index, type=Marker.CUBE, action=Marker.ADD)
        plate.header.frame_id, plate.header.stamp = frame_id, stamp
        plate.pose = PoseMsg(position=Point(x=float(center[0]), y=float(center[1]), z=float(center[2])),
                             orientation=orientation)
        plate.scale = Vector3(x=size_u, y=size_v, z=WALL_THICKNESS_M)
        plate.color = ColorRGBA(r=0.5, g=0.5, b=0.5, a=0.6) if wall.enabled else ColorRGBA(r=0.8, g=0.3, b=0.3, a=0.2)
        zone_center = center + wall.axes[2] * 0.5 * wall.activation_distance_m
        zone = Marker(ns="walls", id=3 * index + 1, type=Marker.CUBE, action=Marker.ADD)
        zone.header.frame_id, zone.header.stamp = frame_id, stamp
        zone.pose = PoseMsg(position=Point(x=float(zone_center[0]), y=float(zone_center[1]),
                                           z=float(zone_center[2])), orientation=orientation)
        zone.scale = Vector3(x=size_u, y=size_v, z=float(wall.activation_distance_m))
        zone.color = ColorRGBA(r=1.0, g=0.6, b=0.0, a=0.12 if wall.enabled else 0.0)
        label = Marker(ns="walls", id=3 * index + 2, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD)
        label.header.frame_id, label.header.stamp = frame_id, stamp
        label.pose = PoseMsg(position=Point(x=float(center[0]), y=float(center[1]), z=float(center[2]) + 0.05),
                             orientation=Quaternion(w=1.0))
        label.scale = Vector3(x=0.0, y=0.0, z=0.06)
        label.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
        label.text = wall.name + ("" if wall.enabled else " (disabled)")
        markers += [plate, zone, label]
    return MarkerArray(markers=markers)
