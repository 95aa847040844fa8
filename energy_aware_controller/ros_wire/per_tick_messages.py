"""The per-tick messages as CDR bytes: read and write them without building Python messages.

Hand-written for speed, the per-tick cost: at 1 kHz the generated Python message
classes cost more than the work they carry. Taking a ``sensor_msgs/JointState`` builds
a JointState, a Header, a Time and three arrays in Python (tens of µs per message), publishing
converts the Python message to C and serializes it. The nodes therefore subscribe their
per-tick inputs with ``raw=True`` and read the fields they need straight from the bytes,
and publish their per-tick outputs as bytes written into a preallocated buffer
(``Publisher.publish(bytes)``). What goes over the wire is the same CDR a regular
publisher sends, so every subscriber (``ros2 topic echo``, ros2_control, the recorder)
sees ordinary messages.

The encoding and its alignment are :mod:`.cdr`'s. Readers handle little-endian payloads
and return None for anything else (the caller then deserializes with rclpy). Writers
check themselves once at construction against rclpy's own deserializer and raise
:class:`ValueError` if the bytes do not read back.
"""
from __future__ import annotations

import struct

import numpy as np

from .cdr import CDR_LE, align

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")


def _read_string(raw: bytes, position: int) -> tuple[str, int]:
    (length,) = _U32.unpack_from(raw, position)
    start = position + 4
    end = start + length
    if end > len(raw):
        raise ValueError("string runs past the end of the message")
    text = raw[start:end - 1 if length else end].decode()
    return text, align(end, 4)


def _read_doubles(raw: bytes, position: int) -> tuple[np.ndarray, int]:
    (count,) = _U32.unpack_from(raw, align(position, 4))
    position = align(position, 4) + 4
    if count == 0:
        return np.empty(0), position
    position = align(position, 8)
    return np.frombuffer(raw, dtype="<f8", count=count, offset=position), position + 8 * count


class JointStateReader:
    """``sensor_msgs/JointState`` bytes → (sec, nanosec, names, position, velocity).

    ``names`` is a tuple; while the name list does not change it is the same tuple
    object every call (so a caller can cache anything derived from it by identity).
    ``position`` and ``velocity`` are read-only float64 arrays on the message bytes;
    efforts are not read.
    """

    def __init__(self):
        self._names_block = b""
        self._names: tuple[str, ...] = ()

    def read(self, raw: bytes):
        """The fields, or None when ``raw`` is not little-endian CDR.

        Raises:
            ValueError: the bytes end before the fields do (a truncated message).
        """
        if raw[:2] != CDR_LE[:2]:
            return None
        try:
            sec, nanosec = _STAMP.unpack_from(raw, 4)
            (frame_length,) = _U32.unpack_from(raw, 12)
            start = align(16 + frame_length, 4)
            block = self._names_block
            if block and raw[start:start + len(block)] == block:
                names, position = self._names, start + len(block)
            else:
                names, position = self._read_names(raw, start)
            q, position = _read_doubles(raw, position)
            dq, position = _read_doubles(raw, position)
        except struct.error as exc:
            raise ValueError(f"truncated JointState: {exc}") from exc
        return sec, nanosec, names, q, dq

    def _read_names(self, raw: bytes, start: int) -> tuple[tuple[str, ...], int]:
        (count,) = _U32.unpack_from(raw, start)
        position = start + 4
        names = []
        for _ in range(count):
            name, position = _read_string(raw, position)
            names.append(name)
        names = tuple(names)
        if names != self._names:
            self._names = names
        # the padding after each string is whatever the writer left there: only a
        # byte-identical block (e.g. from our own writer) takes the fast path next time
        self._names_block = raw[start:position]
        return self._names, position


def read_float64_array(raw: bytes) -> np.ndarray | None:
    """``std_msgs/Float64MultiArray`` bytes → ``data`` (a read-only float64 array; the
    layout is skipped), or None when ``raw`` is not little-endian CDR.

    Raises:
        ValueError: the bytes end before the fields do.
    """
    parsed = read_float64_array_with_label(raw)
    return None if parsed is None else parsed[0]


STAMP_LABEL_PREFIX = "stamp:"
"""``layout.dim[0].label`` of a Float64MultiArray that carries a time stamp,
``stamp:<sec>.<nanosec>`` (nanosec 9 digits): on ``effort_commands`` the stamp of the
joint state it answers, on ``external_joint_torques`` the sim time it takes effect."""


def stamp_label(sec: int, nanosec: int) -> str:
    return f"{STAMP_LABEL_PREFIX}{int(sec):010d}.{int(nanosec):09d}"


def stamp_from_label(label: str) -> int | None:
    """The stamp (ns) of a ``stamp:<sec>.<nanosec>`` label; None for any other label.

    Raises:
        ValueError: the label starts with ``stamp:`` but the rest is no stamp.
    """
    if not label.startswith(STAMP_LABEL_PREFIX):
        return None
    text = label[len(STAMP_LABEL_PREFIX):]
    sec, dot, nanosec = text.partition(".")
    if not (dot and sec.isdigit() and nanosec.isdigit() and len(nanosec) == 9):
        raise ValueError(f"layout label {label!r} is not 'stamp:<sec>.<9-digit nanosec>'")
    return int(sec) * 1_000_000_000 + int(nanosec)


def read_float64_array_with_label(raw: bytes) -> tuple[np.ndarray, str | None] | None:
    """``std_msgs/Float64MultiArray`` bytes → (``data``, the first dimension's label or
    None), or None when ``raw`` is not little-endian CDR.

    Raises:
        ValueError: the bytes end before the fields do.
    """
    if raw[:2] != CDR_LE[:2]:
        return None
    try:
        (dims,) = _U32.unpack_from(raw, 4)
        position = 8
        label = None
        for k in range(dims):
            text, position = _read_string(raw, position)
            if k == 0:
                label = text
            position += 8  # size, stride (uint32 each, already aligned)
        position += 4  # data_offset
        data, _ = _read_doubles(raw, position)
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f"truncated Float64MultiArray: {exc}") from exc
    return data, label


class _Buffer:
    """A little-endian CDR message under construction."""

    def __init__(self):
        self.data = bytearray(CDR_LE)

    def pad(self, size: int) -> None:
        self.data += bytes(align(len(self.data), size) - len(self.data))

    def u32(self, value: int) -> int:
        self.pad(4)
        offset = len(self.data)
        self.data += _U32.pack(value)
        return offset

    def byte(self, value: int) -> None:
        self.data.append(value)

    def stamp(self) -> int:
        offset = len(self.data)
        self.data += bytes(8)
        return offset

    def string(self, text: str) -> None:
        encoded = text.encode() + b"\x00"
        self.u32(len(encoded))
        self.data += encoded

    def doubles(self, count: int) -> int:
        """A sequence of ``count`` zeros; returns the offset of the first."""
        self.u32(count)
        if count:
            self.pad(8)
        offset = len(self.data)
        self.data += bytes(8 * count)
        return offset

    def fixed_doubles(self, count: int) -> int:
        """``count`` float64 fields (zeros); returns the offset of the first."""
        self.pad(8)
        offset = len(self.data)
        self.data += bytes(8 * count)
        return offset


def _view(buffer: bytearray, offset: int, count: int) -> np.ndarray:
    return np.frombuffer(buffer, dtype="<f8", count=count, offset=offset)


def _check(raw: bytes, message_type, expected) -> None:
    from rclpy.serialization import deserialize_message

    got = deserialize_message(raw, message_type)
    if got != expected:
        raise ValueError(f"serialized {message_type.__name__} does not read back: {got} != {expected}")


class Float64ArrayWriter:
    """``std_msgs/Float64MultiArray`` of ``size`` values, the layout fixed at construction:
    no dimension (``label`` None, like ros2_control's forward controllers expect) or one
    dimension named ``label`` with size = stride = ``size``.
    """

    def __init__(self, size: int, label: str | None = None):
        from std_msgs.msg import Float64MultiArray, MultiArrayDimension

        buffer = _Buffer()
        buffer.u32(0 if label is None else 1)
        if label is not None:
            buffer.string(label)
            buffer.u32(size)
            buffer.u32(size)
        buffer.u32(0)  # data_offset
        offset = buffer.doubles(size)
        self._buffer = buffer.data
        self._data = _view(self._buffer, offset, size)
        self.size = size
        reference = Float64MultiArray(data=[float(i) + 0.5 for i in range(size)])
        if label is not None:
            reference.layout.dim = [MultiArrayDimension(label=label, size=size, stride=size)]
        _check(self.serialize(reference.data), Float64MultiArray, reference)

    def serialize(self, values) -> bytes:
        """The message with ``data`` = ``values`` (exactly ``size`` numbers)."""
        self._data[:] = values
        return bytes(self._buffer)


class LabelledStampedFloat64ArrayWriter:
    """A Float64MultiArray of ``size`` named values and the tick's stamp: ``layout.dim[0]``
    names the values (``label``, size = stride = ``size``), ``layout.dim[1]`` is
    ``stamp:<sec>.<nanosec>`` (size = stride = 1: the data are ``size`` × 1), written in
    place for every message, so a recording can place each message on the state clock."""

    def __init__(self, size: int, label: str):
        from std_msgs.msg import Float64MultiArray, MultiArrayDimension

        buffer = _Buffer()
        buffer.u32(2)
        buffer.string(label)
        buffer.u32(size)
        buffer.u32(size)
        buffer.string(stamp_label(0, 0))
        buffer.u32(1)
        buffer.u32(1)
        buffer.u32(0)  # data_offset
        offset = buffer.doubles(size)
        self._buffer = buffer.data
        self._data = _view(self._buffer, offset, size)
        self._label_at = bytes(self._buffer).index(stamp_label(0, 0).encode()) + len(STAMP_LABEL_PREFIX)
        self.size = size
        reference = Float64MultiArray(data=[float(i) + 0.5 for i in range(size)])
        reference.layout.dim = [MultiArrayDimension(label=label, size=size, stride=size),
                                MultiArrayDimension(label=stamp_label(12, 345), size=1, stride=1)]
        _check(self.serialize(reference.data, 12, 345), Float64MultiArray, reference)

    def serialize(self, values, sec: int, nanosec: int) -> bytes:
        self._buffer[self._label_at:self._label_at + 20] = f"{int(sec):010d}.{int(nanosec):09d}".encode()
        self._data[:] = values
        return bytes(self._buffer)


class StampedFloat64ArrayWriter(Float64ArrayWriter):
    """A Float64MultiArray whose one dimension is labelled ``stamp:<sec>.<nanosec>``
    (:data:`STAMP_LABEL_PREFIX`), the stamp written in place for every message."""

    def __init__(self, size: int):
        super().__init__(size, stamp_label(0, 0))
        self._label_at = bytes(self._buffer).index(stamp_label(0, 0).encode()) + len(STAMP_LABEL_PREFIX)

    def serialize_stamped(self, values, sec: int, nanosec: int) -> bytes:
        self._buffer[self._label_at:self._label_at + 20] = f"{int(sec):010d}.{int(nanosec):09d}".encode()
        return self.serialize(values)


class JointStateWriter:
    """``sensor_msgs/JointState`` with fixed names (and frame_id): stamp, position,
    velocity and effort written per message."""

    def __init__(self, names, frame_id: str = ""):
        from builtin_interfaces.msg import Time
        from sensor_msgs.msg import JointState

        names = [str(n) for n in names]
        n = len(names)
        buffer = _Buffer()
        self._stamp_offset = buffer.stamp()
        buffer.string(frame_id)
        buffer.u32(n)
        for name in names:
            buffer.string(name)
        offsets = [buffer.doubles(n) for _ in range(3)]
        self._buffer = buffer.data
        self._position, self._velocity, self._effort = (_view(self._buffer, o, n) for o in offsets)
        reference = JointState(name=names, position=[i + 0.25 for i in range(n)],
                               velocity=[i + 0.5 for i in range(n)], effort=[i + 0.75 for i in range(n)])
        reference.header.frame_id = frame_id
        reference.header.stamp = Time(sec=12, nanosec=345_678_901)
        _check(self.serialize(12, 345_678_901, reference.position, reference.velocity, reference.effort),
               JointState, reference)

    def serialize(self, sec: int, nanosec: int, position, velocity, effort) -> bytes:
        _STAMP.pack_into(self._buffer, self._stamp_offset, sec, nanosec)
        self._position[:] = position
        self._velocity[:] = velocity
        self._effort[:] = effort
        return bytes(self._buffer)


class PoseStampedWriter:
    """``geometry_msgs/PoseStamped`` with a fixed frame_id: stamp, position and
    orientation (x, y, z, w) written per message."""

    def __init__(self, frame_id: str):
        from builtin_interfaces.msg import Time
        from geometry_msgs.msg import PoseStamped

        buffer = _Buffer()
        self._stamp_offset = buffer.stamp()
        buffer.string(frame_id)
        offset = buffer.fixed_doubles(7)
        self._buffer = buffer.data  # complete: views lock its size
        self._pose = _view(self._buffer, offset, 7)
        reference = PoseStamped()
        reference.header.frame_id = frame_id
        reference.header.stamp = Time(sec=3, nanosec=4)
        p, o = reference.pose.position, reference.pose.orientation
        p.x, p.y, p.z, o.x, o.y, o.z, o.w = 0.5, 1.5, 2.5, 0.1, 0.2, 0.3, 0.4
        _check(self.serialize(3, 4, (0.5, 1.5, 2.5), (0.1, 0.2, 0.3, 0.4)), PoseStamped, reference)

    def serialize(self, sec: int, nanosec: int, position, quaternion_xyzw) -> bytes:
        _STAMP.pack_into(self._buffer, self._stamp_offset, sec, nanosec)
        self._pose[:3] = position
        self._pose[3:] = quaternion_xyzw
        return bytes(self._buffer)


class ClockWriter:
    """``rosgraph_msgs/Clock``."""

    def __init__(self):
        from builtin_interfaces.msg import Time
        from rosgraph_msgs.msg import Clock

        buffer = _Buffer()
        buffer.stamp()
        self._buffer = buffer.data
        _check(self.serialize(7, 890), Clock, Clock(clock=Time(sec=7, nanosec=890)))

    def serialize(self, sec: int, nanosec: int) -> bytes:
        _STAMP.pack_into(self._buffer, 4, sec, nanosec)
        return bytes(self._buffer)


def serialize_diagnostic_array(sec: int, nanosec: int, statuses) -> bytes:
    """``diagnostic_msgs/DiagnosticArray`` (header frame_id empty) from ``statuses``, each
    ``(level, name, message, hardware_id, values)``: level an int or the message's
    one-byte constant (``DiagnosticStatus.WARN``), values ``{key: value}`` strings.
    A fraction of building the Python messages and having rclpy convert them."""
    parts = [CDR_LE, _STAMP.pack(sec, nanosec), b"\x01\x00\x00\x00\x00"]  # frame_id ""
    size = 17
    pack = _U32.pack

    def strings(texts) -> None:
        nonlocal size
        for text in texts:
            encoded = text.encode()
            pad = align(size, 4) - size
            parts.append(b"\x00" * pad + pack(len(encoded) + 1) + encoded + b"\x00")
            size += pad + 5 + len(encoded)

    def count(n: int) -> None:
        nonlocal size
        pad = align(size, 4) - size
        parts.append(b"\x00" * pad + pack(n))
        size += pad + 4

    count(len(statuses))
    for level, name, message, hardware_id, values in statuses:
        parts.append(bytes((level if isinstance(level, int) else level[0],)))
        size += 1
        strings((name, message, hardware_id))
        count(len(values))
        for key, value in values.items():
            strings((key, value))
    return b"".join(parts)
