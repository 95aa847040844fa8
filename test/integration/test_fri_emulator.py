"""FRI client core ⇄ UDP (127.0.0.1) ⇄ MuJoCo robot emulator, no ROS.

Both run in this process (each in its own thread); send periods of 2–5 ms (5 ms
unless a test needs faster) and a lenient reply deadline keep the shared
interpreter and a loaded machine from ending sessions. Assertions are on
states and counters, never on tight timings.
"""
import socket

import numpy as np
import pytest

from energy_aware_controller.fri.client.client_config import FriClientConfig
from energy_aware_controller.fri.client.fri_client import FriClient
from energy_aware_controller.fri.gravity import gravity_function
from energy_aware_controller.fri.wire import COMMAND_MESSAGE_ID, encode_command
from fri_pair import ROBOT, both_active, short_switch_interval  # noqa: F401  (short_switch_interval: autouse)
from helpers import wait_until

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("version", ["1.15", "2.7"])
def test_session_walks_to_commanding_active_and_holds(pair_factory, version):
    pair = pair_factory({"fri_version": version}, fri_version=version)
    assert pair.controller(10.0, until=lambda: both_active(pair)), pair.emulator.status
    names = [name for _, name, _ in pair.emulator.status.state_history]
    walk = ["IDLE", "MONITORING_WAIT", "MONITORING_READY", "COMMANDING_WAIT", "COMMANDING_ACTIVE"]
    assert names[:2] == walk[:2] and names[-3:] == walk[2:], names  # a load hiccup may add a detour
    q0 = pair.emulator.joint_position_rad()
    pair.controller(1.0)
    # the controller sends g(q); the bridge removes it; the robot adds its own g: the arm floats still
    assert np.max(np.abs(pair.emulator.joint_position_rad() - q0)) < 0.02
    assert pair.client.status.counters.replies_sent > 100
    assert pair.client.status.counters.bad_datagrams == 0
    assert pair.emulator.status.counters.safety_stops == 0


def test_overlay_torque_moves_the_arm_and_timeout_zeroes_it(pair_factory):
    pair = pair_factory({"command_timeout_s": 0.2})
    assert pair.controller(10.0, until=lambda: both_active(pair))
    q0 = pair.emulator.joint_position_rad()
    pair.extra_nm = np.array([0, 0, 0, 0, 0, 0, 1.0])  # +1 N m on A7 beyond gravity
    assert pair.controller(5.0, until=lambda: pair.emulator.joint_position_rad()[6] - q0[6] > 0.05)
    assert np.max(np.abs(pair.emulator.joint_position_rad()[:6] - q0[:6])) < 0.05
    sent = pair.emulator.status.counters.commands_received
    # no commands: zero overlay, the robot holds against gravity by itself
    wait_until(lambda: pair.client.status.counters.command_timeouts >= 1, 5.0, "the client's command timeout")
    assert not pair.client.status.command_fresh
    wait_until(lambda: not np.any(pair.emulator.commanded_torque_nm()), 5.0,  # after the rate-limited ramp
               "the robot's applied torque to be zero")
    wait_until(lambda: pair.emulator.status.counters.commands_received > sent + 20, 5.0,  # it keeps answering
               "20 more commands at the robot")
    status = pair.client.status  # tripped at the first check after the timeout, on the client's clock
    assert status.timeout_last_fresh_age_s <= 0.2 < status.timeout_trip_age_s


def test_disabled_torque_sends_zero_overlay(pair_factory):
    pair = pair_factory()
    pair.client.set_torque_enabled(False, "gravity check failed")
    pair.extra_nm = np.full(7, 2.0)
    assert pair.controller(10.0, until=lambda: both_active(pair))
    pair.controller(0.3)
    np.testing.assert_allclose(pair.emulator.commanded_torque_nm(), np.zeros(7), atol=1e-12)


def test_late_replies_keep_quality_low(pair_factory):
    # every reply arrives 3 periods late; the robot wants it before the next message
    pair = pair_factory(send_period_ms=2, delay_s=0.006, reply_deadline_cycles=1)
    assert pair.controller(10.0, until=lambda: pair.emulator.status.counters.late_replies > 300)
    status = pair.emulator.status
    assert status.quality in ("POOR", "FAIR")
    assert status.session_state == "MONITORING_WAIT"
    assert all(name in ("IDLE", "MONITORING_WAIT") for _, name, _ in status.state_history), status.state_history
    assert pair.client.status.session_state == "MONITORING_WAIT"


def test_loss_while_commanding_drops_quality_and_the_overlay(pair_factory):
    pair = pair_factory()
    assert pair.controller(10.0, until=lambda: both_active(pair))
    pair.emulator.set_impairments(loss_probability=0.5)
    assert pair.controller(5.0, until=lambda: pair.client.status.counters.session_drops >= 1)
    assert pair.client.status.counters.quality_drops >= 1
    assert pair.emulator.status.counters.overlay_aborts >= 1
    assert any("COMMANDING_ACTIVE -> MONITORING_WAIT" in text for _, text in pair.events)
    pair.emulator.set_impairments(loss_probability=0.0)  # recovers and restarts the overlay
    assert pair.controller(10.0, until=lambda: both_active(pair))


def test_moderate_loss_and_duplicates_keep_commanding(pair_factory):
    pair = pair_factory(loss_probability=0.05, duplicate_probability=0.2, seed=3)
    assert pair.controller(10.0, until=lambda: both_active(pair))
    drops = pair.emulator.status.counters.overlay_aborts
    pair.controller(3.0)
    assert pair.emulator.status.counters.overlay_aborts == drops
    assert pair.client.status.counters.duplicates > 20
    assert pair.emulator.status.counters.monitoring_dropped > 0


def test_receive_multiplier_answers_every_second_message(pair_factory):
    pair = pair_factory(send_period_ms=1, receive_multiplier=2)
    assert pair.controller(10.0, until=lambda: both_active(pair))
    samples = list(pair.samples)
    replied = [counter for counter, answered, _ in samples if answered]
    # the messages answered are exactly those with an even counter the client handled
    assert replied and all(counter % 2 == 0 for counter in replied)
    assert any(counter % 2 == 1 for counter, _, _ in samples)
    assert all(answered for counter, answered, state in samples if counter % 2 == 0 and state != "IDLE")


def test_a_jump_of_the_commanded_position_triggers_a_safety_stop(pair_factory):
    pair = pair_factory(send_period_ms=5)
    assert pair.controller(15.0, until=lambda: both_active(pair))
    rogue = pair.client.schema.command_message()
    rogue.header.messageIdentifier = COMMAND_MESSAGE_ID
    rogue.header.sequenceCounter = 2**31  # ahead of the client's own counter
    rogue.header.reflectedSequenceCounter = pair.emulator.status.sequence_counter
    q = pair.emulator.joint_position_rad()
    rogue.commandData.jointPosition.value.extend((q + np.array([0.5, 0, 0, 0, 0, 0, 0])).tolist())
    rogue.commandData.jointTorque.value.extend([0.0] * 7)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.sendto(encode_command(rogue), pair.emulator.address)
    assert pair.controller(3.0, until=lambda: pair.client.status.session_state == "IDLE")
    assert pair.emulator.status.counters.safety_stops == 1
    assert "A1" in pair.emulator.status.stop_reason and "jumped" in pair.emulator.status.stop_reason
    assert pair.client.status.safety_state == "SAFETY_STOP_LEVEL_1"
    replies = pair.client.status.counters.replies_sent
    received = pair.client.status.counters.received
    wait_until(lambda: pair.client.status.counters.received > received + 20, 5.0,
               "20 more monitoring messages at the client")
    assert pair.client.status.counters.replies_sent == replies  # nothing is sent in IDLE


def test_commanded_position_beyond_limits_triggers_a_safety_stop(pair_factory):
    q_near_limit = (0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 3.05)  # A7 limit ±3.0543 rad
    pair = pair_factory(send_period_ms=5, initial_position_rad=q_near_limit)
    assert pair.controller(15.0, until=lambda: both_active(pair))
    pair.extra_nm = np.array([0, 0, 0, 0, 0, 0, 3.0])  # the arm is pushed past the A7 limit
    assert pair.controller(5.0, until=lambda: pair.emulator.status.counters.safety_stops == 1)
    assert "outside" in pair.emulator.status.stop_reason


def test_bad_datagrams_are_counted_and_survived(pair_factory):
    pair = pair_factory()
    address = ("127.0.0.1", pair.client.config.bind_port or pair.client._sock.getsockname()[1])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for payload in (b"garbage", encode_command(_header_only(pair)), b"\x0a\x05\x08\xc2\xa2\x91\x01"):
            sock.sendto(payload, address)
    assert pair.controller(10.0, until=lambda: both_active(pair))
    assert pair.client.status.counters.bad_datagrams == 3
    assert pair.client.status.counters.internal_errors == 0


def _header_only(pair):
    message = pair.client.schema.command_message()
    message.header.messageIdentifier = COMMAND_MESSAGE_ID  # the wrong identifier for a monitoring message
    message.header.sequenceCounter = 1
    message.header.reflectedSequenceCounter = 1
    return message


def test_torque_fast_path_matches_the_reference_builder():
    """The client's preallocated COMMANDING_ACTIVE command vs commands.build_command (slow reference)."""
    from energy_aware_controller.fri.client.commands import build_command
    from energy_aware_controller.fri.schema import schema_for
    from energy_aware_controller.fri.wire import (MONITORING_MESSAGE_ID, decode_command, encode_command,
                                                  encode_monitoring)
    for version in ("1.15", "2.7"):
        schema = schema_for(version)
        for position_source in ("measured", "ipo"):
            client = FriClient(FriClientConfig(torque_limit_nm=tuple(ROBOT.limits.effort_nm), fri_version=version,
                                               bind_host="127.0.0.1", bind_port=0, position_source=position_source),
                               gravity_nm=gravity_function(ROBOT))
            client.open()
            client.set_torque_enabled(True)
            client.set_torque_command(np.linspace(1.0, 7.0, 7))
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as robot:
                robot.bind(("127.0.0.1", 0))
                monitoring = schema.monitoring_message()
                monitoring.header.messageIdentifier = MONITORING_MESSAGE_ID
                monitoring.header.sequenceCounter = 41
                monitoring.header.reflectedSequenceCounter = 3
                monitoring.connectionInfo.sessionState = schema.enum_value("FRISessionState", "COMMANDING_ACTIVE")
                monitoring.connectionInfo.quality = schema.enum_value("FRIConnectionQuality", "EXCELLENT")
                monitoring.connectionInfo.sendPeriod = 1
                monitoring.monitorData.measuredJointPosition.value.extend([0.1, 0.5, 0.0, -1.0, 0.2, 0.8, 0.3])
                monitoring.ipoData.jointPosition.value.extend([0.11, 0.51, 0.01, -1.01, 0.21, 0.81, 0.31])
                monitoring.ipoData.clientCommandMode = schema.enum_value("ClientCommandMode", "TORQUE")
                sent = client.handle_datagram(encode_monitoring(monitoring), robot.getsockname())
            client.stop()
            overlay = list(decode_command(schema, sent).commandData.jointTorque.value)
            assert any(overlay)
            reference = encode_command(build_command(schema, monitoring, 0, overlay, position_source))
            assert sent == reference, (version, position_source)


def test_the_emulated_arm_is_a_simulation_held_by_its_brake_outside_commanding():
    """The emulator's plant is its Simulation: τ_ext reaches it (and survives a reset),
    the held states engage its brake and leave q unchanged."""
    from energy_aware_controller.fri.emulator.config import EmulatorConfig
    from energy_aware_controller.fri.emulator.robot import FriRobotEmulator
    emulator = FriRobotEmulator(EmulatorConfig(bind_port=0, client_port=9))  # nobody listens: sends may fail
    try:
        tau_ext = np.linspace(-0.7, 0.7, 7)
        emulator.set_external_torque(tau_ext)
        np.testing.assert_array_equal(emulator.sim.external_joint_torques_nm, tau_ext)
        q = np.array(emulator.config.initial_position_rad) + 0.1
        emulator.reset(q)
        np.testing.assert_array_equal(emulator.sim.external_joint_torques_nm, tau_ext)
        for _ in range(5):
            emulator.cycle()
        assert emulator.status.session_state == "MONITORING_WAIT"
        assert emulator.sim.braked
        np.testing.assert_array_equal(emulator.joint_position_rad(), q)
        assert not emulator.sim.qd_rad_per_s.any()
    finally:
        emulator.close()
