"""The FRI wire schemas (FRI 1.15 and FRI 2.7) as proto2 messages, built at import time.

KUKA ships no ``.proto`` file; the tables below are the schema of
``docs/fri_protocol.md`` (§3–§5, taken from the SDK's nanopb descriptors). Each
table row is ``(tag, name, type, label)``. At import the
tables are turned into a ``FileDescriptorProto`` (the protobuf library's own
description of a ``.proto`` file), added to a private ``DescriptorPool`` per
version, and the message classes are created by ``message_factory`` — so all
encoding and decoding is done by the protobuf runtime, nothing is hand-rolled
and no generated ``_pb2`` file is committed.

Encoding conventions (docs/fri_protocol.md §4): proto2 defaults, i.e.
``JointValues.value`` and ``RobotInfo.driveState`` unpacked (one tag per
element); ``CartesianVector.element`` and ``Transformation.matrix`` packed.

Versions:

* ``"1.15"`` — FRI 1.14 / 1.15 / 1.16 (identical wire format), package
  ``eac.fri.v1_15``.
* ``"2.7"`` — FRI 2.7 (KUKA's "3.0"), package ``eac.fri.v2_7``: ``POSITION`` is
  ``JOINT_POSITION``, ``CARTESIAN_POSE = 4`` added, no
  ``commandedJointPosition`` in monitor data, ``externalForce`` (monitor tag 6)
  added, no ``endOfMessageData`` / ``Checksum`` (2.7 frames each datagram
  instead: :mod:`energy_aware_controller.fri.wire`). The schema gives neither the tags
  of 2.x's Cartesian pose / redundancy fields nor the type of
  ``externalForce``; ``externalForce`` is modelled as a ``CartesianVector``
  (a 6-vector like the wrench) and the pose fields are left out: when a robot
  sends them the parser keeps them as unknown fields and ignores them.

The nanopb bounds of KUKA's decoder (strings <= 63 bytes, <= 5 transformations, ...)
are not protobuf concepts; :mod:`energy_aware_controller.fri.wire` checks the
ones that matter on the client side (exactly 7 joint values).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from ..errors import ConfigError

# --- FRI 1.15 tables (docs/fri_protocol.md §3 and §4; FRI 1.14 / 1.15 / 1.16) ---

ENUMS_1_15: dict[str, list[tuple[str, int]]] = {
    "FRISessionState": [("IDLE", 0), ("MONITORING_WAIT", 1), ("MONITORING_READY", 2),
                        ("COMMANDING_WAIT", 3), ("COMMANDING_ACTIVE", 4)],
    "FRIConnectionQuality": [("POOR", 0), ("FAIR", 1), ("GOOD", 2), ("EXCELLENT", 3)],
    "SafetyState": [("NORMAL_OPERATION", 0), ("SAFETY_STOP_LEVEL_0", 1),
                    ("SAFETY_STOP_LEVEL_1", 2), ("SAFETY_STOP_LEVEL_2", 3)],
    "OperationMode": [("TEST_MODE_1", 0), ("TEST_MODE_2", 1), ("AUTOMATIC_MODE", 2)],
    "DriveState": [("OFF", 0), ("TRANSITIONING", 1), ("ACTIVE", 2)],
    "ControlMode": [("POSITION_CONTROLMODE", 0), ("CARTESIAN_IMPEDANCE_CONTROLMODE", 1),
                    ("JOINT_IMPEDANCE_CONTROLMODE", 2), ("NO_CONTROLMODE", 3)],
    "ClientCommandMode": [("NO_COMMAND_MODE", 0), ("POSITION", 1), ("WRENCH", 2), ("TORQUE", 3)],
    "OverlayType": [("NO_OVERLAY", 0), ("JOINT", 1), ("CARTESIAN", 2)],
    "FriIOType": [("BOOLEAN", 0), ("DIGITAL", 1), ("ANALOG", 2)],
    "FriIODirection": [("INPUT", 0), ("OUTPUT", 1)],
}

PACKED = "packed"  # a label suffix: repeated scalar written packed (docs/fri_protocol.md §4: the fixed arrays)

MESSAGES_1_15: dict[str, list[tuple[int, str, str, str]]] = {
    "MessageHeader": [
        (1, "messageIdentifier", "uint32", "req"),
        (2, "sequenceCounter", "uint32", "req"),
        (3, "reflectedSequenceCounter", "uint32", "req"),
    ],
    "JointValues": [(1, "value", "double", "rep")],
    "TimeStamp": [(1, "sec", "uint32", "req"), (2, "nanosec", "uint32", "req")],
    "CartesianVector": [(1, "element", "double", "rep " + PACKED)],
    "Checksum": [(1, "crc32", "int32", "opt")],
    "Transformation": [
        (1, "name", "string", "req"),
        (2, "matrix", "double", "rep " + PACKED),
        (3, "timestamp", "TimeStamp", "opt"),
    ],
    "FriIOValue": [
        (1, "name", "string", "req"),
        (2, "type", "FriIOType", "req"),
        (3, "direction", "FriIODirection", "req"),
        (4, "digitalValue", "uint64", "opt"),
        (5, "analogValue", "double", "opt"),
    ],
    "ConnectionInfo": [
        (1, "sessionState", "FRISessionState", "req"),
        (2, "quality", "FRIConnectionQuality", "req"),
        (3, "sendPeriod", "uint32", "opt"),
        (4, "receiveMultiplier", "uint32", "opt"),
    ],
    "RobotInfo": [
        (1, "numberOfJoints", "int32", "opt"),
        (2, "safetyState", "SafetyState", "opt"),
        (5, "driveState", "DriveState", "rep"),
        (6, "operationMode", "OperationMode", "opt"),
        (7, "controlMode", "ControlMode", "opt"),
    ],
    "MessageMonitorData": [
        (1, "measuredJointPosition", "JointValues", "opt"),
        (2, "measuredTorque", "JointValues", "opt"),
        (3, "commandedJointPosition", "JointValues", "opt"),
        (4, "commandedTorque", "JointValues", "opt"),
        (5, "externalTorque", "JointValues", "opt"),
        (8, "readIORequest", "FriIOValue", "rep"),
        (15, "timestamp", "TimeStamp", "opt"),
    ],
    "MessageIpoData": [
        (1, "jointPosition", "JointValues", "opt"),
        (10, "clientCommandMode", "ClientCommandMode", "opt"),
        (11, "overlayType", "OverlayType", "opt"),
        (12, "trackingPerformance", "double", "opt"),
    ],
    "MessageCommandData": [
        (1, "jointPosition", "JointValues", "opt"),
        (2, "cartesianWrenchFeedForward", "CartesianVector", "opt"),
        (3, "jointTorque", "JointValues", "opt"),
        (4, "commandedTransformations", "Transformation", "rep"),
        (5, "writeIORequest", "FriIOValue", "rep"),
    ],
    "MessageEndOf": [
        (1, "messageLength", "int32", "opt"),
        (2, "messageChecksum", "Checksum", "opt"),
    ],
    "FRIMonitoringMessage": [
        (1, "header", "MessageHeader", "req"),
        (2, "robotInfo", "RobotInfo", "opt"),
        (3, "monitorData", "MessageMonitorData", "opt"),
        (4, "connectionInfo", "ConnectionInfo", "opt"),
        (5, "ipoData", "MessageIpoData", "opt"),
        (6, "requestedTransformations", "Transformation", "rep"),
        (15, "endOfMessageData", "MessageEndOf", "opt"),
    ],
    "FRICommandMessage": [
        (1, "header", "MessageHeader", "req"),
        (2, "commandData", "MessageCommandData", "opt"),
        (15, "endOfMessageData", "MessageEndOf", "opt"),
    ],
}


def _tables_2_7() -> tuple[dict, dict]:
    """FRI 2.7 = FRI 1.15 with the 2.x differences (docs/fri_protocol.md §5) applied."""
    enums = copy.deepcopy(ENUMS_1_15)
    enums["ClientCommandMode"] = [("NO_COMMAND_MODE", 0), ("JOINT_POSITION", 1), ("WRENCH", 2),
                                  ("TORQUE", 3), ("CARTESIAN_POSE", 4)]
    messages = copy.deepcopy(MESSAGES_1_15)
    monitor = [row for row in messages["MessageMonitorData"] if row[1] != "commandedJointPosition"]
    monitor.append((6, "externalForce", "CartesianVector", "opt"))
    messages["MessageMonitorData"] = sorted(monitor)
    for top in ("FRIMonitoringMessage", "FRICommandMessage"):
        messages[top] = [row for row in messages[top] if row[1] != "endOfMessageData"]
    del messages["MessageEndOf"], messages["Checksum"]
    return enums, messages


_SCALARS = {
    "double": descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
    "int32": descriptor_pb2.FieldDescriptorProto.TYPE_INT32,
    "uint32": descriptor_pb2.FieldDescriptorProto.TYPE_UINT32,
    "uint64": descriptor_pb2.FieldDescriptorProto.TYPE_UINT64,
    "string": descriptor_pb2.FieldDescriptorProto.TYPE_STRING,
}
_LABELS = {
    "req": descriptor_pb2.FieldDescriptorProto.LABEL_REQUIRED,
    "opt": descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL,
    "rep": descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED,
}


def build_file_descriptor(package: str, enums: Mapping, messages: Mapping) -> descriptor_pb2.FileDescriptorProto:
    """The ``FileDescriptorProto`` (proto2) of one schema table."""
    file_proto = descriptor_pb2.FileDescriptorProto(
        name=package.replace(".", "/") + "/fri.proto", package=package, syntax="proto2")
    for enum_name, values in enums.items():
        enum_proto = file_proto.enum_type.add(name=enum_name)
        for value_name, number in values:
            enum_proto.value.add(name=value_name, number=number)
    for message_name, rows in messages.items():
        message_proto = file_proto.message_type.add(name=message_name)
        for tag, field_name, type_name, label in rows:
            label_word, *flags = label.split()
            field = message_proto.field.add(name=field_name, number=tag, label=_LABELS[label_word])
            if type_name in _SCALARS:
                field.type = _SCALARS[type_name]
            elif type_name in enums:
                field.type = descriptor_pb2.FieldDescriptorProto.TYPE_ENUM
                field.type_name = f".{package}.{type_name}"
            elif type_name in messages:
                field.type = descriptor_pb2.FieldDescriptorProto.TYPE_MESSAGE
                field.type_name = f".{package}.{type_name}"
            else:  # a typo in the tables above; fail at import, naming it
                raise ConfigError(f"FRI schema {package}: field {message_name}.{field_name} "
                                  f"has unknown type {type_name!r}")
            if PACKED in flags:
                field.options.packed = True
    return file_proto


@dataclass(frozen=True)
class FriSchema:
    """One FRI version's message classes and enum numbers."""

    version: str
    package: str
    monitoring_message: type
    command_message: type
    enums: Mapping[str, Mapping[str, int]] = field(repr=False)
    file_descriptor: descriptor_pb2.FileDescriptorProto = field(repr=False)
    _names: dict = field(default_factory=dict, init=False, repr=False, compare=False)  # enum -> {number: name}

    @property
    def is_v1(self) -> bool:
        return self.version.startswith("1.")

    def enum_value(self, enum: str, name: str) -> int:
        return self.enums[enum][name]

    def enum_name(self, enum: str, number: int) -> str:
        """The name of ``number`` in ``enum`` (a dict lookup: the FRI loop calls it per message)."""
        names = self._names.get(enum)
        if names is None:
            names = self._names[enum] = {value: name for name, value in reversed(self.enums[enum].items())}
        name = names.get(number)
        return name if name is not None else f"UNKNOWN({number})"


def _build(version: str, package: str, enums: Mapping, messages: Mapping) -> FriSchema:
    file_proto = build_file_descriptor(package, enums, messages)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file_proto)
    monitoring = message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{package}.FRIMonitoringMessage"))
    command = message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{package}.FRICommandMessage"))
    frozen_enums = MappingProxyType({name: MappingProxyType(dict(values)) for name, values in enums.items()})
    return FriSchema(version, package, monitoring, command, frozen_enums, file_proto)


FRI_1_15 = _build("1.15", "eac.fri.v1_15", ENUMS_1_15, MESSAGES_1_15)
FRI_2_7 = _build("2.7", "eac.fri.v2_7", *_tables_2_7())

SCHEMAS_BY_PACKAGE = {schema.package: schema for schema in (FRI_1_15, FRI_2_7)}

# 1.14 and 1.16 share 1.15's wire format (docs/fri_protocol.md §1); "3.0" is what KUKA calls 2.7.
_VERSIONS = {"1.14": FRI_1_15, "1.15": FRI_1_15, "1.16": FRI_1_15, "2.7": FRI_2_7, "3.0": FRI_2_7}
SUPPORTED_VERSIONS = tuple(_VERSIONS)


def normalize_version(version) -> str:
    """The version string of what a user typed: ``-p fri_version:=1.15`` reaches a node as
    the double 1.15, ``fri_version:=3`` as the integer 3; both mean the version named so.

    Raises:
        ConfigError: neither a string nor a number, or an unsupported version.
    """
    if isinstance(version, bool) or not isinstance(version, (str, int, float)):
        raise ConfigError(f"FRI version must be a string such as '1.15' or '2.7', got {version!r}")
    text = repr(float(version)) if isinstance(version, (int, float)) else str(version).strip()
    schema_for(text)
    return text


def fri_version_of(value) -> str:
    """The version string of the ``fri_version`` parameter's value: a string, or a number
    as the command line types it (``1.15``, ``3.0``; :func:`normalize_version`).

    Raises:
        ConfigError: an unsupported version or a value of another type, naming the parameter.
    """
    try:
        return normalize_version(value)
    except ConfigError as exc:
        raise ConfigError(f"parameter fri_version: {exc}") from None


def schema_for(version: str) -> FriSchema:
    """The schema of FRI ``version`` ("1.14", "1.15", "1.16", "2.7" or "3.0").

    Raises:
        ConfigError: an unsupported version.
    """
    try:
        return _VERSIONS[str(version).strip()]
    except KeyError:
        raise ConfigError(f"unsupported FRI version {version!r}; supported: {list(SUPPORTED_VERSIONS)}") from None
