"""The FRI client in a process of its own, as seen from the node that owns it.

Why: the reply to a monitoring message must leave within a fraction of the send
period (≤ 300 µs at 1 ms). In the node's own interpreter the socket thread waits
for the GIL whenever rclpy's executor thread holds it (a publish, a callback, a
timer), which delays replies by up to several hundred µs and costs some. In a child process
the loop is the only Python thread of its interpreter.

::

    fri_bridge node (rclpy)                        FRI client process (no ROS)
    ───────────────────────                        ───────────────────────────
    effort_commands ─▶ validate (TorqueGuard)
                      └▶ SharedCommandSlot ══ shared memory ══▶ reply loop ◀─UDP─▶ robot
    joint_states ◀── reader thread ◀══ channel (samples, events, reports) ══┘
    /diagnostics ◀── latest report

* the command path is a double-buffered seqlock in shared memory (:mod:`.command_slot`): the loop
  reads the newest command without a system call and never waits for the node;
  every command is validated (length, finite, clipped to the limits) on the node
  side before it is written, and rate-limited, gravity-corrected and checked for
  staleness (``command_timeout_s``, one ``CLOCK_MONOTONIC`` for both processes)
  by the loop;
* the state path is a ``SOCK_SEQPACKET`` socket pair (:mod:`.channel`): the
  child never blocks on it; this side's reader thread publishes only the newest of
  the samples waiting together (``states_coalesced``), logs events and keeps the
  latest report for the diagnostics;
* the child is ``python -m energy_aware_controller.fri.client.process_main``
  started with ``subprocess`` (fork + exec at once: nothing of rclpy is carried
  over, unlike a plain fork after ``rclpy.init``), in the node's process group (a
  signal to the group reaches it), with ``PR_SET_PDEATHSIG`` so it dies with the
  node even on SIGKILL. :meth:`FriClientProcess.stop` ends it (SIGTERM, then
  SIGKILL after 2 s). Start it from the thread that lives as long as the node
  (the main thread): PDEATHSIG fires when the starting thread ends;
* with ``realtime_priority`` > 0 the child runs at ``SCHED_FIFO`` (no ordinary
  process preempts it between receiving and sending), if the machine allows it.

Errors: a child that cannot start (port taken, bad URDF) makes :meth:`start` raise
:class:`~energy_aware_controller.errors.ConfigError` with the child's reason;
a child that dies later is reported through ``on_exit(text)`` (exit code or
signal, and the traceback the child sent), never silently.
"""
from __future__ import annotations

import dataclasses
import json
import os
import socket
import subprocess
import threading
import time
from pathlib import Path
from typing import Callable

from ..child_process import STOP_TIMEOUT_S, await_address, end_child, start_child, unexpected_exit
from . import channel as channel_messages
from .client_config import FriClientConfig
from .client_status import FriClientReport, FriClientStatus
from .robot_sample import RobotSample
from ..histogram import MicrosecondSummary
from .channel import ProcessCounters
from .command_slot import SharedCommandSlot
from .torque_guard import TorqueGuard, TorqueGuardConfig, TorqueGuardCounters

_RECEIVE_BYTES = 65536
WHAT = "FRI client process"


class FriClientProcess:
    """Start, feed, watch and stop the FRI client process (see module docstring).

    Callbacks run in this side's reader thread: ``on_sample(RobotSample)``,
    ``on_event(level, text)``, ``on_exit(text)`` (the child ended without
    :meth:`stop`). ``realtime_priority``: SCHED_FIFO priority of the child (0 =
    normal scheduling; see :mod:`.process_main`).
    """

    def __init__(self, config: FriClientConfig, urdf_path: str | Path,
                 on_sample: Callable[[RobotSample], None] | None = None,
                 on_event: Callable[[str, str], None] | None = None,
                 on_exit: Callable[[str], None] | None = None,
                 report_period_s: float = 0.05, realtime_priority: int = 0, start_timeout_s: float = 30.0):
        self.config = config
        self.urdf_path = str(urdf_path)
        self._on_sample = on_sample or (lambda sample: None)
        self._on_event = on_event or (lambda level, text: None)
        self._on_exit = on_exit or (lambda text: None)
        self.report_period_s = float(report_period_s)
        self.realtime_priority = int(realtime_priority)
        self.start_timeout_s = float(start_timeout_s)
        self.guard = TorqueGuard(TorqueGuardConfig(tuple(config.torque_limit_nm), config.max_torque_rate_nm_per_s))
        self.counters = ProcessCounters()  # this side's, merged with the child's in process_counters()
        self._torque_enabled = False
        self._disabled_reason = "not yet checked"
        self._report: FriClientReport | None = None
        self._child_counters = ProcessCounters()
        self._fatal = ""
        self._commands: SharedCommandSlot | None = None
        self._channel: socket.socket | None = None
        self._process: subprocess.Popen | None = None
        self._reader: threading.Thread | None = None
        self._stopping = False

    @property
    def pid(self) -> int | None:
        return self._process.pid if self._process is not None else None

    def alive(self) -> bool:
        return self._process is not None and self._process.poll() is None

    # --- lifetime ---

    def start(self) -> tuple[str, int]:
        """Start the child and wait until it has bound its socket; returns the address.

        Raises:
            ConfigError: the child could not start (its reason), or did not answer
                within ``start_timeout_s``.
        """
        self._commands = SharedCommandSlot.create()
        self._commands.set_torque_enabled(self._torque_enabled)
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._channel = ours
        arguments = ["--config-json", json.dumps(dataclasses.asdict(self.config)), "--urdf", self.urdf_path,
                     "--channel-fd", str(theirs.fileno()), "--command-fd", str(self._commands.fileno()),
                     "--parent-pid", str(os.getpid()), "--report-period-s", str(self.report_period_s),
                     "--realtime-priority", str(self.realtime_priority)]
        try:
            self._process = start_child("energy_aware_controller.fri.client.process_main", arguments,
                                        (theirs.fileno(), self._commands.fileno()))
        finally:
            theirs.close()  # the child has its copy; ours must go, or its exit would never read as EOF
        try:
            address = await_address(self._channel, self._process, self.start_timeout_s, WHAT,
                                    channel_messages.unpack, channel_messages.ADDRESS, channel_messages.FATAL)
        except BaseException:
            self.stop()
            raise
        self._reader = threading.Thread(target=self._read, name="fri_client_reader", daemon=True)
        self._reader.start()
        return address

    def stop(self) -> None:
        """End the child (SIGTERM, SIGKILL after ``STOP_TIMEOUT_S``) and release everything."""
        self._stopping = True
        end_child(self._process)
        if self._reader is not None and self._reader is not threading.current_thread():
            self._reader.join(timeout=STOP_TIMEOUT_S)
        self._reader = None
        if self._channel is not None:
            self._channel.close()
            self._channel = None
        if self._commands is not None:
            self._commands.close()
            self._commands = None

    # --- inputs (any thread) ---

    def set_torque_command(self, torque_nm, now_s: float | None = None) -> None:
        """Validate the controller's latest command and hand it to the loop.

        Raises:
            InputError: wrong length / non-finite (counted; the previous one stays).
        """
        torque = self.guard.validate(torque_nm)  # counts it (report() reads the counts)
        if self._commands is not None:
            self._commands.write(torque, time.monotonic() if now_s is None else now_s)

    def set_torque_enabled(self, enabled: bool, reason: str = "") -> None:
        """Allow non-zero overlay torques (the gravity-configuration check passed)."""
        enabled = bool(enabled)
        if enabled != self._torque_enabled:
            self._on_event("info" if enabled else "warn",
                           "torque overlay enabled" if enabled else f"torque overlay disabled: {reason}")
        self._torque_enabled = enabled
        self._disabled_reason = "" if enabled else reason
        if self._commands is not None:
            self._commands.set_torque_enabled(enabled)

    # --- outputs ---

    def report(self) -> FriClientReport:
        """The child's latest report with what only this side knows filled in."""
        report = self._report or FriClientReport(FriClientStatus(), MicrosecondSummary(), MicrosecondSummary(),
                                                 MicrosecondSummary(), TorqueGuardCounters())
        mine = self.guard.counters  # validated here, on the node's side
        counters = dataclasses.replace(report.status.counters, commands_received=mine.accepted,
                                       commands_rejected=mine.rejected)
        status = dataclasses.replace(report.status, counters=counters, torque_enabled=self._torque_enabled,
                                     torque_disabled_reason=self._disabled_reason,
                                     last_error=report.status.last_error or mine.last_rejection)
        guard = dataclasses.replace(report.guard, accepted=mine.accepted, rejected=mine.rejected,
                                    clipped=mine.clipped, last_rejection=mine.last_rejection)
        return dataclasses.replace(report, status=status, guard=guard)

    def process_counters(self) -> ProcessCounters:
        return dataclasses.replace(self._child_counters, states_coalesced=self.counters.states_coalesced)

    # --- reader thread ---

    def _read(self) -> None:
        channel = self._channel
        while True:
            try:
                message = channel.recv(_RECEIVE_BYTES)
            except OSError:
                break
            if not message:
                break
            newest_sample = None
            while message:  # everything waiting: the newest sample only
                if message[:1] == channel_messages.SAMPLE:
                    if newest_sample is not None:
                        self.counters.states_coalesced += 1
                    newest_sample = message
                else:
                    self._handle(message)
                try:
                    message = channel.recv(_RECEIVE_BYTES, socket.MSG_DONTWAIT)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    message = b""
            if newest_sample is not None:
                self._call(self._on_sample, channel_messages.unpack_sample(newest_sample[1:]))
        self._child_ended()

    def _handle(self, message: bytes) -> None:
        kind, value = channel_messages.unpack(message)
        if kind == channel_messages.EVENT:
            self._call(self._on_event, *value)
        elif kind == channel_messages.REPORT:
            self._report, self._child_counters = value
        elif kind == channel_messages.FATAL:
            self._fatal = str(value)

    def _call(self, callback, *args) -> None:
        try:
            callback(*args)
        except Exception as exc:  # noqa: BLE001 - the reader thread must survive its callbacks
            try:
                self._on_event("error", f"FRI client process callback {callback!r} failed: {exc!r}")
            except Exception:  # noqa: BLE001
                pass

    def _child_ended(self) -> None:
        if not self._stopping:
            self._call(self._on_exit, unexpected_exit(self._process, WHAT, self._fatal))
