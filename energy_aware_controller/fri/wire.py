"""Encode and decode FRI datagrams with the checks protobuf does not do by itself.

* Python protobuf raises on *serialising* a message with a missing required field
  but not on *parsing* one: every decode checks ``IsInitialized()``.
* The message identifier is checked both ways (FRI.md: a client must reject a
  monitoring message with any other identifier).
* Every ``JointValues`` present must hold exactly 7 values (fewer corrupt KUKA's
  decoder).
* One datagram is at most 1500 bytes.

All failures raise :class:`~energy_aware_controller.core.errors.InputError` naming
the offending value; callers in the loop count and log them.
"""
from __future__ import annotations

from google.protobuf.message import DecodeError, EncodeError, Message

from ..core.errors import InputError
from .schema import FriSchema

MONITORING_MESSAGE_ID = 0x245142  # 2380098, robot -> client
COMMAND_MESSAGE_ID = 0x34001  # 212993, client -> robot
MAX_DATAGRAM_BYTES = 1500
NUMBER_OF_JOINTS = 7
_UINT32 = 1 << 32


def next_counter(counter: int) -> int:
    """The next sequence counter (uint32 on the wire, wraps around)."""
    return (counter + 1) % _UINT32


def _joint_value_paths(descriptor) -> tuple:
    """Fields of ``descriptor`` whose subtree holds JointValues: (field, is_joint_values, children)."""
    cached = _PATHS.get(descriptor.full_name)
    if cached is not None:
        return cached
    _PATHS[descriptor.full_name] = ()  # guards recursive types while building
    paths = []
    for field in descriptor.fields:
        if field.message_type is None:
            continue
        if field.message_type.name == "JointValues":
            paths.append((field, True, ()))
        else:
            children = _joint_value_paths(field.message_type)
            if children:
                paths.append((field, False, children))
    _PATHS[descriptor.full_name] = tuple(paths)
    return _PATHS[descriptor.full_name]


_PATHS: dict[str, tuple] = {}


def check_joint_values(message: Message) -> None:
    """Every ``JointValues`` present in ``message`` (recursively) has exactly 7 values.

    Raises:
        InputError: naming the field and the count found.
    """
    _check(message, _joint_value_paths(message.DESCRIPTOR), "")


def _check(message: Message, paths: tuple, prefix: str) -> None:
    for field, is_joint_values, children in paths:
        if field.is_repeated:
            items = [(f"{prefix}{field.name}[{i}]", item) for i, item in enumerate(getattr(message, field.name))]
        elif message.HasField(field.name):
            items = [(prefix + field.name, getattr(message, field.name))]
        else:
            continue
        for name, item in items:
            if not is_joint_values:
                _check(item, children, name + ".")
            elif len(item.value) != NUMBER_OF_JOINTS:
                raise InputError(f"{name} has {len(item.value)} joint values, "
                                 f"FRI needs exactly {NUMBER_OF_JOINTS}")


def _parse(message: Message, data: bytes, expected_id: int, what: str) -> Message:
    if len(data) > MAX_DATAGRAM_BYTES:
        raise InputError(f"{what} of {len(data)} bytes exceeds the FRI maximum of {MAX_DATAGRAM_BYTES}")
    try:
        message.ParseFromString(data)
    except DecodeError as exc:
        raise InputError(f"undecodable {what} ({len(data)} bytes, starts {bytes(data[:8]).hex()}): {exc}") from None
    if not message.IsInitialized():
        raise InputError(f"{what} lacks required fields {message.FindInitializationErrors()}")
    identifier = message.header.messageIdentifier
    if identifier != expected_id:
        raise InputError(f"{what} has message identifier {identifier:#x}, expected {expected_id:#x}")
    return message


def _decode(schema_class: type, data: bytes, expected_id: int, what: str) -> Message:
    message = _parse(schema_class(), data, expected_id, what)
    check_joint_values(message)
    return message


def _encode(message: Message, expected_id: int, what: str) -> bytes:
    identifier = message.header.messageIdentifier
    if identifier != expected_id:
        raise InputError(f"{what} has message identifier {identifier:#x}, expected {expected_id:#x}")
    if not message.IsInitialized():
        raise InputError(f"{what} lacks required fields {message.FindInitializationErrors()}")
    check_joint_values(message)
    try:
        data = message.SerializeToString()
    except EncodeError as exc:  # pragma: no cover - IsInitialized() catches this first
        raise InputError(f"cannot encode {what}: {exc}") from None
    if len(data) > MAX_DATAGRAM_BYTES:
        raise InputError(f"{what} of {len(data)} bytes exceeds the FRI maximum of {MAX_DATAGRAM_BYTES}")
    return data


def decode_monitoring(schema: FriSchema, data: bytes) -> Message:
    """Parse a robot -> client datagram. Raises InputError (see module docstring)."""
    return _decode(schema.monitoring_message, data, MONITORING_MESSAGE_ID, "monitoring message")


def parse_monitoring(schema: FriSchema, data: bytes, into: Message | None = None) -> Message:
    """Like :func:`decode_monitoring` but without the 7-value check (call
    :func:`check_joint_values` later); parses into ``into`` when given (reused object).
    Raises InputError."""
    message = schema.monitoring_message() if into is None else into
    return _parse(message, data, MONITORING_MESSAGE_ID, "monitoring message")


def decode_command(schema: FriSchema, data: bytes) -> Message:
    """Parse a client -> robot datagram (used by the robot emulator). Raises InputError."""
    return _decode(schema.command_message, data, COMMAND_MESSAGE_ID, "command message")


def encode_command(message: Message) -> bytes:
    """Serialise a client -> robot message after the checks. Raises InputError."""
    return _encode(message, COMMAND_MESSAGE_ID, "command message")


def encode_monitoring(message: Message) -> bytes:
    """Serialise a robot -> client message after the checks. Raises InputError."""
    return _encode(message, MONITORING_MESSAGE_ID, "monitoring message")
