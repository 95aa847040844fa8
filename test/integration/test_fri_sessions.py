"""FRI sessions as KUKA's own clients run them, against the MuJoCo robot emulator (no ROS).

The clients here are scripted over a plain UDP socket and the wire module only,
written the way KUKA's SDK examples behave (docs/real_robot.md, §1): in the commanding states a
torque client sends the *unchanged* ipo position plus torques of its own; a
joint-position client sends ``ipo + offset``; a wrench client sends the ipo
position plus a wrench. Both FRI versions (2.7 framed). Send period 5 ms with a
lenient reply deadline: this process runs both ends on a machine shared with other work.
Every wait is on a condition with a bounded timeout.
"""
import math
import socket
import sys
import threading
import time

import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.model.robot_model import RobotModel
from energy_aware_controller.description import iiwa7_urdf_path
from energy_aware_controller.fri.client.client_config import FriClientConfig
from energy_aware_controller.fri.client.fri_client import FriClient
from energy_aware_controller.fri.emulator.config import EmulatorConfig
from energy_aware_controller.fri.emulator.robot import FriRobotEmulator
from energy_aware_controller.fri.schema import schema_for
from energy_aware_controller.fri.wire import (COMMAND_MESSAGE_ID, MONITORING_MESSAGE_ID, decode_command,
                                              decode_monitoring, encode_command, encode_monitoring, next_counter)
from helpers import wait_until

pytestmark = pytest.mark.integration

VERSIONS = pytest.mark.parametrize("version", ["1.15", "2.7"])
ROBOT = RobotModel.from_urdf(iiwa7_urdf_path())


@pytest.fixture(autouse=True)
def short_switch_interval():
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    yield
    sys.setswitchinterval(old)




class ScriptedClient:
    """A KUKA-style FRI client: ``policy(state_name, monitoring, command_data)`` fills the
    command of every answered message. ``counter_step`` (1 = KUKA's) and
    ``reflect_offset`` (0 = KUKA's) let a test break the header rules."""

    def __init__(self, version: str, policy, counter_step: int = 1, reflect_offset: int = 0):
        self.schema = schema_for(version)
        self.policy = policy
        self.counter_step, self.reflect_offset = counter_step, reflect_offset
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.port = self.sock.getsockname()[1]
        self.counter = 0
        self.seen: list = []  # (state name, ipo A1..A7 or None, measured A1..A7) per message
        self.errors: list[str] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self):
        states = {v: k for k, v in self.schema.enums["FRISessionState"].items()}
        while not self._stop.is_set():
            try:
                data, address = self.sock.recvfrom(2048)
            except socket.timeout:
                continue
            except OSError:
                return
            try:
                monitoring = decode_monitoring(self.schema, data)
            except Exception as exc:  # noqa: BLE001 - recorded, the test asserts none happened
                self.errors.append(str(exc))
                continue
            state = states[monitoring.connectionInfo.sessionState]
            ipo = (list(monitoring.ipoData.jointPosition.value)
                   if monitoring.ipoData.HasField("jointPosition") else None)
            self.seen.append((state, ipo, list(monitoring.monitorData.measuredJointPosition.value)))
            if state == "IDLE":
                continue
            command = self.schema.command_message()
            command.header.messageIdentifier = COMMAND_MESSAGE_ID
            command.header.sequenceCounter = self.counter
            command.header.reflectedSequenceCounter = (monitoring.header.sequenceCounter + self.reflect_offset) % 2**32
            try:
                self.policy(state, monitoring, command.commandData)
            except Exception as exc:  # noqa: BLE001 - a broken policy is the test's failure
                self.errors.append(f"policy failed: {exc!r}")
                continue
            try:
                self.sock.sendto(encode_command(command), address)
            except OSError as exc:
                self.errors.append(str(exc))
            self.counter = (self.counter + self.counter_step) % 2**32

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.sock.close()


@pytest.fixture
def session():
    made = []

    def make(version, policy, client_kwargs=None, **emulator_kwargs):
        client = ScriptedClient(version, policy, **(client_kwargs or {}))
        emulator_kwargs.setdefault("send_period_ms", 5)
        emulator_kwargs.setdefault("reply_deadline_cycles", 10)
        emulator = FriRobotEmulator(EmulatorConfig(fri_version=version, client_port=client.port, bind_port=0,
                                                   **emulator_kwargs))
        made.append((client, emulator))
        emulator.start()
        return client, emulator

    yield make
    for client, emulator in made:
        emulator.close()
        client.close()


def _ipo(monitoring):
    return np.array(monitoring.ipoData.jointPosition.value)


def _measured(monitoring):
    return np.array(monitoring.monitorData.measuredJointPosition.value)


def _hold_commanded(monitoring, data):
    """1.x monitoring states: the robot's commanded positions (2.x: the header only)."""
    if "commandedJointPosition" in monitoring.monitorData.DESCRIPTOR.fields_by_name \
            and monitoring.monitorData.HasField("commandedJointPosition"):
        data.jointPosition.value.extend(monitoring.monitorData.commandedJointPosition.value)


def _active(emulator):
    return emulator.status.session_state == "COMMANDING_ACTIVE"


# --- TORQUE mode, stiffness 0: KUKA's torque example sends the ipo position unchanged ---

class TorquePolicy:
    """ipo position unchanged; +3 N m on A4 until it moved 0.3 rad, then damping that stops it."""

    def __init__(self):
        self.start_a4 = None
        self.max_travel_rad = 0.0
        self.active_ipo = []

    def __call__(self, state, monitoring, data):
        if state in ("COMMANDING_WAIT", "COMMANDING_ACTIVE"):
            data.jointPosition.value.extend(_ipo(monitoring).tolist())
            torque = np.zeros(7)
            if state == "COMMANDING_ACTIVE":
                q = _measured(monitoring)
                self.active_ipo.append(_ipo(monitoring))
                if self.start_a4 is None:
                    self.start_a4, self.previous_a4 = q[3], q[3]
                self.max_travel_rad = max(self.max_travel_rad, abs(q[3] - self.start_a4))
                velocity = (q[3] - self.previous_a4) / 0.005
                self.previous_a4 = q[3]
                torque[3] = 3.0 if self.max_travel_rad < 0.3 else -20.0 * velocity
            data.jointTorque.value.extend(torque.tolist())
        else:
            _hold_commanded(monitoring, data)


@VERSIONS
def test_a_torque_client_with_zero_stiffness_sending_the_ipo_position_stays_commanding(session, version):
    policy = TorquePolicy()
    client, emulator = session(version, policy)  # stiffness 0 (the default), TORQUE mode
    wait_until(lambda: policy.max_travel_rad > 0.3, 20.0,
               lambda: f"0.3 rad of travel ({policy.max_travel_rad} rad; {emulator.status})")
    wait_until(lambda: len(policy.active_ipo) > 300, 10.0, "300 COMMANDING_ACTIVE cycles")
    status = emulator.status
    assert status.counters.safety_stops == 0 and status.stop_reason == "", status.stop_reason
    assert _active(emulator) and status.counters.overlay_aborts == 0, status.state_history
    # the commanded (ipo) position stayed where the overlay started while A4 moved > 0.2 rad away
    ipo = np.array(policy.active_ipo)
    np.testing.assert_array_equal(ipo, np.repeat(ipo[:1], len(ipo), axis=0))
    assert abs(emulator.joint_position_rad()[3] - ipo[0][3]) > 0.2
    assert not client.errors and status.counters.bad_commands == 0


# --- POSITION / JOINT_POSITION mode: KUKA's joint sine example sends ipo + offset ---

class SinePolicy:
    """ipo + 0.05 sin(2π 0.5 t) on A4, t = the robot's time stamp since the overlay began."""

    AMPLITUDE_RAD, FREQUENCY_HZ = 0.05, 0.5

    def __init__(self):
        self.t0 = None
        self.samples = []  # (ipo A4, measured A4, the sine at the message's time stamp)
        self.offsets = [0.0]  # every offset commanded, oldest first
        self.candidates = []  # per sample: how many offsets had been commanded before it

    def __call__(self, state, monitoring, data):
        if state not in ("COMMANDING_WAIT", "COMMANDING_ACTIVE"):
            _hold_commanded(monitoring, data)
            return
        ipo = _ipo(monitoring)
        offset = 0.0
        if state == "COMMANDING_ACTIVE":
            stamp = monitoring.monitorData.timestamp
            t = stamp.sec + 1e-9 * stamp.nanosec
            self.t0 = t if self.t0 is None else self.t0
            offset = self.AMPLITUDE_RAD * math.sin(2 * math.pi * self.FREQUENCY_HZ * (t - self.t0))
            self.samples.append((ipo[3], _measured(monitoring)[3], offset))
            self.candidates.append(len(self.offsets))  # offsets[:this] were commanded before
        self.offsets.append(offset)
        command = ipo.copy()
        command[3] += offset
        data.jointPosition.value.extend(command.tolist())


LAG_CYCLES = 11  # a timely reply reaches the arm within reply_deadline_cycles (10) + 1 cycles


@VERSIONS
def test_a_joint_position_client_sending_ipo_plus_a_sine_follows_it(session, version):
    policy = SinePolicy()
    mode = "POSITION" if version == "1.15" else "JOINT_POSITION"
    client, emulator = session(version, policy, client_command_mode=mode)
    # one and a half periods of the sine (3 s of robot time = 600 messages at 5 ms)
    wait_until(lambda: len(policy.samples) > 600, 30.0,
               lambda: f"600 samples ({len(policy.samples)}; {emulator.status})")
    samples = np.array(policy.samples)
    ipo, measured, sine = samples.T
    assert np.ptp(ipo) == 0.0  # the planned path holds still: ipo is not the client's command
    # the arm is exactly at ipo + an offset the client commanded before (an ideal position
    # controller), taking them in order; which one depends on when the reply arrived
    offsets = np.array(policy.offsets)
    followed = []
    for offset, known in zip(measured - ipo, policy.candidates):
        matches = np.flatnonzero(np.abs(offsets[:known] - offset) < 1e-12)
        assert matches.size, (offset, offsets[max(0, known - LAG_CYCLES):known])
        followed.append(matches[-1] if not followed else matches[matches >= followed[-1]][0])
    assert all(b >= a for a, b in zip(followed, followed[1:]))
    # so it follows the sine within the sine's change over the reply's lag; stated error: for
    # 95 % of the messages at most that over a timely reply's lag, 2π f A · 11 · 5 ms = 8.6 mrad
    # (a stall of this test process, which runs the client, can delay the rest further)
    error_bound_rad = 2 * math.pi * policy.FREQUENCY_HZ * policy.AMPLITUDE_RAD * LAG_CYCLES * 0.005
    assert np.percentile(np.abs(measured - ipo - sine), 95) <= error_bound_rad
    assert np.max(measured - ipo) == pytest.approx(policy.AMPLITUDE_RAD, abs=error_bound_rad)
    assert np.min(measured - ipo) == pytest.approx(-policy.AMPLITUDE_RAD, abs=error_bound_rad)
    assert _active(emulator) and emulator.status.counters.safety_stops == 0, emulator.status.stop_reason


# --- WRENCH mode: the wrench at the flange through the Jacobian transpose ---

def _flange_pose(q):
    model = ROBOT.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    placement = data.oMf[model.nframes - 1]
    return placement.translation.copy(), placement.rotation.copy()


class WrenchPolicy:
    """ipo position plus 15 N along the flange's own x axis (a zero wrench while waiting)."""

    FORCE_N = 15.0

    def __init__(self):
        self.active_cycles = 0

    def __call__(self, state, monitoring, data):
        if state not in ("COMMANDING_WAIT", "COMMANDING_ACTIVE"):
            _hold_commanded(monitoring, data)
            return
        data.jointPosition.value.extend(_ipo(monitoring).tolist())
        force = self.FORCE_N if state == "COMMANDING_ACTIVE" else 0.0
        data.cartesianWrenchFeedForward.element.extend([force, 0.0, 0.0, 0.0, 0.0, 0.0])
        self.active_cycles += state == "COMMANDING_ACTIVE"


@VERSIONS
def test_a_wrench_client_moves_the_flange_along_the_wrench(session, version):
    policy = WrenchPolicy()
    damping = (20.0, 20.0, 10.0, 10.0, 2.0, 2.0, 1.0)  # the arm must not fly off: joint damping
    client, emulator = session(version, policy, client_command_mode="WRENCH", damping_nms_per_rad=damping)
    wait_until(lambda: _active(emulator), 20.0, lambda: f"COMMANDING_ACTIVE ({emulator.status})")
    start, rotation = _flange_pose(emulator.joint_position_rad())
    direction = rotation[:, 0]  # the flange's x axis in the base frame
    wait_until(lambda: policy.active_cycles > 60, 10.0, "60 COMMANDING_ACTIVE cycles")
    moved = _flange_pose(emulator.joint_position_rad())[0] - start
    assert moved @ direction > 0.01, moved  # at least 1 cm along the force
    assert moved @ direction > 0.7 * np.linalg.norm(moved), moved  # and mostly along it
    assert _active(emulator) and emulator.status.counters.safety_stops == 0, emulator.status.stop_reason


@pytest.mark.parametrize("version, mode", [("2.7", "CARTESIAN_POSE"), ("1.15", "NO_COMMAND_MODE"),
                                           ("2.7", "NO_COMMAND_MODE")])
def test_a_command_mode_that_is_not_emulated_is_refused_at_start(version, mode):
    with pytest.raises(ConfigError, match=f"{mode}.*not emulated"):
        EmulatorConfig(fri_version=version, client_command_mode=mode)


# --- a reply is judged by the state of the message it answers ---

def _torque_policy_header_only(state, monitoring, data):
    """Like KUKA's 2.7 client: nothing but the header while monitoring."""
    if state in ("COMMANDING_WAIT", "COMMANDING_ACTIVE"):
        data.jointPosition.value.extend(_ipo(monitoring).tolist())
        data.jointTorque.value.extend([0.0] * 7)


@VERSIONS
def test_a_late_reply_to_the_last_monitoring_ready_message_does_not_abort_the_overlay(session, version):
    # every reply arrives 1.5 periods after its message, within the deadline: the reply to
    # the last MONITORING_READY message reaches the robot in COMMANDING_WAIT (the deadline
    # is 10 periods, not the 3 of the field report, so that a stall of this process, which
    # also runs the client, does not lower the quality)
    client, emulator = session(version, _torque_policy_header_only, send_period_ms=5, delay_s=0.0075,
                               reply_deadline_cycles=10)
    wait_until(lambda: _active(emulator), 20.0, lambda: f"COMMANDING_ACTIVE ({emulator.status.state_history})")
    wait_until(lambda: emulator.status.counters.timely_replies > 400, 10.0, "400 timely replies")
    counters = emulator.status.counters
    assert counters.overlay_aborts == 0, emulator.status.state_history
    assert counters.monitoring_replies_after_switch >= 1  # the case this test is about happened
    assert _active(emulator)


# --- header checks (sequence counters) ---

@VERSIONS
def test_a_client_whose_counter_never_advances_is_reported_and_loses_quality(session, version):
    client, emulator = session(version, _torque_policy_header_only, client_kwargs={"counter_step": 0})
    wait_until(lambda: emulator.status.counters.client_counter_stalls > 100, 10.0,
               lambda: f"100 client counter stalls ({emulator.status})")
    status = emulator.status
    assert "does not advance" in status.last_error
    assert status.quality in ("POOR", "FAIR") and status.session_state == "MONITORING_WAIT"
    assert all(name in ("IDLE", "MONITORING_WAIT") for _, name, _ in status.state_history), status.state_history


@VERSIONS
def test_a_client_reflecting_the_wrong_counter_is_reported_and_loses_quality(session, version):
    client, emulator = session(version, _torque_policy_header_only, client_kwargs={"reflect_offset": 100_000})
    wait_until(lambda: emulator.status.counters.unknown_reflected > 100, 10.0,
               lambda: f"100 replies reflecting an unknown counter ({emulator.status})")
    status = emulator.status
    assert "reflects sequence counter" in status.last_error
    assert status.quality in ("POOR", "FAIR") and status.counters.timely_replies == 0
    assert all(name in ("IDLE", "MONITORING_WAIT") for _, name, _ in status.state_history), status.state_history


@VERSIONS
def test_kuka_style_clients_complete_a_session_with_correct_headers(session, version):
    """The control case of the two above: the same client with KUKA's counters gets through."""
    client, emulator = session(version, _torque_policy_header_only)
    wait_until(lambda: _active(emulator), 20.0, lambda: f"COMMANDING_ACTIVE ({emulator.status.state_history})")
    counters = emulator.status.counters
    assert counters.client_counter_stalls == 0 and counters.unknown_reflected == 0


def _robot_message(schema, counter, state="MONITORING_READY"):
    message = schema.monitoring_message()
    message.header.messageIdentifier = MONITORING_MESSAGE_ID
    message.header.sequenceCounter = counter
    message.header.reflectedSequenceCounter = 0
    message.connectionInfo.sessionState = schema.enum_value("FRISessionState", state)
    message.connectionInfo.quality = schema.enum_value("FRIConnectionQuality", "EXCELLENT")
    message.monitorData.measuredJointPosition.value.extend([0.0] * 7)
    return encode_monitoring(message)


@VERSIONS
def test_the_bridge_checks_that_the_robot_counter_advances(version):
    schema = schema_for(version)
    client = FriClient(FriClientConfig(torque_limit_nm=tuple(ROBOT.limits.effort_nm), fri_version=version,
                                       remove_gravity=False, bind_host="127.0.0.1", bind_port=0))
    client.open()
    try:
        robot = ("127.0.0.1", 9)
        replies = [client.handle_datagram(_robot_message(schema, counter), robot) for counter in (5, 6, 6, 9, 8, 10)]
        counters = client.status.counters
        assert counters.duplicates == 1 and counters.reordered == 1 and counters.counter_gaps == 1, counters
        assert [reply is not None for reply in replies] == [True, True, False, True, False, True]
        reflected = [decode_command(schema, reply).header.reflectedSequenceCounter for reply in replies if reply]
        counters_sent = [decode_command(schema, reply).header.sequenceCounter for reply in replies if reply]
        assert reflected == [5, 6, 9, 10] and counters_sent == [0, 1, 2, 3]
        assert next_counter(counters_sent[-1]) == client._sequence_counter
    finally:
        client.stop()


# --- the client's command timeout, on the clock the client uses (time.monotonic) ---

def test_the_command_timeout_trips_at_the_first_check_after_the_timeout():
    schema = schema_for("1.15")
    timeout_s = 0.05
    client = FriClient(FriClientConfig(torque_limit_nm=tuple(ROBOT.limits.effort_nm), remove_gravity=False,
                                       command_timeout_s=timeout_s, bind_host="127.0.0.1", bind_port=0))
    client.open()
    client.set_torque_enabled(True)
    try:
        robot = ("127.0.0.1", 9)
        t0 = time.monotonic()
        client.set_torque_command(np.full(7, 1.0), now_s=t0)
        checks = []  # (monotonic before the check, after it, fresh)
        counter = 1
        while time.monotonic() - t0 < 3 * timeout_s:
            message = schema.monitoring_message()
            message.CopyFrom(decode_monitoring(schema, _robot_message(schema, counter, "COMMANDING_ACTIVE")))
            message.ipoData.clientCommandMode = schema.enum_value("ClientCommandMode", "TORQUE")
            message.ipoData.jointPosition.value.extend([0.0] * 7)
            message.connectionInfo.sendPeriod = 1
            before = time.monotonic()
            client.handle_datagram(encode_monitoring(message), robot)
            checks.append((before, time.monotonic(), client.status.command_fresh))
            counter += 1
            time.sleep(0.001)  # the robot's 1 ms send period: the stimulus, not a wait
        first_stale = next(i for i, check in enumerate(checks) if not check[2])
        assert first_stale > 0 and all(fresh for _, _, fresh in checks[:first_stale])
        assert all(not fresh for _, _, fresh in checks[first_stale:])  # and stays tripped
        # never before the timeout ...
        assert checks[first_stale][1] - t0 > timeout_s
        # ... and at the first check after it: the previous check was still within it
        assert checks[first_stale - 1][0] - t0 <= timeout_s
        assert client.status.counters.command_timeouts == 1
        # the client's own record of the trip agrees: still fresh at the check before, stale at it
        status = client.status
        assert status.timeout_last_fresh_age_s <= timeout_s < status.timeout_trip_age_s <= checks[first_stale][1] - t0
    finally:
        client.stop()


# --- the emulator's stale-torque rule, on its own clock (cycles) ---

def test_the_emulator_drops_a_torque_exactly_when_it_is_older_than_the_reply_deadline():
    """Driven cycle by cycle (no thread): a torque applied since cycle k is dropped at
    cycle k + reply_deadline_cycles + 1, not earlier, not later."""
    deadline_cycles = 4
    schema = schema_for("2.7")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as client:
        client.bind(("127.0.0.1", 0))
        client.settimeout(1.0)
        emulator = FriRobotEmulator(EmulatorConfig(fri_version="2.7", client_port=client.getsockname()[1],
                                                   bind_port=0, reply_deadline_cycles=deadline_cycles,
                                                   commanding_delay_s=0.0))
        try:
            counter = 0

            def answer(torque):
                nonlocal counter
                monitoring = decode_monitoring(schema, client.recvfrom(2048)[0])
                command = schema.command_message()
                command.header.messageIdentifier = COMMAND_MESSAGE_ID
                command.header.sequenceCounter = counter
                command.header.reflectedSequenceCounter = monitoring.header.sequenceCounter
                counter += 1
                if monitoring.ipoData.HasField("jointPosition"):
                    command.commandData.jointPosition.value.extend(monitoring.ipoData.jointPosition.value)
                    command.commandData.jointTorque.value.extend(torque)
                emulator.receive_command(encode_command(command))

            for _ in range(1000):  # the session walk, answering every message at once
                emulator.cycle()
                answer([0.0] * 7)
                if _active(emulator):
                    break
            assert _active(emulator), emulator.status.state_history
            emulator.cycle()
            answer([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5])  # the last command: 0.5 N m on A7
            applied = []
            for _ in range(deadline_cycles + 3):
                emulator.cycle()  # no more replies
                client.recvfrom(2048)
                applied.append(float(emulator.commanded_torque_nm()[6]))
            # cycles 1..deadline apply it; the cycle after drops it
            assert applied[:deadline_cycles] == [0.5] * deadline_cycles, applied
            assert applied[deadline_cycles:] == [0.0] * 3, applied
            assert emulator.status.counters.stale_torque_dropped == 1
        finally:
            emulator.close()
