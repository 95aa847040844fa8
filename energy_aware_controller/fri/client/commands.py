"""What the client sends in each FRI session state (docs/fri_protocol.md §6).

| state | command |
|---|---|
| IDLE | nothing (``None``) |
| MONITORING_WAIT / _READY | header; FRI 1.x also ``jointPosition`` = the robot's commanded positions |
| COMMANDING_WAIT | ``jointPosition`` = ipo positions; TORQUE mode also ``jointTorque`` (zeros) |
| COMMANDING_ACTIVE | TORQUE mode: ``jointPosition`` (``position_source``) and ``jointTorque`` = the overlay |

In COMMANDING_WAIT the robot only checks that a TORQUE client's ``jointTorque`` is
there; ``position_source`` chooses the measured or the ipo positions.

In COMMANDING_ACTIVE with a client command mode other than TORQUE (this client
only implements TORQUE) the command holds the robot's ipo positions (and a zero
wrench in WRENCH mode) so the robot's own interpolation continues untouched.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from google.protobuf.message import Message

from ...errors import InputError
from ..schema import FriSchema
from ..wire import COMMAND_MESSAGE_ID, NUMBER_OF_JOINTS

POSITION_SOURCES = ("measured", "ipo")


def _joints(message: Message, name: str) -> list[float] | None:
    if not message.HasField(name):
        return None
    return list(getattr(message, name).value)


def _monitor_positions(schema: FriSchema, monitoring: Message) -> dict[str, list[float] | None]:
    monitor = monitoring.monitorData if monitoring.HasField("monitorData") else None
    ipo = monitoring.ipoData if monitoring.HasField("ipoData") else None
    measured = _joints(monitor, "measuredJointPosition") if monitor is not None else None
    commanded = (_joints(monitor, "commandedJointPosition")
                 if monitor is not None and schema.is_v1 else None)
    return {
        "measured": measured,
        "commanded": commanded,
        "ipo": _joints(ipo, "jointPosition") if ipo is not None else None,
    }


def session_state(monitoring: Message) -> int:
    """The robot's session state number (IDLE = 0 when connectionInfo is absent)."""
    return monitoring.connectionInfo.sessionState if monitoring.HasField("connectionInfo") else 0


def client_command_mode(monitoring: Message) -> int:
    """The robot's client command mode number (NO_COMMAND_MODE = 0 when absent)."""
    return monitoring.ipoData.clientCommandMode if monitoring.HasField("ipoData") else 0


def build_command(schema: FriSchema, monitoring: Message, sequence_counter: int,
                  overlay_torque_nm: Sequence[float] | None,
                  position_source: str = "measured") -> Message | None:
    """The command answering ``monitoring`` (a decoded monitoring message), or None in IDLE.

    ``overlay_torque_nm`` is sent as ``jointTorque`` in COMMANDING_ACTIVE / TORQUE mode
    (``None`` = zero); it must already have passed the torque guard.

    Raises:
        InputError: a position the state needs is missing from the monitoring
            message, or ``position_source`` / the torque is invalid.
    """
    if position_source not in POSITION_SOURCES:
        raise InputError(f"position_source must be one of {POSITION_SOURCES}, got {position_source!r}")
    states = schema.enums["FRISessionState"]
    modes = schema.enums["ClientCommandMode"]
    state = session_state(monitoring)
    if state == states["IDLE"]:
        return None

    command = schema.command_message()
    command.header.messageIdentifier = COMMAND_MESSAGE_ID
    command.header.sequenceCounter = sequence_counter
    command.header.reflectedSequenceCounter = monitoring.header.sequenceCounter
    positions = _monitor_positions(schema, monitoring)
    mode = client_command_mode(monitoring)

    if state in (states["MONITORING_WAIT"], states["MONITORING_READY"]):
        if schema.is_v1:
            hold = positions["commanded"] or positions["measured"]
            if hold is not None:
                command.commandData.jointPosition.value.extend(hold)
        return command

    if state not in (states["COMMANDING_WAIT"], states["COMMANDING_ACTIVE"]):
        raise InputError(f"unknown FRI session state {state!r}")
    ipo = positions["ipo"] or positions["measured"]
    if ipo is None:
        raise InputError(f"monitoring message {monitoring.header.sequenceCounter} in "
                         f"{schema.enum_name('FRISessionState', state)} carries neither ipo nor measured positions")
    if state == states["COMMANDING_WAIT"] or mode != modes["TORQUE"]:
        command.commandData.jointPosition.value.extend(ipo)
        if mode == modes["TORQUE"]:
            command.commandData.jointTorque.value.extend([0.0] * NUMBER_OF_JOINTS)
        elif mode == modes["WRENCH"]:
            command.commandData.cartesianWrenchFeedForward.element.extend([0.0] * 6)
        return command

    chosen = positions[position_source] or ipo
    command.commandData.jointPosition.value.extend(chosen)
    torque = np.zeros(NUMBER_OF_JOINTS) if overlay_torque_nm is None else np.asarray(overlay_torque_nm, float)
    if torque.shape != (NUMBER_OF_JOINTS,) or not np.all(np.isfinite(torque)):
        raise InputError(f"overlay torque must be {NUMBER_OF_JOINTS} finite values, got {overlay_torque_nm!r}")
    command.commandData.jointTorque.value.extend(torque.tolist())
    return command
