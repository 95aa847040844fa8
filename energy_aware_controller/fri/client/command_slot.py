"""The latest torque command, handed from the ROS side to the FRI reply loop.

The reply loop never waits for a command: every cycle it reads whatever is the
newest one (torque, the time it was received, whether torques are enabled at
all) and judges its age itself. Two implementations of one interface
(``write``, ``set_torque_enabled``, ``read``):

* :class:`CommandSlot` — both sides in one process (threads): one tuple swapped
  under the GIL.
* :class:`SharedCommandSlot` — the reply loop in its own process
  (:mod:`.process`): a 256-byte shared memory block (an anonymous
  ``memfd``, handed to the child as a file descriptor, freed when the last
  process closes it) holding a **double-buffered seqlock**::

      offset 0    uint64  published: number of the newest complete record
      offset 64   record  buffer 0 (records with an even number)
      offset 128  record  buffer 1 (odd numbers)

      record:  +0   uint64   number
               +8   uint32   CRC-32 of bytes +16..+87
               +16  double   received_s (time.monotonic() of the writer; CLOCK_MONOTONIC
                             is one clock for every process of the machine)
               +24  uint64   flags: bit 0 = a command was written, bit 1 = torque enabled
               +32  7×double torque (N m, already validated and clipped)

  The writer fills the buffer the newest record is *not* in (one copy of the
  packed record), then publishes its number. The reader takes the number, copies
  that buffer in one go and accepts the copy when it carries that number and its
  CRC matches. A writer that stalls half-way (preempted, or its thread lost the
  GIL) is writing the other buffer, so the reader still gets the newest complete
  record without waiting; only a writer that wrote twice during one copy forces
  a retry, and after a few the previous good record is kept (``stale_reads``):
  the reply never waits for the writer. (Python has no memory barriers: each copy
  is an opaque C call, so the compiler cannot move accesses across it, and
  x86-64 keeps stores and loads in program order; on weakly ordered CPUs the CRC
  catches a torn copy.) The reader makes as few Python calls as it can: it runs
  in the reply path, where every call costs microseconds on a cold CPU.

Times are ``time.monotonic()`` seconds.
"""
from __future__ import annotations

import mmap
import os
import struct
import threading
import zlib
from typing import NamedTuple

import numpy as np

from ..wire import NUMBER_OF_JOINTS


class LatestCommand(NamedTuple):
    """What the reply loop sees: ``torque_nm`` is None until the first command."""

    torque_nm: np.ndarray | None
    received_s: float
    torque_enabled: bool


_NO_COMMAND = LatestCommand(None, 0.0, False)


class CommandSlot:
    """Writer and reader threads of one process (see module docstring)."""

    def __init__(self) -> None:
        self._latest = _NO_COMMAND

    def write(self, torque_nm: np.ndarray, received_s: float) -> None:
        self._latest = LatestCommand(np.array(torque_nm, dtype=float), float(received_s),
                                     self._latest.torque_enabled)

    def set_torque_enabled(self, enabled: bool) -> None:
        latest = self._latest
        self._latest = LatestCommand(latest.torque_nm, latest.received_s, bool(enabled))

    def read(self) -> LatestCommand:
        return self._latest


_PUBLISHED = struct.Struct("=Q")
_HEADER = struct.Struct("=QI4xdQ")  # number, CRC, (padding), received_s, flags
_TORQUE = struct.Struct(f"={NUMBER_OF_JOINTS}d")
_CHECKED_FROM = 16  # the CRC covers received_s, flags and the torque
_TORQUE_OFFSET = _HEADER.size
_RECORD_BYTES = _TORQUE_OFFSET + _TORQUE.size
_BUFFER_OFFSETS = (64, 128)
SHARED_SIZE_BYTES = 256
_HAS_COMMAND, _ENABLED = 1, 2
_READ_TRIES = 3


class SharedCommandSlot:
    """One writer process, one reader process (see module docstring).

    ``SharedCommandSlot.create()`` in the writer (``fileno()`` goes to the child),
    ``SharedCommandSlot.attach(fd)`` in the reader.
    """

    def __init__(self, fd: int):
        self._fd = fd
        self._map = mmap.mmap(fd, SHARED_SIZE_BYTES)
        self._write_lock = threading.Lock()
        self._number = _PUBLISHED.unpack_from(self._map, 0)[0]
        self._torque = np.zeros(NUMBER_OF_JOINTS)
        self._received_s = 0.0
        self._flags = 0
        self._last_good = _NO_COMMAND
        self._last_number = -1
        self.stale_reads = 0

    @classmethod
    def create(cls) -> "SharedCommandSlot":
        fd = os.memfd_create("fri_command", os.MFD_CLOEXEC)
        os.ftruncate(fd, SHARED_SIZE_BYTES)
        slot = cls(fd)
        with slot._write_lock:
            slot._publish()  # a valid "no command yet" record from the start
        return slot

    @classmethod
    def attach(cls, fd: int) -> "SharedCommandSlot":
        return cls(fd)

    def fileno(self) -> int:
        return self._fd

    # --- writer ---

    def write(self, torque_nm: np.ndarray, received_s: float) -> None:
        with self._write_lock:
            self._torque = np.asarray(torque_nm, dtype=float)
            self._received_s = float(received_s)
            self._flags |= _HAS_COMMAND
            self._publish()

    def set_torque_enabled(self, enabled: bool) -> None:
        with self._write_lock:
            self._flags = (self._flags | _ENABLED) if enabled else (self._flags & ~_ENABLED)
            self._publish()

    def _publish(self) -> None:
        number = self._number + 1
        checked = struct.pack("=dQ", self._received_s, self._flags) + _TORQUE.pack(*self._torque)
        record = _HEADER.pack(number, zlib.crc32(checked), self._received_s, self._flags)[:_CHECKED_FROM] + checked
        offset = _BUFFER_OFFSETS[number % 2]  # not the buffer of the newest record
        self._map[offset:offset + _RECORD_BYTES] = record
        _PUBLISHED.pack_into(self._map, 0, number)
        self._number = number

    # --- reader ---

    def read(self) -> LatestCommand:
        """The newest complete record; never waits for the writer."""
        shared = self._map
        for _ in range(_READ_TRIES):
            number = _PUBLISHED.unpack_from(shared)[0]
            if number == self._last_number:
                return self._last_good  # nothing new
            offset = _BUFFER_OFFSETS[number % 2]
            record = shared[offset:offset + _RECORD_BYTES]
            stored, crc, received_s, flags = _HEADER.unpack_from(record)
            if stored != number or zlib.crc32(record[_CHECKED_FROM:]) != crc:
                continue  # the writer lapped this copy, or it is torn
            torque = np.frombuffer(record, dtype=float, count=NUMBER_OF_JOINTS, offset=_TORQUE_OFFSET)
            # tuple.__new__: a NamedTuple's own constructor is Python code, slow on the reply path
            self._last_good = tuple.__new__(LatestCommand, (torque if flags & _HAS_COMMAND else None, received_s,
                                                            bool(flags & _ENABLED)))
            self._last_number = number
            return self._last_good
        self.stale_reads += 1
        return self._last_good

    def close(self) -> None:
        if self._map is not None:
            self._map.close()
            self._map = None
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
