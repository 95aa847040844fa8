"""The FRI benchmark's measuring processes (floors, probes, minimal clients): their set-up, their command.

Each runs as the bridge's FRI client process does: SCHED_FIFO at the given priority when
the machine allows it (normal scheduling otherwise; the benchmark reports the priority it
asked for), and without the garbage collector, whose pauses would land in the measurement.
"""
from __future__ import annotations

import gc
import os
import sys


def use_fifo_priority(priority: int) -> None:
    """SCHED_FIFO ``priority`` for this process if allowed; normal scheduling otherwise
    (also for ``priority`` 0, which SCHED_FIFO refuses)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError:
        pass


def freeze_gc() -> None:
    """Collect once, move every object to the permanent generation, then stop collecting."""
    gc.collect()
    gc.freeze()
    gc.disable()


def module_command(name: str, *args) -> list[str]:
    """The command that runs the benchmark module ``name`` (of this package) with ``args``:
    ``python -m energy_aware_controller.tools.bench.<name> ARG...``."""
    return [sys.executable, "-m", f"{__package__}.{name}", *(str(a) for a in args)]


def wait_for_slot(slot_ns: int) -> None:
    """Sleep (``select`` with a time-out, as the emulator waits) until the monotonic clock
    reaches ``slot_ns``."""
    import select
    import time

    while True:
        wait_ns = slot_ns - time.monotonic_ns()
        if wait_ns <= 0:
            return
        select.select([], [], [], wait_ns / 1e9)


def prepared_torque_command(schema):
    """A torque client's command message, built once: 7 joint positions and 7 zero
    torques, refilled by :func:`reply_payload` for every reply."""
    from ...fri.wire import COMMAND_MESSAGE_ID

    command = schema.command_message()
    command.header.messageIdentifier = COMMAND_MESSAGE_ID
    command.commandData.jointPosition.value.extend([0.0] * 7)
    command.commandData.jointTorque.value.extend([0.0] * 7)
    return command


def reply_payload(schema, monitoring, command, counter: int, commanding: bool, positions_rad):
    """The datagram answering ``monitoring``: while ``commanding``, the prepared ``command``
    with ``positions_rad`` and zero torque; otherwise what the session state asks for
    (:func:`~..fri.commands.build_command`; None: nothing to send)."""
    from ...fri.client.commands import build_command
    from ...fri.wire import encode_command, encode_payload

    if commanding:
        command.header.sequenceCounter = counter
        command.header.reflectedSequenceCounter = monitoring.header.sequenceCounter
        command.commandData.jointPosition.value[:] = positions_rad
        return encode_payload(schema, command.SerializeToString())
    reply = build_command(schema, monitoring, counter, None)
    return encode_command(reply) if reply is not None else None
