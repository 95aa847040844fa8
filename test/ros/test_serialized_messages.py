"""The CDR fast paths of the nodes (ros_wire/per_tick_messages.py) against rclpy's own
serializer: what they read is what rclpy deserializes, what they write reads back."""
from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from energy_aware_controller.ros_wire.per_tick_messages import (ClockWriter, Float64ArrayWriter, JointStateReader,
                                                                JointStateWriter, read_float64_array)

pytestmark = pytest.mark.ros


def joint_state(names, position, velocity, effort=(), frame_id="", sec=3, nanosec=4):
    message = JointState(name=list(names), position=[float(v) for v in position],
                         velocity=[float(v) for v in velocity], effort=[float(v) for v in effort])
    message.header.frame_id = frame_id
    message.header.stamp = Time(sec=sec, nanosec=nanosec)
    return message


CASES = [
    joint_state(["A1", "A2", "A3", "A4", "A5", "A6", "A7"], np.arange(7) * 0.1, np.arange(7) * -0.2, np.ones(7)),
    joint_state(["A1", "A2"], [1.0, 2.0], [], frame_id="world"),                   # no velocities
    joint_state([], [], []),                                                        # empty
    joint_state(["joint_a", "b", "gripper_finger_joint"], [1, 2, 3], [4, 5, 6], [], frame_id="ab", sec=-5),
    joint_state(["ä1", "ß"], [np.nan, np.inf], [-np.inf, 0.0], [1.0, 2.0], frame_id="x" * 13, nanosec=999_999_999),
    joint_state(["A1", "A2", "A3"], [1.0], [1.0, 2.0, 3.0, 4.0]),                   # mismatched lengths
]


@pytest.mark.parametrize("message", CASES)
def test_joint_state_reader_reads_what_rclpy_deserializes(message):
    reader = JointStateReader()
    raw = serialize_message(message)
    for _ in range(2):  # second time through the cached name block
        sec, nanosec, names, q, dq = reader.read(raw)
        assert (sec, nanosec) == (message.header.stamp.sec, message.header.stamp.nanosec)
        assert names == tuple(message.name)
        np.testing.assert_array_equal(q, np.asarray(message.position))
        np.testing.assert_array_equal(dq, np.asarray(message.velocity))


def test_joint_state_reader_follows_name_changes_and_keeps_the_tuple_while_they_do_not():
    reader = JointStateReader()
    a = serialize_message(CASES[0])
    b = serialize_message(CASES[3])
    names_a = reader.read(a)[2]
    assert reader.read(a)[2] is names_a
    assert reader.read(b)[2] == tuple(CASES[3].name)
    assert reader.read(a)[2] == names_a
    longer = joint_state(CASES[0].name + ["extra"], np.arange(8), np.arange(8), frame_id="a_longer_frame")
    assert reader.read(serialize_message(longer))[2] == tuple(longer.name)


def test_readers_refuse_big_endian_and_truncated_bytes():
    raw = serialize_message(CASES[0])
    assert JointStateReader().read(b"\x00\x00" + raw[2:]) is None
    with pytest.raises(ValueError):
        JointStateReader().read(raw[:40])
    array = serialize_message(Float64MultiArray(data=[1.0, 2.0]))
    assert read_float64_array(b"\x00\x00" + array[2:]) is None
    with pytest.raises(ValueError):
        read_float64_array(array[:14])


@pytest.mark.parametrize("message", [
    Float64MultiArray(data=[1.0, -2.5, 3.0, 4.0, 5.0, 6.0, 7.0]),
    Float64MultiArray(data=[]),
    Float64MultiArray(data=[0.5] * 10, layout=__import__("std_msgs.msg", fromlist=["MultiArrayLayout"])
                      .MultiArrayLayout(dim=[MultiArrayDimension(label="a,b,c", size=10, stride=10),
                                             MultiArrayDimension(label="", size=1, stride=1)], data_offset=3)),
])
def test_float64_array_reader(message):
    np.testing.assert_array_equal(read_float64_array(serialize_message(message)), np.asarray(message.data))


@pytest.mark.parametrize("label", [None, "E_total,T_kinetic", "x"])
@pytest.mark.parametrize("size", [0, 1, 7, 10])
def test_float64_array_writer_reads_back(label, size):
    writer = Float64ArrayWriter(size, label)
    values = np.linspace(-1.0, 1.0, size)
    message = deserialize_message(writer.serialize(values), Float64MultiArray)
    np.testing.assert_array_equal(message.data, values)
    assert [(d.label, d.size, d.stride) for d in message.layout.dim] == ([] if label is None else [(label, size, size)])
    np.testing.assert_array_equal(read_float64_array(writer.serialize(values * 2)), values * 2)


@pytest.mark.parametrize("names, frame_id", [(["A1", "A2", "A3", "A4", "A5", "A6", "A7"], ""),
                                             (["j"], "base"), (["abc", "de", "f"], "xyz")])
def test_joint_state_writer_reads_back_and_through_the_reader(names, frame_id):
    writer = JointStateWriter(names, frame_id)
    n = len(names)
    q, dq, tau = np.arange(n) * 0.5, np.arange(n) * -1.5, np.arange(n) + 0.125
    raw = writer.serialize(17, 123_456_789, q, dq, tau)
    message = deserialize_message(raw, JointState)
    assert list(message.name) == names and message.header.frame_id == frame_id
    assert (message.header.stamp.sec, message.header.stamp.nanosec) == (17, 123_456_789)
    np.testing.assert_array_equal(message.position, q)
    np.testing.assert_array_equal(message.velocity, dq)
    np.testing.assert_array_equal(message.effort, tau)
    reader = JointStateReader()
    for k in range(3):
        sec, nanosec, read_names, read_q, read_dq = reader.read(writer.serialize(k, 5, q + k, dq, tau))
        assert (sec, nanosec, read_names) == (k, 5, tuple(names))
        np.testing.assert_array_equal(read_q, q + k)


def test_clock_writer_reads_back():
    message = deserialize_message(ClockWriter().serialize(1_700_000_000, 999), Clock)
    assert (message.clock.sec, message.clock.nanosec) == (1_700_000_000, 999)


@pytest.mark.parametrize("frame_id", ["link_0", "", "a_long_base_frame_name"])
def test_pose_stamped_writer_reads_back(frame_id):
    from geometry_msgs.msg import PoseStamped

    from energy_aware_controller.ros_wire.per_tick_messages import PoseStampedWriter

    message = deserialize_message(PoseStampedWriter(frame_id).serialize(5, 6, np.array([0.1, 0.2, 0.3]),
                                                                        np.array([0.0, 0.6, 0.0, 0.8])), PoseStamped)
    assert message.header.frame_id == frame_id and (message.header.stamp.sec, message.header.stamp.nanosec) == (5, 6)
    p, o = message.pose.position, message.pose.orientation
    assert (p.x, p.y, p.z, o.x, o.y, o.z, o.w) == (0.1, 0.2, 0.3, 0.0, 0.6, 0.0, 0.8)


def test_diagnostic_array_reads_back():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from energy_aware_controller.ros_wire.per_tick_messages import serialize_diagnostic_array

    statuses = [(DiagnosticStatus.WARN, "controller: energy-aware impedance", "energy limit active (λ 0.5)", "/ns/c",
                 {"ticks": "12", "E_total": "1.5", "goal": "holding pose", "": ""}),
                (2, "second", "", "", {})]
    message = deserialize_message(serialize_diagnostic_array(7, 8, statuses), DiagnosticArray)
    assert (message.header.stamp.sec, message.header.stamp.nanosec, message.header.frame_id) == (7, 8, "")
    assert [(s.level, s.name, s.message, s.hardware_id, {v.key: v.value for v in s.values}) for s in message.status] \
        == [(DiagnosticStatus.WARN, *statuses[0][1:]), (DiagnosticStatus.ERROR, *statuses[1][1:])]
    assert len(deserialize_message(serialize_diagnostic_array(0, 0, []), DiagnosticArray).status) == 0
