"""The FRI robot emulator in a process of its own, as seen from the ``fri_robot`` node.

Why: a real robot keeps its send period. In the node's interpreter the emulator's
send loop waits for the GIL whenever rclpy's executor thread holds it, and on a
busy machine it is preempted by any ordinary process: at 1 ms it falls well short of
1000 messages a second, with gaps of tens of milliseconds. The bridge's reply loop runs
in a process of its own for the same reason (:mod:`..client.process`).

::

    fri_robot node (rclpy)                       emulator process (no ROS)
    ──────────────────────                       ─────────────────────────
    ~/external_torque ─▶ validate ─┐
    ~/reset_safety_stop ───────────┼══ channel ══▶ send loop (FriRobotEmulator.run) ◀─UDP─▶ client
    /diagnostics ◀── latest report ◀══ channel ══┘  on a grid of monotonic slots

* the child is ``python -m energy_aware_controller.fri.emulator.process``,
  started with ``subprocess`` (fork + exec: nothing of rclpy is carried over), in
  the node's process group, with ``PR_SET_PDEATHSIG`` so it dies with the node;
  its send loop is the only busy thread of its interpreter;
* with ``realtime_priority`` > 0 it runs at ``SCHED_FIFO`` when the machine allows
  it (else normally, with a warning); timer slack 1 ns; the start-up heap frozen
  and the cyclic collector run once a second between two sends, not whenever it
  likes; the send slots are deadlines on ``CLOCK_MONOTONIC``
  (:meth:`~.robot.FriRobotEmulator.run`);
* the channel is an ``AF_UNIX`` ``SOCK_SEQPACKET`` socket pair carrying pickled
  ``(kind, value)`` messages (both ends are this module): the node sends
  commands (external torque, reset, overlay on/off, stop); the child sends its
  address at start (or why it cannot start), a report every
  ``report_period_s`` (never blocking: a report that does not fit is dropped),
  and a fatal message if its loop dies.

Errors: a child that cannot start (port taken, bad URDF, a refused
configuration) makes :meth:`FriRobotEmulatorProcess.start` raise
:class:`~energy_aware_controller.errors.ConfigError` with the child's reason;
one that dies later is reported through ``on_exit(text)``.
"""
from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import os
import pickle
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
from typing import Callable

import numpy as np

from ...errors import InputError
from ..child_process import STOP_TIMEOUT_S, await_address, end_child, start_child, unexpected_exit
from ..child_side import PR_SET_TIMERSLACK, PeriodicWork, die_with_parent, prctl
from ..realtime_priority import use_realtime_priority
from ..wire import NUMBER_OF_JOINTS

_RECEIVE_BYTES = 1 << 20
WHAT = "FRI robot emulator process"
SLOW_PERIOD_S = 1.0  # garbage collection in the child
HISTORY_SENT = 50  # the newest state changes carried in each report

ADDRESS, REPORT, FATAL, EVENT = "address", "report", "fatal", "event"
EXTERNAL_TORQUE, RESET_SAFETY_STOP, COMMANDING, STOP = "external_torque", "reset_safety_stop", "commanding", "stop"


@dataclasses.dataclass(frozen=True)
class EmulatorReport:
    """A snapshot of the emulator for the node's diagnostics (crosses processes pickled)."""

    status: object  # EmulatorStatus, state_history cut to its newest HISTORY_SENT entries
    round_trip_p50_us: float
    round_trip_p99_us: float
    pacing: object  # PacingSummary
    sim_time_s: float
    joint_position_rad: tuple


def _pack(kind: str, value=None) -> bytes:
    return pickle.dumps((kind, value), protocol=pickle.HIGHEST_PROTOCOL)


class FriRobotEmulatorProcess:
    """Start, command, watch and stop the emulator process (see module docstring).

    ``on_event(level, text)`` and ``on_exit(text)`` run in this side's reader thread.
    """

    def __init__(self, config, realtime_priority: int = 0, report_period_s: float = 0.2,
                 on_event: Callable[[str, str], None] | None = None,
                 on_exit: Callable[[str], None] | None = None, start_timeout_s: float = 30.0):
        self.config = config
        self.realtime_priority = int(realtime_priority)
        self.report_period_s = float(report_period_s)
        self.start_timeout_s = float(start_timeout_s)
        self._on_event = on_event or (lambda level, text: None)
        self._on_exit = on_exit or (lambda text: None)
        self._report: EmulatorReport | None = None
        self._fatal = ""
        self._channel: socket.socket | None = None
        self._process: subprocess.Popen | None = None
        self._reader: threading.Thread | None = None
        self._stopping = False
        self._send_lock = threading.Lock()

    @property
    def pid(self) -> int | None:
        return self._process.pid if self._process is not None else None

    def alive(self) -> bool:
        return self._process is not None and self._process.poll() is None

    def start(self) -> tuple[str, int]:
        """Start the child and wait until it has bound its socket; returns the address.

        Raises:
            ConfigError: the child could not start (its reason) or did not answer in time.
        """
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._channel = ours
        arguments = ["--config-json", json.dumps(dataclasses.asdict(self.config)),
                     "--channel-fd", str(theirs.fileno()), "--parent-pid", str(os.getpid()),
                     "--report-period-s", str(self.report_period_s),
                     "--realtime-priority", str(self.realtime_priority)]
        try:
            self._process = start_child("energy_aware_controller.fri.emulator.process", arguments,
                                        (theirs.fileno(),))
        finally:
            theirs.close()  # the child has its copy; ours must go, or its exit would never read as EOF
        try:
            address = await_address(self._channel, self._process, self.start_timeout_s, WHAT, pickle.loads,
                                    ADDRESS, FATAL)
        except BaseException:
            self.stop()
            raise
        self._reader = threading.Thread(target=self._read, name="fri_robot_reader", daemon=True)
        self._reader.start()
        return address

    def stop(self) -> None:
        """End the child (a stop message, then SIGTERM, SIGKILL after ``STOP_TIMEOUT_S``)."""
        self._stopping = True
        end_child(self._process, ask_to_stop=lambda: self._send(STOP))
        if self._reader is not None and self._reader is not threading.current_thread():
            self._reader.join(timeout=STOP_TIMEOUT_S)
        self._reader = None
        if self._channel is not None:
            self._channel.close()
            self._channel = None

    # --- commands (any thread) ---

    def set_external_torque(self, torque_nm) -> None:
        """Joint torques (N m) of "the environment". Raises InputError (7 finite values)."""
        torque = np.asarray(torque_nm, dtype=float)
        if torque.shape != (NUMBER_OF_JOINTS,) or not np.all(np.isfinite(torque)):
            raise InputError(f"external torque needs {NUMBER_OF_JOINTS} finite values, got {list(torque_nm)!r}")
        self._send(EXTERNAL_TORQUE, torque.tolist())

    def reset_safety_stop(self) -> None:
        self._send(RESET_SAFETY_STOP)

    def set_commanding(self, enabled: bool) -> None:
        self._send(COMMANDING, bool(enabled))

    def _send(self, kind: str, value=None) -> None:
        channel = self._channel
        if channel is None:
            return
        with self._send_lock:
            try:
                channel.send(_pack(kind, value))
            except OSError:
                pass  # the child is gone: the reader thread reports it

    # --- outputs ---

    def report(self) -> EmulatorReport | None:
        """The child's latest report (None before the first)."""
        return self._report

    def _read(self) -> None:
        channel = self._channel
        while True:
            try:
                message = channel.recv(_RECEIVE_BYTES)
            except OSError:
                break
            if not message:
                break
            try:
                kind, value = pickle.loads(message)
            except Exception as exc:  # noqa: BLE001 - a garbled message must not end the reader
                self._call(self._on_event, "error", f"unreadable message from the emulator process: {exc!r}")
                continue
            if kind == REPORT:
                self._report = value
            elif kind == EVENT:
                self._call(self._on_event, *value)
            elif kind == FATAL:
                self._fatal = str(value)
        self._child_ended()

    def _call(self, callback, *args) -> None:
        try:
            callback(*args)
        except Exception:  # noqa: BLE001 - the reader thread must survive its callbacks
            pass

    def _child_ended(self) -> None:
        if not self._stopping:
            self._call(self._on_exit, unexpected_exit(self._process, WHAT, self._fatal))


# --- the child ---

class _Child:
    def __init__(self, channel: socket.socket, parent_pid: int, report_period_s: float):
        self.channel = channel
        self.periodic = PeriodicWork(parent_pid, report_period_s, SLOW_PERIOD_S, self._parent_gone)
        self.emulator = None
        # run as ``python -m``, this module is __main__: reports must name the importable class
        from energy_aware_controller.fri.emulator.process import EmulatorReport as report_class
        self.report_class = report_class

    def send(self, kind: str, value=None) -> None:
        try:
            self.channel.send(_pack(kind, value))
        except BlockingIOError:
            pass  # the node is behind: this report is dropped, the next one follows
        except OSError:
            self._parent_gone()

    def on_control(self) -> None:
        """Commands waiting on the channel (called by the send loop between slots)."""
        while True:
            try:
                message = self.channel.recv(_RECEIVE_BYTES, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                message = b""
            if not message:  # the node closed its end
                self._parent_gone()
                return
            kind, value = pickle.loads(message)
            emulator = self.emulator
            try:
                if kind == EXTERNAL_TORQUE:
                    emulator.set_external_torque(value)
                elif kind == RESET_SAFETY_STOP:
                    emulator.reset_safety_stop()
                elif kind == COMMANDING:
                    emulator.set_commanding(value)
                elif kind == STOP:
                    emulator.stop_requested()
            except InputError as exc:
                self.send(EVENT, ("error", f"emulator command {kind} refused: {exc}"))

    def after_cycle(self) -> None:
        now_s = time.monotonic()
        if not self.periodic.report_due(now_s):
            return
        emulator = self.emulator
        status = dataclasses.replace(emulator.status, counters=dataclasses.replace(emulator.status.counters),
                                     state_history=list(emulator.status.state_history[-HISTORY_SENT:]))
        p50, p99 = emulator.latency.percentiles_us(50, 99)
        self.send(REPORT, self.report_class(status=status, round_trip_p50_us=p50, round_trip_p99_us=p99,
                                         pacing=emulator.pacing.summary(), sim_time_s=emulator.sim_time_s,
                                         joint_position_rad=tuple(emulator.sim.q_rad.tolist())))
        self.periodic.collect_if_due(now_s)  # automatic collection is off: here, right after a send

    def _parent_gone(self) -> None:
        if self.emulator is not None:
            self.emulator.stop_requested()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="FRI robot emulator process of the fri_robot node (internal)")
    parser.add_argument("--config-json", required=True)
    parser.add_argument("--channel-fd", type=int, required=True)
    parser.add_argument("--parent-pid", type=int, required=True)
    parser.add_argument("--report-period-s", type=float, default=0.2)
    parser.add_argument("--realtime-priority", type=int, default=0)
    args = parser.parse_args(argv)
    die_with_parent(args.parent_pid)
    prctl(PR_SET_TIMERSLACK, 1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the node ends us after its own clean-up
    channel = socket.socket(fileno=args.channel_fd)
    child = _Child(channel, args.parent_pid, args.report_period_s)
    try:
        from .config import EmulatorConfig
        from .robot import FriRobotEmulator

        fields = json.loads(args.config_json)
        for name, value in fields.items():
            if isinstance(value, list):
                fields[name] = tuple(value)
        emulator = FriRobotEmulator(EmulatorConfig(**fields))
    except Exception as exc:  # noqa: BLE001 - reported to the node, which refuses to start
        child.send(FATAL, f"{exc}")
        return 1
    child.emulator = emulator
    signal.signal(signal.SIGTERM, lambda signum, frame: emulator.stop_requested())
    sys.setswitchinterval(1e-4)
    scheduling = use_realtime_priority(args.realtime_priority, "emulator send loop: ", "its send period may slip")
    gc.collect()
    gc.freeze()
    gc.disable()
    child.send(ADDRESS, emulator.address)
    child.send(EVENT, scheduling)
    channel.setblocking(False)
    try:
        emulator.run(control=(channel, child.on_control), after_cycle=child.after_cycle)
    except BaseException:  # noqa: BLE001 - the node logs it and shuts down
        text = "FRI robot emulator loop failed:\n" + traceback.format_exc()
        print(text, file=sys.stderr, flush=True)
        channel.setblocking(True)
        channel.settimeout(1.0)
        child.send(FATAL, text)
        return 1
    finally:
        emulator.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
