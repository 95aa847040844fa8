"""The recorder node as a process: files read back with rosbags and with mcap's readers.

In-test publishers send experiment-like streams (1 kHz joint states and energy, the
energy alternating with an empty data array, poses, diagnostics, a best-effort wrench);
every message carries its index so that counts and contents can be checked one by one.
"""
from __future__ import annotations

import re
import signal
import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, WrenchStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.qos import qos_profile_sensor_data
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ros_probe import ros_init
from process_harness import running_node

pytestmark = pytest.mark.ros

JOINTS = [f"lbr_A{i}" for i in range(1, 8)]


@pytest.fixture(scope="module")
def ros_node():
    ros_init()
    node = rclpy.create_node("recorder_test_publisher")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def joint_state(i: int) -> JointState:
    msg = JointState(name=JOINTS, position=[i * 1e-3 + j for j in range(7)],
                     velocity=[float(i)] * 7, effort=[] if i % 3 == 0 else [0.5] * 7)
    msg.header.stamp.sec, msg.header.stamp.nanosec = i // 1000, (i % 1000) * 1_000_000
    return msg


def energy(i: int) -> Float64MultiArray:
    return Float64MultiArray(data=[] if i % 2 else [float(i), 0.25, 1.0])


def pose(i: int) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = "link_0"
    msg.pose.position.x = float(i)
    msg.pose.orientation.w = 1.0
    return msg


def diagnostics(i: int) -> DiagnosticArray:
    return DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.OK, name="controller", message=f"tick {i}",
        values=[KeyValue(key="index", value=str(i))])])


def wrench(i: int) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.frame_id = "link_7"
    msg.wrench.force.z = float(i)
    return msg


# topic: (type, make(i), publish every n-th ms, best effort?)
STREAMS = {
    "/joint_states": (JointState, joint_state, 1, False),
    "/controller/energy": (Float64MultiArray, energy, 1, False),
    "/controller/current_pose": (PoseStamped, pose, 10, False),
    "/diagnostics": (DiagnosticArray, diagnostics, 100, False),
    "/external_wrench": (WrenchStamped, wrench, 10, True),
}


def index_of(topic: str, msg) -> int:
    """The index a test message was built from (inverse of the make functions)."""
    if topic == "/joint_states":
        return int(msg.velocity[0])
    if topic == "/controller/energy":
        return int(msg.data[0]) if len(msg.data) else -1  # empty ones checked by count
    if topic == "/controller/current_pose":
        return int(msg.pose.position.x)
    if topic == "/diagnostics":
        return int(msg.status[0].values[0].value)
    return int(msg.wrench.force.z)


def start_publishing(node, recorder, topics=tuple(STREAMS)):
    publishers = {}
    for topic in topics:
        msg_type, _, _, best_effort = STREAMS[topic]
        publishers[topic] = node.create_publisher(
            msg_type, topic, qos_profile_sensor_data if best_effort else 100)
    for topic in topics:
        assert recorder.wait_for_output(f"recording {topic} (", 15.0), recorder.output()
    deadline = time.monotonic() + 10.0
    while any(p.get_subscription_count() < 1 for p in publishers.values()):
        assert time.monotonic() < deadline, "recorder never matched the publishers"
        time.sleep(0.05)
    time.sleep(0.3)  # let reliable matching settle on both sides
    return publishers


def publish_for(publishers, seconds: float, counts: dict[str, int] | None = None) -> dict[str, int]:
    """Publish every stream at its rate, paced in 1 ms ticks; returns counts per topic
    (continuing ``counts`` if given)."""
    counts = dict(counts) if counts else {topic: 0 for topic in publishers}
    ticks = int(seconds * 1000)
    start = time.monotonic()
    for tick in range(ticks):
        for topic, publisher in publishers.items():
            _, make, every_ms, _ = STREAMS[topic]
            if tick % every_ms == 0:
                publisher.publish(make(counts[topic]))
                counts[topic] += 1
        delay = start + (tick + 1) * 1e-3 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    return counts


def destroy(node, publishers) -> None:
    for publisher in publishers.values():
        node.destroy_publisher(publisher)


def read_rosbags(path: Path) -> dict[str, list]:
    messages: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for connection, _, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype))
    return messages


def read_mcap(path: Path) -> tuple[dict[str, list], object]:
    messages: dict[str, list] = {}
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages():
            messages.setdefault(channel.topic, []).append(decoded)
        header = reader.get_header()
        summary = reader.get_summary()
    return messages, (header, summary)


def recorder_args(path: Path, topics=tuple(STREAMS)) -> list[str]:
    return ["--ros-args", "-p", f"output_path:={path}",
            "-p", f"topics:=[{','.join(topics)}]", "-p", "chunk_interval_s:=0.5"]


def check_contents(messages: dict[str, list], published: dict[str, int], complete: bool):
    for topic, count in published.items():
        got = messages.get(topic, [])
        best_effort = STREAMS[topic][3]
        if complete and not best_effort:
            assert len(got) == count, f"{topic}: {len(got)} recorded of {count} published"
        else:
            assert len(got) <= count
        indices = [index_of(topic, m) for m in got]
        if topic == "/controller/energy":
            indices = [k for k in indices if k >= 0]
            assert sum(1 for m in got if len(m.data) == 0) in (len(got) // 2, (len(got) + 1) // 2)
        if not best_effort:  # reliable streams: a prefix, in order, no gaps
            step = 2 if topic == "/controller/energy" else 1
            assert indices == list(range(0, step * len(indices), step)), topic
        if topic == "/joint_states" and got:
            last = got[-1]
            expected = joint_state(index_of(topic, last))
            assert list(last.name) == JOINTS
            assert list(last.position) == pytest.approx(list(expected.position))
            assert len(last.effort) == len(expected.effort)


def test_sigint_file_complete_and_readable_by_rosbags_and_mcap(ros_node, tmp_path):
    path = tmp_path / "run.mcap"
    with running_node("recorder", recorder_args(path)) as recorder:
        publishers = start_publishing(ros_node, recorder)
        published = publish_for(publishers, 3.0)
        time.sleep(1.0)
        recorder.signal_group(signal.SIGINT)
        assert recorder.popen.wait(timeout=15) == 0, recorder.output()
        log = recorder.output()
    destroy(ros_node, publishers)
    assert "closed recording:" in log and "Traceback" not in log, log

    by_rosbags = read_rosbags(path)
    check_contents(by_rosbags, published, complete=True)
    assert len(by_rosbags["/external_wrench"]) >= 0.9 * published["/external_wrench"]
    by_mcap, (header, summary) = read_mcap(path)
    check_contents(by_mcap, published, complete=True)
    assert {t: len(m) for t, m in by_mcap.items()} == {t: len(m) for t, m in by_rosbags.items()}

    assert header.profile == "ros2"
    channels = {c.topic: c for c in summary.channels.values()}
    assert all(c.message_encoding == "cdr" for c in channels.values())
    schema = summary.schemas[channels["/joint_states"].schema_id]
    assert (schema.name, schema.encoding) == ("sensor_msgs/msg/JointState", "ros2msg")
    text = schema.data.decode()
    assert "\n" + "=" * 80 + "\nMSG: std_msgs/Header\n" in text
    assert "MSG: builtin_interfaces/Time\n" in text
    stats = summary.statistics
    assert stats.message_count == sum(len(m) for m in by_mcap.values())
    for topic, got in by_mcap.items():
        assert stats.channel_message_counts[channels[topic].id] == len(got)
    assert 0 < stats.message_start_time < stats.message_end_time
    assert len(summary.chunk_indexes) >= 2  # closed on time as well as on size
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    received, written = re.search(r"(\d+) messages received, (\d+) written", log).groups()
    assert int(received) == int(written) == stats.message_count


def test_sigterm_closes_the_file(ros_node, tmp_path):
    path = tmp_path / "term.mcap"
    topics = ("/joint_states", "/controller/energy")
    with running_node("recorder", recorder_args(path, topics)) as recorder:
        publishers = start_publishing(ros_node, recorder, topics)
        published = publish_for(publishers, 1.0)
        time.sleep(0.5)
        recorder.signal_group(signal.SIGTERM)
        assert recorder.popen.wait(timeout=15) == 0, recorder.output()
    destroy(ros_node, publishers)
    check_contents(read_rosbags(path), published, complete=True)
    messages, (_, summary) = read_mcap(path)
    assert summary is not None and summary.statistics.message_count == sum(published.values())


def test_sigkill_leaves_every_closed_chunk_readable(ros_node, tmp_path):
    path = tmp_path / "killed.mcap"
    topics = ("/joint_states", "/controller/energy")
    with running_node("recorder", recorder_args(path, topics)) as recorder:
        publishers = start_publishing(ros_node, recorder, topics)
        before_pause = publish_for(publishers, 1.5)
        time.sleep(1.5)  # > chunk_interval_s: the idle chunk is closed by the timer
        published = publish_for(publishers, 1.0, before_pause)
        recorder.signal_group(signal.SIGKILL)  # while messages are arriving
        recorder.popen.wait(timeout=10)
    destroy(ros_node, publishers)
    by_rosbags = read_rosbags(path)
    check_contents(by_rosbags, published, complete=False)
    by_mcap, (_, summary) = read_mcap(path)
    assert summary is None  # killed: no summary, the provisional end of file
    assert {t: len(m) for t, m in by_mcap.items()} == {t: len(m) for t, m in by_rosbags.items()}
    for topic in topics:  # everything before the pause, and most of what came after
        assert len(by_rosbags[topic]) >= before_pause[topic] + 0.3 * (
            published[topic] - before_pause[topic]), topic


def test_unwritable_path_is_reported_once_without_traceback(tmp_path):
    blocker = tmp_path / "not_a_directory"
    blocker.write_text("")
    path = blocker / "run.mcap"
    with running_node("recorder", ["--ros-args", "-p", f"output_path:={path}"]) as recorder:
        code = recorder.popen.wait(timeout=20)
        log = recorder.output()
    assert code == 1, log
    assert str(path) in log and "Traceback" not in log, log
    assert log.count("[ERROR]") == 1, log


def test_existing_file_is_not_overwritten(tmp_path):
    path = tmp_path / "old.mcap"
    path.write_bytes(b"precious")
    with running_node("recorder", ["--ros-args", "-p", f"output_path:={path}"]) as recorder:
        assert recorder.popen.wait(timeout=20) == 1
        log = recorder.output()
    assert "exists already" in log and str(path) in log, log
    assert path.read_bytes() == b"precious"
