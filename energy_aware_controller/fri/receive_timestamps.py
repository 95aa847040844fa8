"""When a datagram really arrived: the kernel's receive time stamp (Linux ``SO_TIMESTAMPNS``).

A process that reads its socket late (it was not scheduled, or busy) still learns
when each datagram arrived, so its own delays are not mistaken for the sender's.
Time stamps are ``CLOCK_REALTIME`` nanoseconds, comparable with ``time.time_ns()``.
Where the option is missing (not Linux) the time of the read stands in.
"""
from __future__ import annotations

import socket
import struct
import sys
import time

# Python does not export these; Linux's values (asm-generic/socket.h; the "old" time
# stamp, a struct timespec of two longs: 16 bytes on 64-bit machines)
_SO_TIMESTAMPNS = 35
_TIMESPEC = struct.Struct("@ll")


def enable_receive_timestamps(sock: socket.socket) -> bool:
    """Ask the kernel to stamp every datagram received on ``sock``; False if it cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
    except OSError:
        return False
    return True


ANCILLARY_BYTES = socket.CMSG_SPACE(_TIMESPEC.size)  # recvmsg's ancillary buffer for the stamp


def arrival_ns(ancillary) -> int | None:
    """The kernel's receive time stamp in ``recvmsg``'s ancillary data (None if absent)."""
    for level, kind, payload in ancillary:
        if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(payload) >= _TIMESPEC.size:
            seconds, nanoseconds = _TIMESPEC.unpack_from(payload)
            return seconds * 1_000_000_000 + nanoseconds
    return None


def receive_with_timestamp(sock: socket.socket, max_bytes: int = 65535) -> tuple[bytes, tuple, int]:
    """``(data, address, arrival_ns)`` of the next datagram (raises what ``recvmsg`` raises)."""
    data, ancillary, _, address = sock.recvmsg(max_bytes, ANCILLARY_BYTES)
    arrived = arrival_ns(ancillary)
    return data, address, time.time_ns() if arrived is None else arrived
