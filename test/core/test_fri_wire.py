"""FRI wire format at the byte level, the per-state command table, guard and velocity filter.

Expected bytes are worked out by hand from the protobuf encoding rules
(key = tag << 3 | wire type; varints little-endian base 128) and the schema's tables
(docs/fri_protocol.md), so these tests are an oracle independent of the schema
module. FRI 2.7 datagrams are framed ``length | message | crc``
(docs/fri_protocol.md §2); the expected frames are built here with a bitwise CRC-32
(helpers.crc32_bitwise), not zlib's.
"""
import math
import struct

import numpy as np
import pytest

from energy_aware_controller.errors import ConfigError, InputError
from energy_aware_controller.fri.client.commands import build_command
from energy_aware_controller.fri.schema import FRI_1_15, FRI_2_7, schema_for
from energy_aware_controller.fri.client.torque_guard import TorqueGuard, TorqueGuardConfig
from energy_aware_controller.fri.client.velocity_filter import VelocityFilter
from energy_aware_controller.fri.wire import (COMMAND_MESSAGE_ID, MONITORING_MESSAGE_ID, FramingError,
                                              decode_command, decode_monitoring, encode_command,
                                              encode_monitoring, next_counter, unframe)
from helpers import crc32_bitwise

pytestmark = pytest.mark.core

BOTH = pytest.mark.parametrize("schema", [FRI_1_15, FRI_2_7], ids=["1.15", "2.7"])
Q = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7]


def _command(schema, seq=1, reflected=7):
    message = schema.command_message()
    message.header.messageIdentifier = COMMAND_MESSAGE_ID
    message.header.sequenceCounter = seq
    message.header.reflectedSequenceCounter = reflected
    return message


def _monitoring(schema, state="MONITORING_WAIT", seq=5):
    message = schema.monitoring_message()
    message.header.messageIdentifier = MONITORING_MESSAGE_ID
    message.header.sequenceCounter = seq
    message.header.reflectedSequenceCounter = 0
    message.connectionInfo.sessionState = schema.enum_value("FRISessionState", state)
    message.connectionInfo.quality = schema.enum_value("FRIConnectionQuality", "EXCELLENT")
    message.monitorData.measuredJointPosition.value.extend(Q)
    if schema.is_v1:
        message.monitorData.commandedJointPosition.value.extend([2 * v for v in Q])
    if state.startswith("COMMANDING"):
        message.ipoData.jointPosition.value.extend([3 * v for v in Q])
    message.ipoData.clientCommandMode = schema.enum_value("ClientCommandMode", "TORQUE")
    return message


def _datagram(schema, message_bytes: bytes) -> bytes:
    """What goes on the wire for ``message_bytes``: bare for 1.x, framed for 2.7."""
    if schema.is_v1:
        return message_bytes
    return struct.pack("<I", len(message_bytes)) + message_bytes + struct.pack("<I", crc32_bitwise(message_bytes))


def test_crc_oracle_gives_the_standard_check_value():
    assert crc32_bitwise(b"123456789") == 0xCBF43926  # the CRC-32 check value of the standard


def _doubles_unpacked(tag, values):
    key = bytes([tag << 3 | 1])
    return b"".join(key + struct.pack("<d", v) for v in values)


@BOTH
def test_issue_vector_header_only_command(schema):
    data = encode_command(_command(schema, seq=1, reflected=7))
    assert data == _datagram(schema, bytes.fromhex("0a 08 08 81 80 0d 10 01 18 07"))
    assert decode_command(schema, data).header.sequenceCounter == 1


@BOTH
def test_joint_values_are_unpacked_seven_doubles(schema):
    message = _command(schema)
    message.commandData.jointTorque.value.extend(Q)
    data = encode_command(message)
    joint_values = _doubles_unpacked(1, Q)  # 7 × (0x09 + 8 bytes) = 63 bytes
    command_data = bytes([0x1a, len(joint_values)]) + joint_values  # MessageCommandData.jointTorque = tag 3
    assert data == _datagram(schema, bytes.fromhex("0a 08 08 81 80 0d 10 01 18 07")
                             + bytes([0x12, len(command_data)]) + command_data)


@BOTH
def test_cartesian_vector_is_packed(schema):
    message = _command(schema)
    message.commandData.cartesianWrenchFeedForward.element.extend([1.0] * 6)
    data = encode_command(message)
    packed = bytes([0x0a, 48]) + struct.pack("<6d", *[1.0] * 6)
    header = bytes.fromhex("0a 08 08 81 80 0d 10 01 18 07")
    assert data == _datagram(schema, header + bytes([0x12, 2 + len(packed)]) + bytes([0x12, len(packed)]) + packed)


def test_drive_state_is_unpacked_and_timestamp_is_tag_15():
    message = _monitoring(FRI_1_15)
    message.ClearField("monitorData")
    message.ClearField("connectionInfo")
    message.ClearField("ipoData")
    message.robotInfo.driveState.extend([2] * 7)
    message.monitorData.timestamp.sec = 3
    message.monitorData.timestamp.nanosec = 4
    data = encode_monitoring(message)
    assert bytes([0x12, 14]) + bytes([0x28, 0x02]) * 7 in data  # RobotInfo tag 2, driveState tag 5 varint
    assert bytes([0x1a, 6, 0x7a, 4, 0x08, 3, 0x10, 4]) in data  # monitorData tag 3 -> timestamp tag 15


@BOTH
def test_decode_checks_required_fields(schema):
    # header {messageIdentifier: 0x245142} only: sequence counters missing
    data = _datagram(schema, bytes.fromhex("0a 05 08 c2 a2 91 01"))
    with pytest.raises(InputError, match="sequenceCounter"):
        decode_monitoring(schema, data)
    incomplete = _command(schema)
    incomplete.header.ClearField("reflectedSequenceCounter")
    with pytest.raises(InputError, match="reflectedSequenceCounter"):
        encode_command(incomplete)


@BOTH
def test_decode_rejects_wrong_identifier_garbage_and_oversize(schema):
    with pytest.raises(InputError, match="0x34001"):
        decode_monitoring(schema, encode_command(_command(schema)))
    with pytest.raises(InputError, match="undecodable"):
        decode_monitoring(schema, _datagram(schema, b"\xff\xff\xff\xff not protobuf"))
    with pytest.raises(InputError, match="1500"):
        decode_monitoring(schema, b"\x00" * 1501)
    wrong = _command(schema)
    wrong.header.messageIdentifier = MONITORING_MESSAGE_ID
    with pytest.raises(InputError, match="0x245142"):
        encode_command(wrong)


@BOTH
@pytest.mark.parametrize("count", [0, 6, 8])
def test_exactly_seven_joint_values(schema, count):
    message = _command(schema)
    message.commandData.jointPosition.value.extend([0.0] * count)
    with pytest.raises(InputError, match=f"jointPosition has {count} joint values"):
        encode_command(message)
    monitoring = _monitoring(schema)
    monitoring.monitorData.measuredTorque.value.extend([0.0] * count)
    raw = _datagram(schema, monitoring.SerializeToString())  # bypasses our checks, as a broken robot would
    with pytest.raises(InputError, match="measuredTorque"):
        decode_monitoring(schema, raw)


def test_monitoring_round_trip_size_is_plausible():
    message = _monitoring(FRI_1_15, "COMMANDING_ACTIVE")
    for name in ("measuredTorque", "commandedTorque", "externalTorque"):
        getattr(message.monitorData, name).value.extend(Q)
    data = encode_monitoring(message)
    assert 300 < len(data) < 1500
    assert decode_monitoring(FRI_1_15, data) == message


def test_version_differences():
    monitor_1 = FRI_1_15.monitoring_message.DESCRIPTOR.fields_by_name
    monitor_2 = FRI_2_7.monitoring_message.DESCRIPTOR.fields_by_name
    data_1 = FRI_1_15.monitoring_message().monitorData.DESCRIPTOR.fields_by_name
    data_2 = FRI_2_7.monitoring_message().monitorData.DESCRIPTOR.fields_by_name
    assert "commandedJointPosition" in data_1 and "commandedJointPosition" not in data_2
    assert "externalForce" in data_2 and data_2["externalForce"].number == 6 and "externalForce" not in data_1
    assert monitor_1["endOfMessageData"].number == 15 and "endOfMessageData" not in monitor_2
    assert "endOfMessageData" not in FRI_2_7.command_message.DESCRIPTOR.fields_by_name
    assert FRI_1_15.enums["ClientCommandMode"]["POSITION"] == 1
    assert FRI_2_7.enums["ClientCommandMode"]["JOINT_POSITION"] == 1
    assert FRI_2_7.enums["ClientCommandMode"]["CARTESIAN_POSE"] == 4
    assert "CARTESIAN_POSE" not in FRI_1_15.enums["ClientCommandMode"]
    # common tags are unchanged: a message using only them is the same bytes in both
    assert bytes(unframe(encode_monitoring(_monitoring(FRI_2_7)))) == \
        _strip_commanded(_monitoring(FRI_1_15)).SerializeToString()


def _strip_commanded(message):
    message.monitorData.ClearField("commandedJointPosition")
    return message


def test_each_version_skips_the_others_extra_fields():
    message_2 = _monitoring(FRI_2_7)
    message_2.monitorData.externalForce.element.extend([1.0] * 6)
    # the 2.7 message bytes without their frame, read as 1.15: unknown field kept, not fatal
    decoded = decode_monitoring(FRI_1_15, bytes(unframe(encode_monitoring(message_2))))
    assert list(decoded.monitorData.measuredJointPosition.value) == Q
    decoded = decode_monitoring(FRI_2_7, _datagram(FRI_2_7, encode_monitoring(_monitoring(FRI_1_15))))
    assert list(decoded.monitorData.measuredJointPosition.value) == Q


# --- 2.7 framing ---

def _framed_monitoring() -> bytes:
    message = _monitoring(FRI_2_7, "COMMANDING_ACTIVE")
    return encode_monitoring(message)


def test_2_7_datagram_is_length_message_crc():
    data = _framed_monitoring()
    body = _monitoring(FRI_2_7, "COMMANDING_ACTIVE").SerializeToString()
    assert data[:4] == struct.pack("<I", len(body)) and data[4:-4] == body
    assert data[-4:] == struct.pack("<I", crc32_bitwise(body))
    assert decode_monitoring(FRI_2_7, data) == _monitoring(FRI_2_7, "COMMANDING_ACTIVE")


@pytest.mark.parametrize("bit", [0, 9, 100, 8 * 40 + 3])
def test_2_7_a_flipped_bit_is_rejected(bit):
    data = bytearray(_framed_monitoring())
    position = 4 + bit // 8  # inside the message bytes
    data[position] ^= 1 << (bit % 8)
    with pytest.raises(FramingError, match="CRC"):
        decode_monitoring(FRI_2_7, bytes(data))


def test_2_7_a_flipped_crc_bit_or_a_wrong_length_is_rejected():
    data = bytearray(_framed_monitoring())
    data[-1] ^= 0x80
    with pytest.raises(FramingError, match="CRC"):
        decode_monitoring(FRI_2_7, bytes(data))
    good = _framed_monitoring()
    for bad, words in ((struct.pack("<I", len(good) - 7) + good[4:], "length field"),  # one too many
                       (good[:-1], "length field"),  # truncated
                       (good + b"\x00", "length field"),  # trailing byte
                       (good[:5], "shorter than"),
                       (_monitoring(FRI_2_7).SerializeToString(), "length field")):  # unframed
        with pytest.raises(FramingError, match=words):
            decode_monitoring(FRI_2_7, bad)


def test_1_15_datagrams_are_bare_and_a_framed_one_is_not_accepted():
    message = _monitoring(FRI_1_15)
    assert encode_monitoring(message) == message.SerializeToString()
    with pytest.raises(InputError):
        decode_monitoring(FRI_1_15, _datagram(FRI_2_7, message.SerializeToString()))


def test_the_client_counts_a_corrupted_2_7_datagram_and_does_not_answer_it():
    from energy_aware_controller.fri.client.client_config import FriClientConfig
    from energy_aware_controller.fri.client.fri_client import FriClient
    client = FriClient(FriClientConfig(torque_limit_nm=(100.0,) * 7, fri_version="2.7", remove_gravity=False,
                                       bind_host="127.0.0.1", bind_port=0))
    client.open()
    try:
        bad = bytearray(encode_monitoring(_monitoring(FRI_2_7, "MONITORING_READY", seq=5)))
        bad[len(bad) // 2] ^= 0x04
        assert client.handle_datagram(bytes(bad), ("127.0.0.1", 9)) is None
        counters = client.status.counters
        assert counters.bad_datagrams == 1 and counters.framing_errors == 1 and counters.received == 0
        assert "CRC" in client.status.last_error
        good = encode_monitoring(_monitoring(FRI_2_7, "MONITORING_READY", seq=6))
        reply = client.handle_datagram(good, ("127.0.0.1", 9))  # answered (to a closed port: no matter)
        assert decode_command(FRI_2_7, reply).header.reflectedSequenceCounter == 6
    finally:
        client.stop()


def test_enum_numbers_match_fri_md():
    enums = FRI_1_15.enums
    assert dict(enums["FRISessionState"]) == {"IDLE": 0, "MONITORING_WAIT": 1, "MONITORING_READY": 2,
                                              "COMMANDING_WAIT": 3, "COMMANDING_ACTIVE": 4}
    assert dict(enums["FRIConnectionQuality"]) == {"POOR": 0, "FAIR": 1, "GOOD": 2, "EXCELLENT": 3}
    assert enums["SafetyState"]["SAFETY_STOP_LEVEL_2"] == 3
    assert enums["ControlMode"]["JOINT_IMPEDANCE_CONTROLMODE"] == 2
    assert enums["ClientCommandMode"]["TORQUE"] == 3


def test_schema_for_aliases_and_rejects_unknown():
    assert schema_for("1.14") is FRI_1_15 and schema_for("1.16") is FRI_1_15 and schema_for("3.0") is FRI_2_7
    with pytest.raises(ConfigError, match="'2.5'"):
        schema_for("2.5")


def test_sequence_counter_wraps_as_uint32():
    assert next_counter(0) == 1 and next_counter(2**32 - 1) == 0


# --- command per session state (docs/fri_protocol.md §6) ---

def test_idle_sends_nothing():
    assert build_command(FRI_1_15, _monitoring(FRI_1_15, "IDLE"), 0, None) is None


@pytest.mark.parametrize("state", ["MONITORING_WAIT", "MONITORING_READY"])
def test_monitoring_states(state):
    command = build_command(FRI_1_15, _monitoring(FRI_1_15, state, seq=9), 4, None)
    assert command.header.sequenceCounter == 4 and command.header.reflectedSequenceCounter == 9
    assert list(command.commandData.jointPosition.value) == [2 * v for v in Q]  # robot's commanded q
    assert not command.commandData.HasField("jointTorque")
    header_only = build_command(FRI_2_7, _monitoring(FRI_2_7, state, seq=9), 4, None)
    assert not header_only.HasField("commandData")


@BOTH
def test_commanding_wait_sends_ipo_and_a_torque_field(schema):
    command = build_command(schema, _monitoring(schema, "COMMANDING_WAIT"), 1, [5.0] * 7)
    assert list(command.commandData.jointPosition.value) == [3 * v for v in Q]
    assert list(command.commandData.jointTorque.value) == [0.0] * 7  # present, values ignored


@BOTH
def test_commanding_active_sends_positions_and_torques(schema):
    torque = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    monitoring = _monitoring(schema, "COMMANDING_ACTIVE")
    command = build_command(schema, monitoring, 1, torque)
    assert list(command.commandData.jointPosition.value) == Q
    assert list(command.commandData.jointTorque.value) == torque
    command = build_command(schema, monitoring, 1, torque, position_source="ipo")
    assert list(command.commandData.jointPosition.value) == [3 * v for v in Q]
    with pytest.raises(InputError, match="finite"):
        build_command(schema, monitoring, 1, [math.nan] * 7)


# --- torque guard ---

def _guard():
    return TorqueGuard(TorqueGuardConfig(limit_nm=(176, 176, 110, 110, 110, 40, 40), max_rate_nm_per_s=1000.0))


@pytest.mark.parametrize("bad, words", [([0.0] * 6, "6 values"), ([0.0] * 6 + [math.nan], "nan"),
                                         ([math.inf] + [0.0] * 6, "index 0"), ("seven", "not numeric")])
def test_guard_rejects_naming_the_value(bad, words):
    guard = _guard()
    with pytest.raises(InputError, match=words):
        guard.validate(bad)
    assert guard.counters.rejected == 1


def test_guard_clips_and_rate_limits():
    guard = _guard()
    clipped = guard.validate([500.0, 0, 0, 0, 0, -50.0, 0])
    assert clipped[0] == 176.0 and clipped[5] == -40.0 and guard.counters.clipped == 1
    first = guard.step(clipped, dt_s=0.001)  # at most 1 N m per ms
    assert first[0] == pytest.approx(1.0) and first[5] == pytest.approx(-1.0)
    for _ in range(200):
        out = guard.step(clipped, dt_s=0.001)
    np.testing.assert_allclose(out, clipped)
    guard.reset()
    np.testing.assert_array_equal(guard.output_nm, np.zeros(7))


def test_guard_step_is_clip_then_rate_limit_with_or_without_prepare():
    rng = np.random.default_rng(3)
    limit = np.array([176, 176, 110, 110, 110, 40, 40], dtype=float)
    for prepared in (False, True):
        guard, reference, limited = _guard(), np.zeros(7), 0
        for k in range(300):
            dt_s = (0.001, 0.002)[k // 100 % 2]  # the period may change
            target = rng.normal(0.0, 80.0, 7)
            if prepared:
                guard.prepare(dt_s)
            out = guard.step(target, dt_s)
            step = np.clip(np.clip(target, -limit, limit) - reference, -1000.0 * dt_s, 1000.0 * dt_s)
            limited += bool(np.any(reference + step != np.clip(target, -limit, limit)))
            reference = reference + step
            np.testing.assert_allclose(out, reference, rtol=0, atol=1e-9)
        guard.prepare(0.001)  # counts the last step
        assert guard.counters.rate_limited == limited > 0


def test_guard_never_outputs_nan():
    guard = _guard()
    guard.step(np.full(7, 30.0), 0.001)
    out = guard.step([math.nan, math.inf] + [0.0] * 5, 0.001)
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(out, np.zeros(7))  # a non-finite target aims at zero


# --- velocity filter ---

def test_velocity_filter_tracks_a_ramp_and_restarts_on_gaps():
    velocity = np.array([0.5, -1.0, 0.0, 2.0, 0.1, 0.0, -0.3])
    fil = VelocityFilter(7, cutoff_hz=50.0)
    out = fil.update(np.zeros(7), 0.0)
    np.testing.assert_array_equal(out, np.zeros(7))
    for k in range(1, 200):
        out = fil.update(velocity * k * 0.001, k * 0.001)
    np.testing.assert_allclose(out, velocity, atol=1e-9)
    np.testing.assert_array_equal(fil.update(np.ones(7), 10.0), np.zeros(7))  # 9.8 s gap: restart


# --- gravity configuration rule ---

@pytest.mark.parametrize("remove, compensate, words", [(True, True, ""), (False, False, ""),
                                                        (True, False, "not at all"), (False, True, "twice")])
def test_gravity_configuration_rule(remove, compensate, words):
    from energy_aware_controller.fri.gravity import gravity_configuration_error
    error = gravity_configuration_error(remove, compensate)
    assert (words in error and error) if words else error == ""
