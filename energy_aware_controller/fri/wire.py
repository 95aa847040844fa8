"""Encode and decode FRI datagrams with the checks protobuf does not do by itself.

* Python protobuf raises on *serialising* a message with a missing required field
  but not on *parsing* one: every decode checks ``IsInitialized()``.
* The message identifier is checked both ways (docs/fri_protocol.md §2: a client must reject a
  monitoring message with any other identifier).
* Every ``JointValues`` present must hold exactly 7 values (fewer corrupt KUKA's
  decoder).
* One datagram is at most 1500 bytes.
* FRI 2.7 frames every datagram (both directions) as ``length | message | crc``:
  ``length`` = byte count of the encoded message, little-endian fixed32;
  ``crc`` = CRC-32 of the encoded message bytes (reflected polynomial 0xEDB88320,
  initial value and final XOR 0xFFFFFFFF, i.e. ``zlib.crc32``), little-endian
  fixed32. A 2.7 datagram whose length field does not match its size, or whose CRC
  does not match its message bytes, is rejected (:class:`FramingError`). FRI 1.x
  datagrams are the bare message.

All failures raise :class:`~energy_aware_controller.errors.InputError` naming
the offending value; callers in the loop count and log them.
"""
from __future__ import annotations

import struct
import zlib

from google.protobuf.message import DecodeError, EncodeError, Message

from ..errors import InputError
from .schema import SCHEMAS_BY_PACKAGE, FriSchema

MONITORING_MESSAGE_ID = 0x245142  # 2380098, robot -> client
COMMAND_MESSAGE_ID = 0x34001  # 212993, client -> robot
MAX_DATAGRAM_BYTES = 1500
NUMBER_OF_JOINTS = 7
_UINT32 = 1 << 32
FRAME_LENGTH_BYTES = 4  # 2.7: little-endian fixed32 message length before the message
FRAME_CRC_BYTES = 4  # 2.7: little-endian fixed32 CRC-32 of the message after it
FRAME_OVERHEAD_BYTES = FRAME_LENGTH_BYTES + FRAME_CRC_BYTES
_FIXED32 = struct.Struct("<I")


class FramingError(InputError):
    """A 2.7 datagram whose length field or CRC is wrong (a subclass: callers count it apart)."""


def is_framed(schema: FriSchema) -> bool:
    """Whether datagrams of ``schema``'s version carry the 2.7 ``length | message | crc`` frame."""
    return not schema.is_v1


def frame(message_bytes: bytes) -> bytes:
    """``length | message | crc`` around an encoded message (FRI 2.7 datagram framing)."""
    return b"".join((_FIXED32.pack(len(message_bytes)), message_bytes,
                     _FIXED32.pack(zlib.crc32(message_bytes) & 0xFFFFFFFF)))


def unframe(data: bytes, what: str = "datagram") -> memoryview:
    """The message bytes of a 2.7 datagram, after checking its length field and CRC.

    Raises:
        FramingError: shorter than the frame, a length field that disagrees with the
            datagram's size, or a CRC that does not match the message bytes.
    """
    size = len(data)
    if size < FRAME_OVERHEAD_BYTES:
        raise FramingError(f"FRI 2.7 {what} of {size} bytes is shorter than its "
                           f"{FRAME_OVERHEAD_BYTES}-byte length + CRC frame")
    (length,) = _FIXED32.unpack_from(data, 0)
    if length != size - FRAME_OVERHEAD_BYTES:
        raise FramingError(f"FRI 2.7 {what} of {size} bytes has length field {length}, "
                           f"expected {size - FRAME_OVERHEAD_BYTES} (datagram size minus the 8-byte frame)")
    view = memoryview(data)[FRAME_LENGTH_BYTES:FRAME_LENGTH_BYTES + length]
    (crc,) = _FIXED32.unpack_from(data, FRAME_LENGTH_BYTES + length)
    computed = zlib.crc32(view) & 0xFFFFFFFF
    if crc != computed:
        raise FramingError(f"FRI 2.7 {what} of {size} bytes has CRC {crc:#010x}, "
                           f"its message bytes give {computed:#010x}")
    return view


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


def _parse(message: Message, data: bytes, expected_id: int, what: str, framed: bool) -> Message:
    if len(data) > MAX_DATAGRAM_BYTES:
        raise InputError(f"{what} of {len(data)} bytes exceeds the FRI maximum of {MAX_DATAGRAM_BYTES}")
    if framed:
        data = unframe(data, what)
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


def _decode(schema: FriSchema, schema_class: type, data: bytes, expected_id: int, what: str) -> Message:
    message = _parse(schema_class(), data, expected_id, what, is_framed(schema))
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
    if _message_is_framed(message):
        data = frame(data)
    if len(data) > MAX_DATAGRAM_BYTES:
        raise InputError(f"{what} of {len(data)} bytes exceeds the FRI maximum of {MAX_DATAGRAM_BYTES}")
    return data


def _message_is_framed(message: Message) -> bool:
    """Whether ``message`` belongs to a framed (2.x) schema: its descriptor names the package."""
    package = message.DESCRIPTOR.file.package
    schema = SCHEMAS_BY_PACKAGE.get(package)
    if schema is None:
        raise InputError(f"message of package {package!r} is not an FRI schema message")
    return is_framed(schema)


def encode_payload(schema: FriSchema, message_bytes: bytes) -> bytes:
    """The datagram carrying already encoded ``message_bytes`` (framed for 2.7): for the
    preallocated fast paths that serialise without the checks of :func:`encode_command`."""
    return frame(message_bytes) if is_framed(schema) else message_bytes


def decode_monitoring(schema: FriSchema, data: bytes) -> Message:
    """Parse a robot -> client datagram. Raises InputError (see module docstring)."""
    return _decode(schema, schema.monitoring_message, data, MONITORING_MESSAGE_ID, "monitoring message")


def parse_monitoring(schema: FriSchema, data: bytes, into: Message | None = None) -> Message:
    """Like :func:`decode_monitoring` but without the 7-value check (call
    :func:`check_joint_values` later); parses into ``into`` when given (reused object).
    Raises InputError."""
    message = schema.monitoring_message() if into is None else into
    return _parse(message, data, MONITORING_MESSAGE_ID, "monitoring message", is_framed(schema))


def decode_command(schema: FriSchema, data: bytes) -> Message:
    """Parse a client -> robot datagram (used by the robot emulator). Raises InputError."""
    return _decode(schema, schema.command_message, data, COMMAND_MESSAGE_ID, "command message")


def encode_command(message: Message) -> bytes:
    """Serialise a client -> robot message after the checks, framed for 2.7. Raises InputError."""
    return _encode(message, COMMAND_MESSAGE_ID, "command message")


def encode_monitoring(message: Message) -> bytes:
    """Serialise a robot -> client message after the checks, framed for 2.7. Raises InputError."""
    return _encode(message, MONITORING_MESSAGE_ID, "monitoring message")
