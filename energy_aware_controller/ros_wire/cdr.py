"""CDR (XCDR1) and ``.msg`` definitions: the one place that knows how ROS 2 messages are laid out.

Encoding: plain CDR as rmw_fastrtps, rmw_cyclonedds and rmw_zenoh write it: a 4-byte
encapsulation header (``00 01`` = little endian, ``00 00`` = big endian), then the fields
in order, each aligned to its size counted from the end of that header (:func:`align`);
a sequence or string is a uint32 count followed by its elements (strings with a
terminating NUL).

Here:

* :func:`message_definition`: the complete ``ros2msg`` definition of a type, as ros2 bag
  and Foxglove store it in MCAP schemas: the type's own ``.msg`` file, then for every
  type it depends on (recursively, each once) a line of 80 ``=``, a line
  ``MSG: pkg/Name`` and that type's ``.msg`` text (rosbag2
  ``docs/message_definition_encoding.md``). The ``.msg`` files are the installed ones,
  found through the ament index (``share/<pkg>/msg/<Name>.msg``). rosbags'
  ``Typestore.generate_msgdef`` is not used: it rebuilds the text from its parsed
  fields (comments, the files' own text, are dropped) and knows only the types of its
  store, while the recorder records any installed type.
* :func:`parse_fields`: the fields of a ``.msg`` text (the one parser: the definitions'
  dependencies and :class:`CdrLayout` both read fields through it).
* :class:`CdrLayout`: walks serialized messages of one type along their definition, to
  cut the slack bytes rclpy leaves after the last field (below).

Slack bytes: rclpy sizes its serialization buffer with Fast-CDR's size estimate, which
counts the alignment padding before the elements of every sequence even when the
sequence is empty, while the serializer writes no padding for an empty sequence. A
message with an empty ``float64[]`` (``std_msgs/Float64MultiArray`` without data,
``sensor_msgs/JointState`` without velocities or efforts) therefore comes with 4 or more
bytes of uninitialised memory after its last field. rclpy and ``mcap_ros2`` ignore them,
but ``rosbags`` rejects a message with more than 3 bytes after its last field ("CDR
message size mismatch"). The recorder cuts them: :meth:`CdrLayout.trim` walks the
message and drops what lies after the last field (rounded up to 4 bytes). Nothing of
the message is removed; types without sequences of 8-byte values are never walked.

The nodes' per-tick messages are written and read by hand on these rules
(:mod:`.per_tick_messages`).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from energy_aware_controller.errors import ConfigError

CDR_LE = b"\x00\x01\x00\x00"
"""The encapsulation header of a little-endian CDR message (options zero)."""

ENCAPSULATION_BYTES = 4
"""Length of the encapsulation header; alignment counts from its end."""

DELIMITER = "=" * 80
"""The line between the sections of a ``ros2msg`` definition."""

PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})

_SIZES = {"bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
          "int32": 4, "uint32": 4, "float32": 4, "int64": 8, "uint64": 8, "float64": 8}


def align(position: int, size: int) -> int:
    """The first offset at or after ``position`` (bytes from the start of the message,
    header included) aligned to ``size``, counted from the end of the encapsulation header."""
    return position + (-(position - ENCAPSULATION_BYTES)) % size


# -- .msg definitions

@dataclass(frozen=True)
class Field:
    """One field of a ``.msg`` definition."""

    base: str            # primitive name or pkg/Name
    array: int | None    # None scalar, -1 sequence (bounded or not), n fixed size


def parse_field(line: str, package: str) -> Field | None:
    """The field declared on one ``.msg`` line, or None for a blank line, a comment or a
    constant (``TYPE NAME=value``). Types without a package are ``package``'s; array
    (``[]``, ``[3]``, ``[<=3]``) and string bound (``<=10``) suffixes are taken off."""
    text = line.split("#", 1)[0].strip()
    parts = text.split(None, 1)
    if len(parts) < 2 or "=" in parts[1].split()[0]:
        return None
    token = parts[0]
    array: int | None = None
    if "[" in token:
        token, bracket = token.split("[", 1)
        size = bracket.rstrip("]")
        array = int(size) if size.isdigit() else -1
    token = token.split("<=", 1)[0]  # bounded string
    if token not in PRIMITIVE_TYPES and "/" not in token:
        token = f"{package}/{token}"
    return Field(token, array)


def parse_fields(msg_text: str, package: str) -> list[Field]:
    """The fields of a ``.msg`` text (one type's section), in order."""
    return [f for f in (parse_field(line, package) for line in msg_text.splitlines()) if f is not None]


def split_type_name(type_name: str) -> tuple[str, str]:
    """``"sensor_msgs/msg/JointState"`` or ``"sensor_msgs/JointState"`` → ``("sensor_msgs", "JointState")``.

    Raises:
        ConfigError: the name is neither form, or is not a message (``/srv/``, ``/action/``).
    """
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ConfigError(f"not a ROS 2 message type name: {type_name!r} (expected pkg/msg/Name)")


def msg_file(package: str, name: str) -> Path:
    """The installed ``.msg`` file of ``package/name``.

    Raises:
        ConfigError: the package is not in the ament index or has no such message.
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        share = Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise ConfigError(f"message package {package!r} is not installed (ament index)") from None
    path = share / "msg" / f"{name}.msg"
    if not path.is_file():
        raise ConfigError(f"no message definition for {package}/{name}: {path} does not exist")
    return path


def field_types(msg_text: str, package: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text as ``pkg/Name``, in order of first use."""
    found: list[str] = []
    for field in parse_fields(msg_text, package):
        if field.base not in PRIMITIVE_TYPES and field.base not in found:
            found.append(field.base)
    return found


def message_definition(type_name: str) -> str:
    """The complete ``ros2msg`` definition text of ``type_name`` (e.g. ``sensor_msgs/msg/JointState``).

    Raises:
        ConfigError: the type or one of its dependencies has no installed ``.msg`` file.
    """
    package, name = split_type_name(type_name)
    root_text = msg_file(package, name).read_text()
    sections = [root_text]
    seen = {f"{package}/{name}"}

    def append_dependencies(text: str, context_package: str) -> None:
        for dependency in field_types(text, context_package):
            if dependency in seen:
                continue
            seen.add(dependency)
            dep_package, dep_name = split_type_name(dependency)
            dep_text = msg_file(dep_package, dep_name).read_text()
            sections.append(f"{DELIMITER}\nMSG: {dependency}\n{dep_text}")
            append_dependencies(dep_text, dep_package)

    append_dependencies(root_text, package)
    return "\n".join(sections)


def parse_definitions(type_name: str, full_text: str) -> dict[str, list[Field]]:
    """Fields of the root type and of every ``MSG:`` section of a ros2msg definition."""
    package, _, name = type_name.partition("/msg/")
    sections = full_text.split(DELIMITER + "\n")
    definitions: dict[str, list[Field]] = {}
    for index, section in enumerate(sections):
        if index == 0:
            key, body = f"{package}/{name}", section
        else:
            header, _, body = section.partition("\n")
            key = header.removeprefix("MSG: ").strip()
        definitions[key] = parse_fields(body, key.split("/", 1)[0])
    return definitions


# -- walking serialized messages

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
        if not self.may_have_slack or len(raw) < ENCAPSULATION_BYTES:
            return raw
        try:
            end = self._walk(self._root, raw, ENCAPSULATION_BYTES, "<" if raw[1] == 1 else ">")
        except (struct.error, KeyError, IndexError):
            return raw
        end = align(end, 4)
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
                pos = align(pos, 4)
                count = struct.unpack_from(endian + "I", raw, pos)[0]
                pos += 4
            if field.base in _SIZES:
                if count:
                    size = _SIZES[field.base]
                    pos = align(pos, size) + size * count
            elif field.base in ("string", "wstring"):
                width = 1 if field.base == "string" else 4
                for _ in range(count):
                    pos = align(pos, 4)
                    length = struct.unpack_from(endian + "I", raw, pos)[0]
                    pos += 4 + width * length
            else:
                for _ in range(count):
                    pos = self._walk(field.base, raw, pos, endian)
            if pos > len(raw):
                raise IndexError("message shorter than its definition")
        return pos
