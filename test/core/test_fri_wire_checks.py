"""The checks of fri/wire.py beyond the byte layout: which JointValues fields are found
(also in a fresh process, with the descriptor walk's cache empty, and in messages of
other shapes), the 1500-byte bound on both sides of it, the texts of the errors, the
empty 2.7 frame and the fast paths' framing.

The byte-level oracles are in test_fri_wire.py; this file builds its expected frames
with the same bitwise CRC-32 (not zlib's).
"""
import struct

import pytest
from google.protobuf import descriptor_pool, message_factory

from energy_aware_controller.errors import InputError
from energy_aware_controller.fri import wire
from energy_aware_controller.fri.schema import FRI_1_15, FRI_2_7, build_file_descriptor
from energy_aware_controller.fri.wire import (COMMAND_MESSAGE_ID, MAX_DATAGRAM_BYTES, MONITORING_MESSAGE_ID,
                                              FramingError, check_joint_values, decode_command,
                                              decode_monitoring, encode_command, encode_monitoring,
                                              encode_payload, frame, parse_monitoring, unframe)
from helpers import crc32_bitwise  # the independent bit-by-bit CRC-32

pytestmark = pytest.mark.core

BOTH = pytest.mark.parametrize("schema", [FRI_1_15, FRI_2_7], ids=["1.15", "2.7"])
Q = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7]


def _framed(message_bytes: bytes) -> bytes:
    return struct.pack("<I", len(message_bytes)) + message_bytes + struct.pack("<I", crc32_bitwise(message_bytes))


def _datagram(schema, message_bytes: bytes) -> bytes:
    return message_bytes if schema.is_v1 else _framed(message_bytes)


def _command(schema):
    message = schema.command_message()
    message.header.messageIdentifier = COMMAND_MESSAGE_ID
    message.header.sequenceCounter = 1
    message.header.reflectedSequenceCounter = 7
    return message


def _monitoring(schema):
    message = schema.monitoring_message()
    message.header.messageIdentifier = MONITORING_MESSAGE_ID
    message.header.sequenceCounter = 5
    message.header.reflectedSequenceCounter = 0
    message.connectionInfo.sessionState = schema.enum_value("FRISessionState", "COMMANDING_ACTIVE")
    message.connectionInfo.quality = schema.enum_value("FRIConnectionQuality", "EXCELLENT")
    return message


@pytest.fixture
def fresh_process(monkeypatch):
    """The state of a process that has not checked a message yet: the cache of which
    fields hold JointValues (built on first use per message type) empty."""
    monkeypatch.setattr(wire, "_PATHS", {})


# --- which JointValues fields are checked --------------------------------------------------------

MONITORING_JOINT_VALUES = {
    "1.15": ["monitorData.measuredJointPosition", "monitorData.measuredTorque",
               "monitorData.commandedJointPosition", "monitorData.commandedTorque",
               "monitorData.externalTorque", "ipoData.jointPosition"],
    "2.7": ["monitorData.measuredJointPosition", "monitorData.measuredTorque", "monitorData.commandedTorque",
              "monitorData.externalTorque", "ipoData.jointPosition"],
}
COMMAND_JOINT_VALUES = ["commandData.jointPosition", "commandData.jointTorque"]


def _field(message, path):
    for name in path.split("."):
        message = getattr(message, name)
    return message


@pytest.mark.parametrize("cache", ["fresh process", "warm cache"])
@BOTH
def test_every_joint_values_field_is_checked_naming_its_path(schema, cache, request):
    """Each JointValues field the schema lists (docs/fri_protocol.md §4), alone with 6
    values while every other one is absent (the checks go on past absent fields): refused
    on decode and on encode, the error naming the field's full path."""
    if cache == "fresh process":
        request.getfixturevalue("fresh_process")
    for path in MONITORING_JOINT_VALUES[schema.version]:
        message = _monitoring(schema)
        _field(message, path).value.extend(Q[:6])
        raw = _datagram(schema, message.SerializeToString())
        with pytest.raises(InputError, match=rf"^{path} has 6 joint values, FRI needs exactly 7$"):
            decode_monitoring(schema, raw)
        with pytest.raises(InputError, match=rf"^{path} has 6 joint values"):
            encode_monitoring(message)
        with pytest.raises(InputError, match=rf"^{path} has 6 joint values"):
            check_joint_values(parse_monitoring(schema, raw))  # the client's split: parse, check later
    for path in COMMAND_JOINT_VALUES:
        message = _command(schema)
        _field(message, path).value.extend(Q[:6])
        with pytest.raises(InputError, match=rf"^{path} has 6 joint values"):
            encode_command(message)
        with pytest.raises(InputError, match=rf"^{path} has 6 joint values"):
            decode_command(schema, _datagram(schema, message.SerializeToString()))


@pytest.mark.usefixtures("fresh_process")
@BOTH
def test_seven_values_everywhere_pass_in_a_fresh_process(schema):
    message = _monitoring(schema)
    for path in MONITORING_JOINT_VALUES[schema.version]:
        _field(message, path).value.extend(Q)
    decoded = decode_monitoring(schema, encode_monitoring(message))
    assert decoded == message
    command = _command(schema)
    for path in COMMAND_JOINT_VALUES:
        _field(command, path).value.extend(Q)
    assert decode_command(schema, encode_command(command)) == command


def _other_shapes():
    """Message types FRI does not have: a JointValues after a scalar field, inside a
    repeated field, and in a recursive type (package ``test.wire``: not an FRI schema)."""
    messages = {
        "MessageHeader": [(1, "messageIdentifier", "uint32", "req")],
        "JointValues": [(1, "value", "double", "rep")],
        "Group": [(1, "id", "uint32", "opt"), (2, "values", "JointValues", "opt")],
        "Node": [(1, "child", "Node", "opt"), (2, "values", "JointValues", "opt")],
        "Outer": [(1, "header", "MessageHeader", "req"), (2, "groups", "Group", "rep"), (3, "node", "Node", "opt")],
    }
    pool = descriptor_pool.DescriptorPool()
    pool.Add(build_file_descriptor("test.wire", {}, messages))
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("test.wire.Outer"))


def test_joint_values_behind_a_scalar_in_repeated_and_recursive_types():
    outer_class = _other_shapes()
    message = outer_class()
    message.header.messageIdentifier = COMMAND_MESSAGE_ID
    for _ in range(3):
        message.groups.add(id=1).values.value.extend(Q)
    message.node.values.value.extend(Q)
    message.node.child.SetInParent()
    check_joint_values(message)  # terminates on the recursive type, all 7s pass
    message.groups[1].values.value.append(0.8)
    with pytest.raises(InputError, match=r"^groups\[1\]\.values has 8 joint values"):
        check_joint_values(message)
    del message.groups[1].values.value[-2:]
    with pytest.raises(InputError, match=r"^groups\[1\]\.values has 6 joint values"):
        check_joint_values(message)
    message.groups[1].values.value.append(0.7)
    message.node.values.value.append(0.8)
    with pytest.raises(InputError, match=r"^node\.values has 8 joint values"):
        check_joint_values(message)


def test_a_message_of_another_schema_is_not_encoded():
    message = _other_shapes()()
    message.header.messageIdentifier = COMMAND_MESSAGE_ID
    with pytest.raises(InputError, match=r"^message of package 'test\.wire' is not an FRI schema message$"):
        encode_command(message)


# --- the 1500-byte bound ---------------------------------------------------------------------------

def _padded(schema, size):
    """A valid monitoring datagram of exactly ``size`` bytes: a message with an unknown
    length-delimited field (tag 100, which the parser keeps and ignores) padding it."""
    body = _monitoring(schema).SerializeToString()
    target = size - (0 if schema.is_v1 else 8) - len(body)
    key = bytes([0xA2, 0x06])  # tag 100, wire type 2
    fill = target - len(key) - 2  # two-byte length varint
    assert fill >= 128
    padded = body + key + bytes([fill & 0x7F | 0x80, fill >> 7]) + b"\x00" * fill
    data = _datagram(schema, padded)
    assert len(data) == size
    return data


@BOTH
def test_a_datagram_of_exactly_1500_bytes_is_accepted_one_more_is_not(schema):
    assert MAX_DATAGRAM_BYTES == 1500
    decoded = decode_monitoring(schema, _padded(schema, 1500))
    assert decoded.header.sequenceCounter == 5
    with pytest.raises(InputError, match=r"^monitoring message of 1501 bytes exceeds the FRI maximum of 1500$"):
        decode_monitoring(schema, _padded(schema, 1501))
    # a message that already holds the padding (kept as an unknown field) encodes to the same bytes
    message = decode_monitoring(schema, _padded(schema, 1500))
    assert encode_monitoring(message) == _padded(schema, 1500)


@BOTH
def test_encoding_above_1500_bytes_is_refused_naming_the_size(schema):
    body_1501 = _padded(schema, 1501)
    message = schema.monitoring_message()
    message.MergeFromString(body_1501 if schema.is_v1 else bytes(body_1501[4:-4]))
    with pytest.raises(InputError, match=r"^monitoring message of 1501 bytes exceeds the FRI maximum of 1500$"):
        encode_monitoring(message)


# --- error texts name the message ------------------------------------------------------------------

@BOTH
def test_errors_name_the_message_kind(schema):
    garbage = _datagram(schema, b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff not protobuf")
    for decode, what in ((decode_monitoring, "monitoring message"), (decode_command, "command message"),
                         (parse_monitoring, "monitoring message")):
        with pytest.raises(InputError, match=rf"^undecodable {what} \(23 bytes, starts ffffffffffffffff\): "):
            decode(schema, garbage)
        with pytest.raises(InputError, match=rf"^{what} has message identifier 0x0, expected "):
            decode(schema, _datagram(schema, bytes.fromhex("0a 06 08 00 10 01 18 01")))
    wrong = _command(schema)
    wrong.header.messageIdentifier = 1
    with pytest.raises(InputError, match=r"^command message has message identifier 0x1, expected 0x34001$"):
        encode_command(wrong)
    wrong = _monitoring(schema)
    wrong.header.messageIdentifier = 1
    with pytest.raises(InputError, match=r"^monitoring message has message identifier 0x1, expected 0x245142$"):
        encode_monitoring(wrong)


def test_2_7_framing_errors_name_the_message_kind():
    bad = bytearray(encode_monitoring(_monitoring(FRI_2_7)))
    bad[6] ^= 0x01
    with pytest.raises(FramingError, match=rf"^FRI 2\.7 monitoring message of {len(bad)} bytes has CRC "):
        decode_monitoring(FRI_2_7, bytes(bad))
    with pytest.raises(FramingError, match=rf"^FRI 2\.7 monitoring message of {len(bad)} bytes has CRC "):
        parse_monitoring(FRI_2_7, bytes(bad))
    command = encode_command(_command(FRI_2_7))
    with pytest.raises(FramingError, match=r"^FRI 2\.7 command message of 5 bytes is shorter than its 8-byte"):
        decode_command(FRI_2_7, command[:5])


# --- unframe / frame / encode_payload --------------------------------------------------------------

def test_unframe_errors_give_the_expected_length():
    good = frame(b"abc")
    assert bytes(unframe(good)) == b"abc"
    with pytest.raises(FramingError, match=r"^FRI 2\.7 datagram of 12 bytes has length field 3, expected 4 "
                                           r"\(datagram size minus the 8-byte frame\)$"):
        unframe(good + b"\x00")
    with pytest.raises(FramingError, match=r"^FRI 2\.7 datagram of 7 bytes is shorter than its 8-byte "
                                           r"length \+ CRC frame$"):
        unframe(good[:7])


def test_an_empty_message_is_a_valid_8_byte_frame():
    empty = frame(b"")
    assert empty == _framed(b"") == b"\x00" * 8  # length 0, CRC-32 of nothing 0
    assert bytes(unframe(empty)) == b""
    with pytest.raises(InputError, match="lacks required fields"):  # the frame is fine, the message is not
        decode_monitoring(FRI_2_7, empty)


def test_encode_payload_frames_2_7_and_leaves_1_15_bare():
    body = _command(FRI_2_7).SerializeToString()
    assert encode_payload(FRI_2_7, body) == _framed(body)
    assert encode_payload(FRI_1_15, body) == body


@BOTH
def test_parse_monitoring_makes_a_message_or_fills_the_one_given(schema):
    message = _monitoring(schema)
    message.monitorData.measuredJointPosition.value.extend(Q)
    data = encode_monitoring(message)
    parsed = parse_monitoring(schema, data)
    assert isinstance(parsed, schema.monitoring_message) and parsed == message
    into = schema.monitoring_message()
    assert parse_monitoring(schema, data, into) is into and into == message
