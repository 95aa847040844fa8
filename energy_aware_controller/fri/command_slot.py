"""The latest torque command, handed from the ROS side to the FRI reply loop.

The reply loop never waits for a command: every cycle it reads whatever is the
newest one (torque, the time it was received, whether torques are enabled at
all) and judges its age itself. Two implementations of one interface
(``write``, ``set_torque_enabled``, ``read``):

* :class:`CommandSlot` — both sides in one process (threads): one tuple swapped
  under the GIL.
* :class:`SharedCommandSlot` — the reply loop in its own process
  (:mod:`.client_process`): a 128-byte shared memory block (an anonymous
  ``memfd``, handed to the child as a file descriptor, freed when the last
  process closes it) guarded by a **seqlock**::

      offset 0   uint64   sequence: odd while the writer is writing
      offset 8   uint32   CRC-32 of bytes 16..87
      offset 16  double   received_s (time.monotonic() of the writer; CLOCK_MONOTONIC
                          is one clock for every process of the machine)
      offset 24  uint64   flags: bit 0 = a command was written, bit 1 = torque enabled
      offset 32  7×double torque (N m, already validated and clipped)

  The writer makes the sequence odd, writes the record and its CRC, makes the
  sequence even again. The reader copies the block in one go, then reads the
  sequence again, and takes the copy when both sequences are the same even
  number and the CRC matches; otherwise it retries a few times and then keeps
  the previous good record (``stale_reads``) — a writer preempted in the middle
  of a write must never stall the reply. (Python has no memory barriers: each
  copy is an opaque C call, so the compiler cannot move accesses across it, and
  x86-64 keeps stores and loads in program order; on weakly ordered CPUs the
  CRC catches a torn copy.) The reader makes as few Python calls as it can: it
  runs in the reply path, where every call costs microseconds on a cold CPU.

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

from .wire import NUMBER_OF_JOINTS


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


_SEQUENCE = struct.Struct("=Q")
_HEADER = struct.Struct("=QI4xdQ")  # sequence, CRC, (padding), received_s, flags
_TORQUE = struct.Struct(f"={NUMBER_OF_JOINTS}d")
_CHECKED_FROM = 16  # the CRC covers received_s, flags and the torque
_TORQUE_OFFSET = _HEADER.size
_BLOCK_BYTES = _TORQUE_OFFSET + _TORQUE.size
SHARED_SIZE_BYTES = 128
_HAS_COMMAND, _ENABLED = 1, 2
_READ_TRIES = 4


class SharedCommandSlot:
    """One writer process, one reader process (see module docstring).

    ``SharedCommandSlot.create()`` in the writer (``fileno()`` goes to the child),
    ``SharedCommandSlot.attach(fd)`` in the reader.
    """

    def __init__(self, fd: int):
        self._fd = fd
        self._map = mmap.mmap(fd, SHARED_SIZE_BYTES)
        self._write_lock = threading.Lock()
        self._sequence = _SEQUENCE.unpack_from(self._map, 0)[0]
        self._torque = np.zeros(NUMBER_OF_JOINTS)
        self._received_s = 0.0
        self._flags = 0
        self._last_good = _NO_COMMAND
        self._last_sequence = -1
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
        checked = struct.pack("=dQ", self._received_s, self._flags) + _TORQUE.pack(*self._torque)
        shared = self._map
        self._sequence += 1  # odd: writing
        _SEQUENCE.pack_into(shared, 0, self._sequence)
        shared[_CHECKED_FROM:_BLOCK_BYTES] = checked
        _HEADER.pack_into(shared, 0, self._sequence, zlib.crc32(checked), self._received_s, self._flags)
        self._sequence += 1  # even: done
        _SEQUENCE.pack_into(shared, 0, self._sequence)

    # --- reader ---

    def read(self) -> LatestCommand:
        """The newest complete record; never waits for the writer."""
        shared = self._map
        for _ in range(_READ_TRIES):
            block = shared[:_BLOCK_BYTES]
            sequence, crc, received_s, flags = _HEADER.unpack_from(block)
            if sequence == self._last_sequence:
                return self._last_good  # nothing new
            if sequence & 1 or _SEQUENCE.unpack_from(shared)[0] != sequence \
                    or zlib.crc32(block[_CHECKED_FROM:]) != crc:
                continue  # mid-write, or torn
            torque = np.frombuffer(block, dtype=float, count=NUMBER_OF_JOINTS, offset=_TORQUE_OFFSET)
            # tuple.__new__: a NamedTuple's own constructor is Python code, ~8 µs on a cold CPU
            self._last_good = tuple.__new__(LatestCommand, (torque if flags & _HAS_COMMAND else None, received_s,
                                                            bool(flags & _ENABLED)))
            self._last_sequence = sequence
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
