"""The MCAP file writer without DDS: definitions, crash tolerance, write failures, CDR slack.

CDR bytes are produced by rclpy's serializer (the bytes the recorder really receives).
"""
from __future__ import annotations

import errno
import shutil
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from energy_aware_controller.recording import McapRecording, RecordingError, resolve_output_path
from energy_aware_controller.recording import mcap_file
from energy_aware_controller.ros_wire.cdr import CdrLayout, message_definition

pytestmark = pytest.mark.integration

ENERGY = "std_msgs/msg/Float64MultiArray"
JOINTS = "sensor_msgs/msg/JointState"


def record(path: Path, count: int, close: bool = True, **kwargs) -> McapRecording:
    recording = McapRecording(path, chunk_size_bytes=4096, **kwargs)
    channel = recording.add_topic("/energy", ENERGY, message_definition(ENERGY))
    layout = CdrLayout(ENERGY, message_definition(ENERGY))
    for i in range(count):
        data = [] if i % 2 else [float(i)]
        recording.write(channel, 1_000 + i, layout.trim(serialize_message(Float64MultiArray(data=data))))
    if close:
        recording.close()
    return recording


def rosbags_values(path: Path) -> list[list[float]]:
    with AnyReader([path]) as reader:
        return [list(reader.deserialize(raw, c.msgtype).data) for c, _, raw in reader.messages()]


def test_definition_has_every_dependency_once_in_ros2msg_form():
    text = message_definition(JOINTS)
    sections = text.split("\n" + "=" * 80 + "\n")
    assert sections[0].startswith("# This is a message that holds data")
    assert [s.splitlines()[0] for s in sections[1:]] == [
        "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    assert "MultiArrayDimension" in message_definition(ENERGY)


def test_closed_file_has_summary_statistics_and_reads_in_rosbags_and_mcap(tmp_path):
    path = tmp_path / "closed.mcap"
    recording = record(path, 500)
    assert recording.counts["/energy"].written == 500
    values = rosbags_values(path)
    assert values[0] == [0.0] and values[1] == [] and len(values) == 500
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        decoded = [list(m.data) for *_, m in reader.iter_decoded_messages()]
    assert decoded == values
    assert summary.statistics.message_count == 500
    assert summary.statistics.message_start_time == 1_000
    assert summary.statistics.message_end_time == 1_499
    assert len(summary.chunk_indexes) > 1


def test_lost_counts_and_offered_qos_are_in_the_file(tmp_path):
    path = tmp_path / "counted.mcap"
    recording = McapRecording(path)
    infinite = "{sec: 9223372036, nsec: 854775807}"
    offered = (f"- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline: {infinite}\n"
               f"  lifespan: {infinite}\n  liveliness: 1\n  liveliness_lease_duration: {infinite}\n"
               "  avoid_ros_namespace_conventions: false\n")
    channel = recording.add_topic("/joint_states", JOINTS, message_definition(JOINTS), offered)
    recording.add_topic("/idle", ENERGY, message_definition(ENERGY))
    for i in range(10):
        recording.write(channel, 1_000 + i, serialize_message(JointState(name=["A1"], position=[float(i)])))
    recording.count_lost("/joint_states", 3)
    recording.count_lost("/joint_states", 2)
    recording.close()
    assert recording.lost == 5
    line = recording.summary_line()
    assert "10 messages received, 10 written" in line and "5 lost before reaching the recorder" in line, line
    assert "/joint_states 10/10 (5 lost)" in line and "/idle 0/0" in line, line
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        stream.seek(0)
        channels = {c.topic: c for c in make_reader(stream).get_summary().channels.values()}
    counts = metadata[mcap_file.COUNTS_METADATA]
    assert counts["received:/joint_states"] == "10" and counts["lost:/joint_states"] == "5"
    assert counts["received:/idle"] == "0" and counts["lost:/idle"] == "0"
    assert (counts["received"], counts["lost"]) == ("10", "5")
    assert channels["/joint_states"].metadata["offered_qos_profiles"] == offered
    assert len(rosbags_values_any(path)) == 10


def rosbags_values_any(path: Path) -> list:
    with AnyReader([path]) as reader:
        return [raw for _, _, raw in reader.messages()]


def test_unclosed_file_holds_every_committed_chunk(tmp_path):
    path = tmp_path / "live.mcap"
    recording = record(path, 500, close=False)
    killed = tmp_path / "killed.mcap"
    shutil.copy(path, killed)  # what SIGKILL would leave
    written = recording.counts["/energy"].written
    assert 0 < written < 500
    assert len(rosbags_values(killed)) == written
    recording.close()


def test_disk_full_keeps_what_was_written_and_names_the_path(tmp_path, monkeypatch):
    path = tmp_path / "full.mcap"
    real_pwrite = mcap_file.os.pwrite
    calls = {"n": 0}

    def pwrite_until_full(fd, data, offset):
        calls["n"] += 1
        if calls["n"] == 5:  # then the truncation frees room for the 50-byte end again
            real_pwrite(fd, bytes(data)[: len(data) // 2], offset)  # a torn chunk
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_pwrite(fd, data, offset)

    monkeypatch.setattr(mcap_file.os, "pwrite", pwrite_until_full)
    with pytest.raises(RecordingError, match=str(path)) as raised:
        record(path, 2000)
    assert "No space left" in str(raised.value)
    monkeypatch.undo()
    values = rosbags_values(path)
    assert 0 < len(values) < 2000
    assert values[0] == [0.0]


def test_unwritable_file_is_refused_at_creation():
    with pytest.raises(RecordingError, match="/dev/full"):
        McapRecording("/dev/full")


def test_output_path_forms(tmp_path):
    assert resolve_output_path(str(tmp_path)).parent == tmp_path.resolve()
    assert resolve_output_path(str(tmp_path)).name.startswith("eac_")
    assert resolve_output_path(str(tmp_path / "new" / "dir") + "/").parent.name == "dir"
    assert resolve_output_path(str(tmp_path / "run")).name == "run.mcap"
    (tmp_path / "old.mcap").write_bytes(b"x")
    with pytest.raises(RecordingError, match="exists already"):
        resolve_output_path(str(tmp_path / "old.mcap"))
    assert resolve_output_path(str(tmp_path / "old.mcap"), overwrite=True).name == "old.mcap"
    (tmp_path / "file").write_text("")
    with pytest.raises(RecordingError, match="cannot create the directory"):
        resolve_output_path(str(tmp_path / "file" / "run.mcap"))


def labelled_empty_energy() -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="E_total,lambda", size=0, stride=0)]
    return msg


@pytest.mark.parametrize("msg", [
    Float64MultiArray(),
    Float64MultiArray(data=[1.0, 2.0]),
    labelled_empty_energy(),
    JointState(name=["a", "b"], position=[1.0, 2.0]),
    JointState(name=["a"], position=[1.0], velocity=[], effort=[3.0]),
    JointState(),
])
def test_trimmed_rclpy_bytes_decode_in_rosbags_and_keep_every_field(msg):
    type_name = f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"
    raw = serialize_message(msg)
    trimmed = CdrLayout(type_name, message_definition(type_name)).trim(raw)
    assert deserialize_message(trimmed, type(msg)) == msg
    get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(trimmed, type_name)  # raises if not
