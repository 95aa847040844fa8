"""Slack bytes at the end of CDR messages serialized by rclpy, and how to cut them.

rclpy sizes its serialization buffer with Fast-CDR's size estimate, which counts the
alignment padding before the elements of every sequence even when the sequence is empty,
while the serializer writes no padding for an empty sequence. A message with an empty
``float64[]`` (``std_msgs/Float64MultiArray`` without data, ``sensor_msgs/JointState``
without velocities or efforts) therefore comes with 4 or more bytes of uninitialised
memory after its last field. rclpy and ``mcap_ros2`` ignore them, but ``rosbags`` rejects a
message with more than 3 bytes after its last field ("CDR message size mismatch"). The
recorder cuts them: :meth:`CdrLayout.trim` walks the message along its definition and
drops what lies after the last field (rounded up to 4 bytes). Nothing of the message is
removed; types without sequences of 8-byte values are never walked.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

from energy_aware_controller.recording.message_definitions import DELIMITER, PRIMITIVE_TYPES

_SIZES = {"bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
          "int32": 4, "uint32": 4, "float32": 4, "int64": 8, "uint64": 8, "float64": 8}
_ENCAPSULATION = 4


@dataclass(frozen=True)
class _Field:
    base: str            # primitive name or pkg/Name
    array: int | None    # None scalar, -1 sequence (bounded or not), n fixed size


def _parse_field(line: str, package: str) -> _Field | None:
    text = line.split("#", 1)[0].strip()
    parts = text.split(None, 1)
    if len(parts) < 2 or "=" in parts[1].split()[0]:
        return None  # blank, comment or constant (NAME=value)
    token = parts[0]
    array: int | None = None
    if "[" in token:
        token, bracket = token.split("[", 1)
        size = bracket.rstrip("]")
        array = int(size) if size.isdigit() else -1
    token = token.split("<=", 1)[0]  # bounded string
    if token not in PRIMITIVE_TYPES and "/" not in token:
        token = f"{package}/{token}"
    return _Field(token, array)


def parse_definitions(type_name: str, full_text: str) -> dict[str, list[_Field]]:
    """Fields of the root type and of every ``MSG:`` section of a ros2msg definition."""
    package, _, name = type_name.partition("/msg/")
    sections = full_text.split(DELIMITER + "\n")
    definitions: dict[str, list[_Field]] = {}
    for index, section in enumerate(sections):
        if index == 0:
            key, body = f"{package}/{name}", section
        else:
            header, _, body = section.partition("\n")
            key = header.removeprefix("MSG: ").strip()
        key_package = key.split("/", 1)[0]
        definitions[key] = [f for f in (_parse_field(line, key_package)
                                        for line in body.splitlines()) if f is not None]
    return definitions


class CdrLayout:
    """Walks little- or big-endian CDR (XCDR1) messages of one type."""

    def __init__(self, type_name: str, full_definition: str):
        package, _, name = type_name.partition("/msg/")
        self._root = f"{package}/{name}"
        self._definitions = parse_definitions(type_name, full_definition)
        self.may_have_slack = self._has_eight_byte_sequence(self._root)

    def trim(self, raw: bytes) -> bytes:
        """``raw`` without the bytes after its last field (unchanged if there are none,
        or if the bytes do not follow the definition)."""
        if not self.may_have_slack or len(raw) < _ENCAPSULATION:
            return raw
        try:
            end = self._walk(self._root, raw, _ENCAPSULATION, "<" if raw[1] == 1 else ">")
        except (struct.error, KeyError, IndexError):
            return raw
        end += -(end - _ENCAPSULATION) % 4
        return raw[:end] if end < len(raw) else raw

    def _has_eight_byte_sequence(self, type_key: str, seen: frozenset = frozenset()) -> bool:
        for field in self._definitions.get(type_key, []):
            if field.base in _SIZES:
                if field.array == -1 and _SIZES[field.base] == 8:
                    return True
            elif field.base not in PRIMITIVE_TYPES and field.base not in seen:
                if self._has_eight_byte_sequence(field.base, seen | {type_key}):
                    return True
        return False

    def _walk(self, type_key: str, raw: bytes, pos: int, endian: str) -> int:
        for field in self._definitions[type_key]:
            count = 1 if field.array is None else field.array
            if field.array == -1:
                pos = _align(pos, 4)
                count = struct.unpack_from(endian + "I", raw, pos)[0]
                pos += 4
            if field.base in _SIZES:
                if count:
                    size = _SIZES[field.base]
                    pos = _align(pos, size) + size * count
            elif field.base in ("string", "wstring"):
                width = 1 if field.base == "string" else 4
                for _ in range(count):
                    pos = _align(pos, 4)
                    length = struct.unpack_from(endian + "I", raw, pos)[0]
                    pos += 4 + width * length
            else:
                for _ in range(count):
                    pos = self._walk(field.base, raw, pos, endian)
            if pos > len(raw):
                raise IndexError("message shorter than its definition")
        return pos


def _align(pos: int, size: int) -> int:
    """Next offset aligned to ``size``, counted from the end of the encapsulation header."""
    return pos + (-(pos - _ENCAPSULATION) % size)
