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
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import serialize_message
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ros_probe import ros_init
from energy_aware_controller.processes import running_node

pytestmark = pytest.mark.ros

JOINTS = [f"lbr_A{i}" for i in range(1, 8)]


class RecorderStatus:
    """The recorder's own /diagnostics status, as the test node last heard it."""

    def __init__(self, node):
        self.path = ""
        self.values: dict[str, str] = {}
        self.level = None
        self.message = ""
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name.startswith("recorder:") and status.hardware_id == self.path:
                self.values = {kv.key: kv.value for kv in status.values}
                self.level, self.message = status.level, status.message

    def watch(self, path: Path) -> None:
        """Listen to the recorder writing ``path`` from now on (forget any earlier one)."""
        self.path = str(path)
        self.values, self.level, self.message = {}, None, ""

    def count(self, key: str) -> int:
        return int(self.values.get(key, "-1"))

    def wait_for(self, predicate, timeout_s: float = 30.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()


@pytest.fixture(scope="module")
def ros_node():
    ros_init()
    node = rclpy.create_node("recorder_test_publisher")
    node.recorder_status = RecorderStatus(node)
    yield node
    node.recorder_status.executor.shutdown()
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
    # matched on both sides: our publishers see the recorder, the recorder (its
    # diagnostics) sees our publishers
    status = node.recorder_status
    assert status.wait_for(lambda: all(p.get_subscription_count() >= 1 for p in publishers.values())
                           and all(status.count(f"publishers:{t}") >= 1 for t in topics)), (
        status.values, recorder.output())
    return publishers


def wait_until_received(node, published: dict[str, int], topics) -> None:
    """Until the recorder's diagnostics count every message of ``topics`` as received."""
    status = node.recorder_status
    assert status.wait_for(lambda: all(status.count(f"received:{t}") >= published[t] for t in topics)), (
        status.values, published)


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
            time.sleep(delay)  # the streams' pacing: the stimulus, not a wait for a condition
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


def read_rosbags_partial(path: Path) -> dict[str, list]:
    """What a reader finds in the file as it is now (it may be being written)."""
    try:
        return read_rosbags(path)
    except Exception:  # noqa: BLE001 - not yet readable: nothing found
        return {}


def metadata_counts(path: Path) -> dict[str, str]:
    from energy_aware_controller.recording.mcap_file import COUNTS_METADATA

    with open(path, "rb") as stream:
        records = [m for m in make_reader(stream).iter_metadata() if m.name == COUNTS_METADATA]
    assert len(records) == 1, records
    return dict(records[0].metadata)


def recorder_args(path: Path, topics=tuple(STREAMS), node=None) -> list[str]:
    if node is not None:
        node.recorder_status.watch(path)
    return ["--ros-args", "-p", f"output_path:={path}", "-p", f"topics:=[{','.join(topics)}]",
            "-p", "chunk_interval_s:=0.5", "-p", "diagnostics_period_s:=0.2"]


def check_contents(messages: dict[str, list], published: dict[str, int], complete: bool):
    for topic, count in published.items():
        got = messages.get(topic, [])
        if topic == "/diagnostics":  # the recorder's own status goes there too
            got = [m for m in got if not m.status[0].name.startswith("recorder:")]
        best_effort = STREAMS[topic][3]
        if complete and not best_effort:
            assert len(got) == count, f"{topic}: {len(got)} recorded of {count} published"
        else:
            assert len(got) <= count
        indices = [index_of(topic, m) for m in got]
        if topic == "/controller/energy":
            indices = [k for k in indices if k >= 0]
            assert sum(1 for m in got if len(m.data) == 0) in (len(got) // 2, (len(got) + 1) // 2)
        if best_effort:  # some may be lost, in order
            assert indices == sorted(set(indices)), topic
        else:  # reliable streams: a prefix, in order, no gaps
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
    with running_node("recorder", recorder_args(path, node=ros_node)) as recorder:
        publishers = start_publishing(ros_node, recorder)
        published = publish_for(publishers, 3.0)
        wait_until_received(ros_node, published, [t for t in published if not STREAMS[t][3]])
        recorder.signal_group(signal.SIGINT)
        assert recorder.popen.wait(timeout=15) == 0, recorder.output()
        log = recorder.output()
    destroy(ros_node, publishers)
    assert "closed recording:" in log and "Traceback" not in log, log

    by_rosbags = read_rosbags(path)
    check_contents(by_rosbags, published, complete=True)
    assert by_rosbags["/external_wrench"], "no best-effort message recorded"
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
    received, written, lost = re.search(r"(\d+) messages received, (\d+) written to .*, (\d+) lost", log).groups()
    assert int(received) == int(written) == stats.message_count
    channel = channels["/joint_states"]
    offered = channel.metadata["offered_qos_profiles"]
    assert "reliability: 1" in offered and "durability: 2" in offered, offered  # reliable, volatile
    counts = metadata_counts(path)
    assert counts["received:/joint_states"] == str(published["/joint_states"])
    assert counts["lost:/joint_states"] == "0"


def test_sigterm_closes_the_file(ros_node, tmp_path):
    path = tmp_path / "term.mcap"
    topics = ("/joint_states", "/controller/energy")
    with running_node("recorder", recorder_args(path, topics, ros_node)) as recorder:
        publishers = start_publishing(ros_node, recorder, topics)
        published = publish_for(publishers, 1.0)
        wait_until_received(ros_node, published, topics)
        recorder.signal_group(signal.SIGTERM)
        assert recorder.popen.wait(timeout=15) == 0, recorder.output()
    destroy(ros_node, publishers)
    check_contents(read_rosbags(path), published, complete=True)
    messages, (_, summary) = read_mcap(path)
    assert summary is not None and summary.statistics.message_count == sum(published.values())


def test_a_stop_request_still_records_what_had_reached_the_middleware(ros_node, tmp_path):
    """A burst the recorder's middleware has taken in (every message acknowledged to our
    reliable publisher) but the recorder has not yet written when SIGINT comes: every
    message of it is in the file, as a recorder that lags is asked to stop."""
    path = tmp_path / "burst.mcap"
    topics = ("/joint_states",)
    with running_node("recorder", recorder_args(path, topics, ros_node)) as recorder:
        publishers = start_publishing(ros_node, recorder, topics)
        publisher = ros_node.create_publisher(JointState, "/joint_states",
                                              QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                                         reliability=ReliabilityPolicy.RELIABLE))
        assert ros_node.recorder_status.wait_for(lambda: publisher.get_subscription_count() >= 1)
        burst = 4000  # under the middleware's 5000 samples a keep-all reader holds untaken
        # serialized ahead: sent faster than the recorder writes them, so many still wait when it stops
        serialized = [serialize_message(joint_state(i)) for i in range(burst)]
        for data in serialized:
            publisher.publish(data)
        assert publisher.wait_for_all_acked(Duration(seconds=20)), "the recorder's middleware did not take the burst"
        recorder.signal_group(signal.SIGINT)
        assert recorder.popen.wait(timeout=15) == 0, recorder.output()
        log = recorder.output()
    ros_node.destroy_publisher(publisher)
    destroy(ros_node, publishers)
    recorded = [index_of("/joint_states", m) for m in read_rosbags(path).get("/joint_states", [])]
    assert recorded == list(range(burst)), (
        f"{len(recorded)} of the {burst} messages acknowledged before the stop are in the file\n{log[-1500:]}")
    assert "Traceback" not in log and "gave up" not in log, log


def test_sigkill_leaves_every_closed_chunk_readable(ros_node, tmp_path):
    path = tmp_path / "killed.mcap"
    topics = ("/joint_states", "/controller/energy")
    with running_node("recorder", recorder_args(path, topics, ros_node)) as recorder:
        publishers = start_publishing(ros_node, recorder, topics)
        before_pause = publish_for(publishers, 1.5)
        # idle: the open chunk is closed by the timer (chunk_interval_s), so the file holds it all
        assert ros_node.recorder_status.wait_for(
            lambda: all(len(read_rosbags_partial(path).get(t, [])) >= before_pause[t] for t in topics)), (
            before_pause, ros_node.recorder_status.values)
        # more than a chunk's size (256 KiB uncompressed) after the pause, all received
        published = publish_for(publishers, 1.0, before_pause)
        wait_until_received(ros_node, published, topics)
        recorder.signal_group(signal.SIGKILL)
        recorder.popen.wait(timeout=10)
    destroy(ros_node, publishers)
    by_rosbags = read_rosbags(path)
    check_contents(by_rosbags, published, complete=False)
    by_mcap, (_, summary) = read_mcap(path)
    assert summary is None  # killed: no summary, the provisional end of file
    assert {t: len(m) for t, m in by_mcap.items()} == {t: len(m) for t, m in by_rosbags.items()}
    for topic in topics:  # everything before the pause
        assert len(by_rosbags[topic]) >= before_pause[topic], topic
    # and the chunk closed on size after it
    assert sum(len(by_rosbags[t]) for t in topics) > sum(before_pause.values())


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


def test_messages_lost_before_the_recorder_are_counted_everywhere(ros_node, tmp_path):
    """A reliable publisher keeping only its last message, and a recorder that stops
    (SIGSTOP) while it publishes: what the recorder never got is counted lost, per topic,
    in its diagnostics, its closing line and the file's metadata; received + lost is
    what was published."""
    path = tmp_path / "lossy.mcap"
    topic = "/joint_states"
    with running_node("recorder", recorder_args(path, (topic,), ros_node)) as recorder:
        publisher = ros_node.create_publisher(JointState, topic, QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE))
        status = ros_node.recorder_status
        assert recorder.wait_for_output(f"recording {topic} (", 15.0), recorder.output()
        assert status.wait_for(lambda: publisher.get_subscription_count() >= 1
                               and status.count(f"publishers:{topic}") >= 1), status.values
        # the publisher can see the match before the recorder's reader does: what goes out
        # before that reaches nobody and is not "lost" either; count from the first received
        deadline = time.monotonic() + 15.0
        while status.count(f"received:{topic}") < 1 and time.monotonic() < deadline:
            publish_for({topic: publisher}, 0.01)
            status.wait_for(lambda: False, 0.05)
        status.wait_for(lambda: False, 2.0)  # the last of those in flight arrive and are counted
        warm = status.count(f"received:{topic}")
        assert warm >= 1, status.values
        before = publish_for({topic: publisher}, 0.2)
        wait_until_received(ros_node, {topic: before[topic] + warm}, [topic])
        recorder.signal_group(signal.SIGSTOP)
        try:
            published = publish_for({topic: publisher}, 1.0, before)
        finally:
            recorder.signal_group(signal.SIGCONT)
        n = published[topic] + warm
        assert status.wait_for(lambda: status.count(f"received:{topic}") + status.count(f"lost:{topic}") >= n), (
            status.values, n)
        assert status.count(f"lost:{topic}") > 0, status.values
        assert status.level == DiagnosticStatus.WARN and "lost" in status.message, status.message
        recorder.signal_group(signal.SIGINT)
        assert recorder.popen.wait(timeout=15) == 0, recorder.output()
        log = recorder.output()
    ros_node.destroy_publisher(publisher)
    recorded = read_rosbags(path)[topic]
    counts = metadata_counts(path)
    lost = int(counts[f"lost:{topic}"])
    assert lost > 0 and len(recorded) + lost == n, (len(recorded), lost, n)
    assert int(counts[f"received:{topic}"]) == len(recorded)
    assert f"{lost} lost before reaching the recorder" in log and "[WARN]" in log, log
    assert f"lost before reaching the recorder ({lost} in all)" in log or "message(s) lost" in log, log
