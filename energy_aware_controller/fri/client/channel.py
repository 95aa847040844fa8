"""What the FRI client process tells the node: one datagram per message.

The channel is an ``AF_UNIX`` ``SOCK_SEQPACKET`` socket pair (message boundaries
kept, end of file when the other side closes). Each message is one kind byte and
a payload:

* ``S`` sample — a :class:`~.client.RobotSample` as 44 float64 (layout below)
  followed by ``session_state|quality`` in ASCII: a few µs to pack, no pickle;
* ``E`` event — ``(level, text)`` for the node's log;
* ``R`` report — a :class:`~.client.FriClientReport` plus the process's own
  counters (:class:`ProcessCounters`), pickled, a few times per second;
* ``A`` address — start-up succeeded: the bound ``(host, port)``;
* ``F`` fatal — start-up failed or the loop died: the reason, pickled.

Only the child writes to the channel (the node talks to the child through the
shared command slot and signals); both sides are in this package, so pickle is
safe here.
"""
from __future__ import annotations

import pickle
import struct
from dataclasses import dataclass

import numpy as np

from .robot_sample import RobotSample
from ..wire import NUMBER_OF_JOINTS

SAMPLE, EVENT, REPORT, ADDRESS, FATAL = b"S", b"E", b"R", b"A", b"F"

_J = NUMBER_OF_JOINTS
# float64 layout of a sample: scalars, then the joint vectors; a missing optional
# vector is flagged 0 in its ``has_*`` slot (and sent as zeros)
_ROBOT_TIME, _SEQUENCE, _REPLIED, _HAS_MEASURED, _HAS_EXTERNAL, _HAS_OVERLAY = range(6)
_POSITION = slice(6, 6 + _J)
_VELOCITY = slice(6 + _J, 6 + 2 * _J)
_MEASURED = slice(6 + 2 * _J, 6 + 3 * _J)
_EXTERNAL = slice(6 + 3 * _J, 6 + 4 * _J)
_OVERLAY = slice(6 + 4 * _J, 6 + 5 * _J)
_SAMPLE_FLOATS = 6 + 5 * _J
_SAMPLE = struct.Struct(f"={_SAMPLE_FLOATS}d")
_SAMPLE_BYTES = _SAMPLE.size
_ZEROS = (0.0,) * _J


@dataclass
class ProcessCounters:
    """What only the process split adds to the client's counters."""

    samples_dropped: int = 0  # the channel was full (the node stalled): sample not sent
    events_dropped: int = 0  # likewise for log events
    stale_command_reads: int = 0  # the shared command was mid-write on every try: the previous one was used
    states_coalesced: int = 0  # node side: samples that waited together; only the newest was published


def pack_sample(sample: RobotSample) -> bytes:
    """One ``struct.pack`` (it runs in the client process after every reply)."""
    measured, external, overlay = sample.measured_torque_nm, sample.external_torque_nm, sample.overlay_torque_nm
    values = _SAMPLE.pack(
        sample.robot_time_s, sample.sequence_counter, sample.replied,
        measured is not None, external is not None, overlay is not None,
        *sample.position_rad.tolist(), *sample.velocity_rad_per_s.tolist(),
        *(_ZEROS if measured is None else measured.tolist()), *(_ZEROS if external is None else external.tolist()),
        *(_ZEROS if overlay is None else overlay.tolist()))
    return SAMPLE + values + f"{sample.session_state}|{sample.quality}".encode("ascii", "replace")


def unpack_sample(payload: bytes) -> RobotSample:
    values = np.frombuffer(payload, dtype=float, count=_SAMPLE_FLOATS)
    session_state, _, quality = payload[_SAMPLE_BYTES:].decode("ascii").partition("|")

    def optional(flag, where):
        return values[where].copy() if values[flag] else None

    return RobotSample(
        robot_time_s=float(values[_ROBOT_TIME]),
        sequence_counter=int(values[_SEQUENCE]),
        position_rad=values[_POSITION].copy(),
        velocity_rad_per_s=values[_VELOCITY].copy(),
        measured_torque_nm=optional(_HAS_MEASURED, _MEASURED),
        external_torque_nm=optional(_HAS_EXTERNAL, _EXTERNAL),
        session_state=session_state,
        quality=quality,
        overlay_torque_nm=optional(_HAS_OVERLAY, _OVERLAY),
        replied=bool(values[_REPLIED]),
    )


def pack(kind: bytes, value) -> bytes:
    """Any message but a sample."""
    return kind + pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)


def unpack(message: bytes):
    """``(kind, value)`` of one received message (``value`` a RobotSample for ``S``)."""
    kind, payload = message[:1], message[1:]
    if kind == SAMPLE:
        return kind, unpack_sample(payload)
    return kind, pickle.loads(payload)
