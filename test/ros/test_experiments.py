"""The experiment runner end to end: the shortened form of each experiment through the
real nodes (sim in lockstep, controller, recorder, trajectory), its pass criteria, and
each recording read back with rosbags' AnyReader."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

EXPECTED_TOPICS = {"/joint_states", "/effort_commands", "/controller/energy", "/controller/current_pose",
                   "/controller/constraints", "/experiment"}


@pytest.fixture(scope="module")
def quick_results(tmp_path_factory):
    from energy_aware_controller.processes import executable
    output = tmp_path_factory.mktemp("experiments")
    completed = subprocess.run([str(executable("experiments")), "--quick", "--output", str(output)],
                               capture_output=True, text=True, timeout=540)
    sys.stdout.write(completed.stdout[-4000:])
    assert completed.returncode in (0, 2), completed.stdout + completed.stderr  # 2 = ran, a criterion failed
    assert (output / "summary.json").is_file(), completed.stdout
    return output, json.loads((output / "summary.json").read_text()), completed.stdout


def _criteria(summary, number):
    experiment = next(e for e in summary["experiments"] if e["number"] == number)
    return experiment, {c["name"]: c for c in experiment["criteria"]}


def test_progress_is_shown_and_figures_written(quick_results):
    output, summary, stdout = quick_results
    assert "experiment 1" in stdout and "100 %" in stdout and "ROS_DOMAIN_ID" in stdout
    for name in ("exp1_fig3_flange.png", "exp1_fig4_energy.png", "exp2_fig6_links.png", "exp3_fig7_joints.png"):
        assert (output / name).stat().st_size > 10_000, name
    assert "| criterion |" in (output / "summary.md").read_text()


def test_experiment1_flange_never_crosses_and_energy_is_capped(quick_results):
    _, summary, _ = quick_results
    _, c = _criteria(summary, 1)
    assert c["min distance flange to C1/C2"]["passed"], c["min distance flange to C1/C2"]
    assert c["max stored energy T + lambda U"]["passed"], c["max stored energy T + lambda U"]


def test_experiment2_links_never_cross_c3_and_the_arm_returns(quick_results):
    _, summary, _ = quick_results
    _, c = _criteria(summary, 2)
    for point in ("link_4", "link_6", "link_7"):
        assert c[f"min distance {point} to C3"]["passed"], c[f"min distance {point} to C3"]
    for point in ("link_6", "link_7"):
        assert c[f"{point} reaches the activation zone"]["passed"]
    assert next(v for k, v in c.items() if k.startswith("return-to-goal"))["passed"]
    assert c["max spring energy lambda U"]["passed"]


def test_experiment3_joints_stay_off_their_limits_with_growing_torque(quick_results):
    _, summary, _ = quick_results
    _, c = _criteria(summary, 3)
    assert c["max E_total (unscaled)"]["passed"], "the arm was not made compliant"
    for joint in ("A2", "A4", "A6"):
        assert c[f"min distance {joint} to its limit"]["passed"], c[f"min distance {joint} to its limit"]
        assert c[f"rank correlation |tau_JLA| vs distance {joint}"]["passed"]


def test_recordings_open_in_rosbags_with_the_expected_topics(quick_results):
    from rosbags.highlevel import AnyReader
    output, summary, _ = quick_results
    for experiment in summary["experiments"]:
        with AnyReader([Path(experiment["recording"])]) as reader:
            topics = {c.topic for c in reader.connections}
            assert EXPECTED_TOPICS <= topics, (experiment["key"], topics)
            counts = {c.topic: c.msgcount for c in reader.connections}
            assert counts["/joint_states"] > 1000
            connection = next(c for c in reader.connections if c.topic == "/controller/energy")
            _, _, raw = next(reader.messages(connections=[connection]))
            assert len(reader.deserialize(raw, connection.msgtype).data) == 10
        if experiment["number"] == 1:
            assert "/goal_pose" in topics
        if experiment["number"] == 2:
            assert "/external_wrench" in topics
        if experiment["number"] == 3:
            assert "/external_joint_torques" in topics


def _joint_states(path: Path) -> dict:
    """stamp (ns) → positions and velocities of every recorded joint state (mcap's own reader)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    states = {}
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _, _, _, message in reader.iter_decoded_messages(topics=["/joint_states"]):
            stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
            states[stamp] = (tuple(message.position), tuple(message.velocity))
    return states


def test_a_lockstep_run_is_reproducible(quick_results, tmp_path):
    """The same experiment again: every joint state recorded in both runs is the same to the bit."""
    from energy_aware_controller.processes import executable
    output, _, _ = quick_results
    completed = subprocess.run([str(executable("experiments")), "--quick", "--experiments", "2",
                                "--output", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert completed.returncode in (0, 2), completed.stdout + completed.stderr
    name = "exp2_multiple_link_restriction.mcap"
    first, second = _joint_states(output / name), _joint_states(tmp_path / name)
    common = sorted(set(first) & set(second))
    assert len(common) > 0.9 * max(len(first), len(second)) and common[-1] > 5e9, (len(first), len(second))
    worst = max(max(abs(a - b) for a, b in zip(first[t][0] + first[t][1], second[t][0] + second[t][1]))
                for t in common)
    assert worst <= 1e-9, f"the runs differ by up to {worst} (rad or rad/s)"


PER_TICK_TOPICS = ("/joint_states", "/controller/energy", "/controller/current_pose", "/controller/constraints")
STEP_NS = 1_000_000  # the sim's 1 ms step, one state per step


def test_every_tick_of_an_experiment_is_in_its_recording(quick_results):
    """The runner's lockstep sim and controller run as fast as they can while the recorder
    writes ~5 topics per tick; a recorder that falls behind for a moment must still get
    every message (the publishers keep enough history to repair it), and whatever it did
    not get is counted in the file's metadata and its closing line."""
    import numpy as np
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from energy_aware_controller.recording.mcap_file import COUNTS_METADATA

    output, _, _ = quick_results
    path = output / "exp2_multiple_link_restriction.mcap"
    stamps_ns, counts = [], {}
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(topics=list(PER_TICK_TOPICS)):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/joint_states":
                stamps_ns.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        stream.seek(0)
        metadata = {m.name: dict(m.metadata) for m in make_reader(stream).iter_metadata()}
    # a lockstep sim publishes a state again while it waits (paused, or for an answer): unique stamps
    stamps = np.unique(np.array(stamps_ns))
    steps = np.diff(stamps)
    missing = int(np.sum(steps // STEP_NS - 1))
    assert stamps.size > 8000 and missing == 0 and (steps == STEP_NS).all(), (
        f"{stamps.size} joint states, {missing} missing, largest gap {steps.max() / 1e6} ms")
    # the controller answers every state from its start on: one of each per tick, none lost
    for topic in PER_TICK_TOPICS[1:]:
        assert 0 < stamps.size - counts[topic] < 5000, (topic, counts[topic], stamps.size)
    assert abs(counts["/controller/energy"] - counts["/controller/current_pose"]) <= 2, counts
    recorded = metadata[COUNTS_METADATA]
    for topic in PER_TICK_TOPICS:
        assert recorded[f"lost:{topic}"] == "0", (topic, recorded)
        assert recorded[f"received:{topic}"] == str(counts[topic]), (topic, recorded)
