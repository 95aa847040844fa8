"""The FRI client core: UDP socket, session/quality tracking, reply in the cycle.

ROS-free. The ``fri_bridge`` node runs it in a process of its own
(:mod:`.process`), so that no other Python thread competes for its
interpreter; tests also run it in-process. One loop (:meth:`FriClient.run` in the
calling thread, or :meth:`FriClient.start` in a new one) blocks on the socket; for
every monitoring message it

1. takes the newest datagram waiting (after a stall of this process the older
   ones are only accounted, not answered), checks the source (a configured
   remote host/port only), parses it and checks what the reply needs (required
   fields, identifier, 7 positions; :mod:`..wire`), drops duplicates (same
   sequence counter as the previous one);
2. if the message is one to answer (``sequenceCounter % receiveMultiplier == 0``;
   0 or 1 = every message) builds the command for the session state from the
   **latest** torque command handed in with :meth:`set_torque_command` — it never
   waits for one (:mod:`.command_slot`) — and sends it at once. COMMANDING_ACTIVE / TORQUE fills a
   preallocated message (byte-identical to :func:`.commands.build_command`,
   tested); the other states use :func:`.commands.build_command`;
3. only then does the slower work, the sample first because the controller's next
   command depends on it: the 7-value check of every other field (a failing
   message is counted as bad and not published), velocity filter, the sample
   callback (the node publishes ``joint_states`` from it); then the guard's
   interval for the next cycle, log events, session/quality change events.

The overlay torque in COMMANDING_ACTIVE / TORQUE mode is::

    τ_FRI = guard(τ_cmd − g(q_measured))   if remove_gravity
    τ_FRI = guard(τ_cmd)                   otherwise

and zero (ramped by the guard's rate limit) while there is no command younger
than ``command_timeout_s`` or torques are disabled (:meth:`set_torque_enabled`,
the bridge's gravity-configuration check). Outside COMMANDING_ACTIVE the guard
is reset, so every new overlay starts from zero.

Commands reach the loop through a command slot (:mod:`.command_slot`):
:meth:`set_torque_command` / :meth:`set_torque_enabled` write the client's own slot;
in the bridge's client process the node writes a shared one instead and the loop
only reads it.

Turnaround = time from ``recvfrom`` returning to ``sendto`` returning, kept in a
1 µs histogram (whole run) for p50/p99.

The socket side (binding, the loop, ``busy_poll``) is :mod:`.client_socket_loop`.
"""
from __future__ import annotations

import socket
import threading
import time
from dataclasses import replace
from typing import Callable

import numpy as np

from ...errors import ConfigError, InputError
from .client_config import FriClientConfig
from .client_socket_loop import ClientSocketLoop
from .client_status import FriClientReport, FriClientStatus
from .command_slot import CommandSlot, SharedCommandSlot
from .commands import build_command, client_command_mode
from ..histogram import MicrosecondHistogram
from .robot_sample import RobotSample
from ..schema import FriSchema, schema_for
from .torque_guard import TorqueGuard, TorqueGuardConfig
from .velocity_filter import VelocityFilter
from ..wire import (COMMAND_MESSAGE_ID, NUMBER_OF_JOINTS, FramingError, check_joint_values, encode_command,
                    encode_payload, next_counter, parse_monitoring)

TURNAROUND_HISTOGRAM_US = 5_000  # the client's turnarounds above 5 ms land in the last bin (max stays exact)
REORDER_WINDOW = 100  # a sequence counter at most this far behind the last one counts as reordered


class FriClient(ClientSocketLoop):
    """See module docstring. ``gravity_nm(q)`` is required when ``remove_gravity``.

    Callbacks run in the loop's thread, after the reply is out: ``on_sample`` per
    answered-or-not monitoring message with measured positions, ``on_event(level,
    text)`` per log-worthy event (level "info", "warn" or "error"), ``on_poll()``
    after every datagram and every idle ``recvfrom`` time-out (~0.1 s).
    ``commands``: where the latest torque command is read from (default: a
    :class:`~.command_slot.CommandSlot` of its own, written by
    :meth:`set_torque_command`).
    """

    def __init__(self, config: FriClientConfig,
                 gravity_nm: Callable[[np.ndarray], np.ndarray] | None = None,
                 on_sample: Callable[[RobotSample], None] | None = None,
                 on_event: Callable[[str, str], None] | None = None,
                 on_poll: Callable[[], None] | None = None,
                 commands: CommandSlot | SharedCommandSlot | None = None):
        if config.remove_gravity and gravity_nm is None:
            raise ConfigError("remove_gravity is set but no gravity model was given")
        self.config = config
        self.schema: FriSchema = schema_for(config.fri_version)
        self._gravity_nm = gravity_nm
        self._on_sample = on_sample
        self._on_event = on_event or (lambda level, text: None)
        self._on_poll = on_poll or (lambda: None)
        self.commands = CommandSlot() if commands is None else commands
        self.guard = TorqueGuard(TorqueGuardConfig(tuple(config.torque_limit_nm), config.max_torque_rate_nm_per_s))
        self.velocity_filter = VelocityFilter(NUMBER_OF_JOINTS, config.velocity_cutoff_hz)
        self.turnaround = MicrosecondHistogram(TURNAROUND_HISTOGRAM_US)
        self.turnaround_cpu = MicrosecondHistogram(TURNAROUND_HISTOGRAM_US)  # CPU time of this thread, same window
        self.delivery = MicrosecondHistogram(TURNAROUND_HISTOGRAM_US)  # kernel arrival -> recvmsg returned
        self._sent_ns = 0
        self.status = FriClientStatus()
        self._summaries: tuple | None = None  # (monotonic s, turnaround, turnaround_cpu, delivery)
        self._states = self.schema.enums["FRISessionState"]
        self._torque_mode = self.schema.enum_value("ClientCommandMode", "TORQUE")
        self._active = self._states["COMMANDING_ACTIVE"]
        self._zeros = np.zeros(NUMBER_OF_JOINTS)
        self._events: list[tuple[str, str]] = []
        self._monitoring = self.schema.monitoring_message()
        self._scratch = self.schema.monitoring_message()
        self._active_command = self.schema.command_message()
        self._active_command.header.messageIdentifier = COMMAND_MESSAGE_ID
        self._active_command.commandData.jointPosition.value.extend([0.0] * NUMBER_OF_JOINTS)
        self._active_command.commandData.jointTorque.value.extend([0.0] * NUMBER_OF_JOINTS)
        self._sequence_counter = 0
        self._last_fresh_age_s = float("nan")
        self._last_robot_counter: int | None = None
        self._last_state: int | None = None
        self._last_quality: int | None = None
        self._last_rx_s = 0.0
        self._sock: socket.socket | None = None
        self._remote: tuple[str, int] | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    # --- inputs from the ROS side (any thread) ---

    def set_torque_command(self, torque_nm, now_s: float | None = None) -> None:
        """Hand in the controller's latest command (total joint torque, N m).

        Raises:
            InputError: wrong length / non-finite (counted; the previous one stays).
        """
        torque = self.guard.validate(torque_nm)  # counts it (report() copies the counts into status)
        self.commands.write(torque, time.monotonic() if now_s is None else now_s)

    def set_torque_enabled(self, enabled: bool, reason: str = "") -> None:
        """Allow non-zero overlay torques (the gravity-configuration check passed)."""
        if enabled != self.status.torque_enabled:
            self._on_event("info" if enabled else "warn",
                           "torque overlay enabled" if enabled else f"torque overlay disabled: {reason}")
        self.commands.set_torque_enabled(enabled)
        self.status.torque_enabled = bool(enabled)
        self.status.torque_disabled_reason = "" if enabled else reason

    def report(self, turnaround_age_s: float = 0.0, copy: bool = True) -> FriClientReport:
        """A copy of the status, the turnaround summaries and the guard's counters.

        The summaries (a pass over each histogram, too slow for every cycle) are
        recomputed only when the last ones are older than ``turnaround_age_s``.
        ``copy=False`` refers to the live status and counters instead (for a caller
        in the loop's thread that serialises the report at once).
        """
        now_s = time.monotonic()
        if self._summaries is None or now_s - self._summaries[0] >= turnaround_age_s \
                or (self._summaries[1].count == 0 and self.turnaround.count > 0):  # the first replies
            self._summaries = (now_s, self.turnaround.summary(), self.turnaround_cpu.summary(),
                               self.delivery.summary())
        status, guard = self.status, self.guard.counters
        status.counters.commands_received, status.counters.commands_rejected = guard.accepted, guard.rejected
        if copy:
            status, guard = replace(status, counters=replace(status.counters)), replace(guard)
        return FriClientReport(status=status, turnaround=self._summaries[1], turnaround_cpu=self._summaries[2],
                               delivery=self._summaries[3], guard=guard)

    # --- one datagram (public for tests and for custom loops) ---

    def handle_datagram(self, data: bytes, address: tuple[str, int], t_rx_ns: int | None = None,
                        cpu_rx_ns: int | None = None) -> bytes | None:
        """Process one datagram; returns the command bytes sent (None if nothing was sent).

        Before the reply only what the reply needs is checked (decodable, required
        fields, identifier, 7 measured / ipo positions); the 7-value check of every
        other field follows right after it: such a message is counted as bad and
        not published. Log events wait until the reply is out.
        """
        t_rx_ns = time.perf_counter_ns() if t_rx_ns is None else t_rx_ns
        cpu_rx_ns = time.thread_time_ns() if cpu_rx_ns is None else cpu_rx_ns
        counters = self.status.counters
        if self._remote is not None and (address[0] != self._remote[0] or
                                         (self._remote[1] and address[1] != self._remote[1])):
            counters.foreign_datagrams += 1
            return None
        monitoring = self._monitoring
        try:
            parse_monitoring(self.schema, data, monitoring)
        except InputError as exc:
            self._bad_datagram(f"bad datagram from {address[0]}:{address[1]}: {exc}", exc)
            return None
        counters.received += 1
        self._last_rx_s = time.monotonic()
        robot_counter = monitoring.header.sequenceCounter
        if robot_counter == self._last_robot_counter:
            counters.duplicates += 1
            return None
        if self._last_robot_counter is not None \
                and 0 < (self._last_robot_counter - robot_counter) % 2**32 <= REORDER_WINDOW:
            # an older message overtaken by a newer one (reordered on the network): its
            # positions are stale, so it is not answered (a jump back further than the
            # window is a robot that restarted its counter, and is followed)
            counters.reordered += 1
            return None
        events = self._events = []
        if self._last_robot_counter is not None:
            skipped = (robot_counter - self._last_robot_counter) % 2**32 - 1
            if 0 < skipped < 2**31:  # the robot's counter advances by one per message
                counters.counter_gaps += 1  # counted, not logged: loss is reported by the quality
        self._last_robot_counter = robot_counter

        connection = monitoring.connectionInfo  # unset fields read as IDLE / 0
        state = connection.sessionState
        multiplier = max(1, connection.receiveMultiplier)
        reply = robot_counter % multiplier == 0
        torque_active = state == self._active and monitoring.ipoData.clientCommandMode == self._torque_mode
        overlay = period_s = None
        payload = None
        try:
            if torque_active:
                q_values = monitoring.monitorData.measuredJointPosition.value
                if len(q_values) != NUMBER_OF_JOINTS:
                    raise InputError(f"monitorData.measuredJointPosition has {len(q_values)} joint values, "
                                     f"FRI needs exactly {NUMBER_OF_JOINTS}")
                q = np.fromiter(q_values, dtype=float, count=NUMBER_OF_JOINTS)
                period_s = max(connection.sendPeriod, 1) * multiplier / 1000.0
                overlay = self.guard.step(self._overlay_target(q), period_s)
                if reply:
                    payload = self._torque_command(monitoring, q_values, overlay)
            else:
                self.guard.reset()
                if reply:
                    command = build_command(self.schema, monitoring, self._sequence_counter, None,
                                            self.config.position_source)
                    payload = encode_command(command) if command is not None else None
        except InputError as exc:
            self._bad_datagram(f"cannot answer monitoring message {robot_counter}: {exc}")
            payload = None
        sent = None
        if payload is not None:
            destination = (self._remote[0], self._remote[1] or address[1]) if self._remote else address
            try:
                self._sock.sendto(payload, destination)
            except (OSError, AttributeError) as exc:
                counters.send_errors += 1
                self.status.last_error = f"send to {destination} failed: {exc}"
            else:
                self._sent_ns = time.perf_counter_ns()
                self.turnaround.add(self._sent_ns - t_rx_ns)
                self.turnaround_cpu.add(time.thread_time_ns() - cpu_rx_ns)
                self._sequence_counter = next_counter(self._sequence_counter)
                counters.replies_sent += 1
                sent = payload

        # after the reply, the sample first (the controller's next command depends on it),
        # then the bookkeeping
        if not self.status.connected:
            self.status.connected = True
            events.append(("info", f"monitoring messages from {address[0]}:{address[1]}"))
        try:
            check_joint_values(monitoring)
        except InputError as exc:
            self._emit(events)
            self._bad_datagram(f"bad datagram from {address[0]}:{address[1]}: {exc}")
            return sent
        quality = self._update_status(monitoring, state, multiplier)
        self._sample(monitoring, overlay, sent is not None)
        if period_s is not None:
            self.guard.prepare(period_s)  # the next step's interval
        self._emit(events)
        self._report_changes(state, quality)
        return sent

    def _emit(self, events: list[tuple[str, str]]) -> None:
        for level, text in events:
            self._on_event(level, text)

    def _bad_datagram(self, text: str, error: Exception | None = None) -> None:
        self.status.counters.bad_datagrams += 1
        if isinstance(error, FramingError):
            self.status.counters.framing_errors += 1
        self.status.last_error = text
        self._on_event("warn", text)

    def _torque_command(self, monitoring, q_values, overlay: list[float]) -> bytes:
        """COMMANDING_ACTIVE / TORQUE: fill the preallocated command (same bytes as
        :func:`~.commands.build_command` + :func:`~.wire.encode_command`, tested)."""
        command = self._active_command
        header = command.header
        header.sequenceCounter = self._sequence_counter
        header.reflectedSequenceCounter = monitoring.header.sequenceCounter
        positions = q_values
        if self.config.position_source == "ipo":
            ipo = monitoring.ipoData.jointPosition.value
            if len(ipo) == NUMBER_OF_JOINTS:
                positions = ipo
        data = command.commandData
        data.jointPosition.value[:] = positions  # 7 by construction (checked above)
        data.jointTorque.value[:] = overlay  # 7 finite floats from the guard
        return encode_payload(self.schema, command.SerializeToString())

    def _overlay_target(self, q: np.ndarray) -> np.ndarray:
        command = self.commands.read()
        age_s = time.monotonic() - command.received_s
        fresh = command.torque_nm is not None and age_s <= self.config.command_timeout_s
        if fresh != self.status.command_fresh:
            if not fresh:
                self.status.counters.command_timeouts += 1
                self.status.timeout_trip_age_s = age_s if command.torque_nm is not None else float("nan")
                self.status.timeout_last_fresh_age_s = self._last_fresh_age_s
                self._events.append(("warn", f"no effort command for {self.config.command_timeout_s} s "
                                             f"(the newest is {age_s:.4f} s old): sending zero overlay "
                                             "torque (robot holds against gravity)"))
            else:
                self._events.append(("info", "effort commands arriving"))
            self.status.command_fresh = fresh
        if fresh:
            self._last_fresh_age_s = age_s
        if not fresh or not command.torque_enabled:
            return self._zeros
        torque = command.torque_nm
        if self.config.remove_gravity:
            torque = torque - self._gravity_nm(q)
        return torque

    def _update_status(self, monitoring, state: int, multiplier: int) -> int:
        """The status fields from a valid monitoring message; returns its quality number."""
        schema = self.schema
        status = self.status
        connection = monitoring.connectionInfo
        quality = connection.quality if monitoring.HasField("connectionInfo") else 0
        status.session_state = schema.enum_name("FRISessionState", state)
        status.quality = schema.enum_name("FRIConnectionQuality", quality)
        status.send_period_ms = connection.sendPeriod
        status.receive_multiplier = multiplier
        if monitoring.HasField("robotInfo"):
            status.safety_state = schema.enum_name("SafetyState", monitoring.robotInfo.safetyState)
        status.client_command_mode = schema.enum_name("ClientCommandMode", client_command_mode(monitoring))
        return quality

    def _report_changes(self, state: int, quality: int) -> None:
        """Session changes and quality drops: counted and reported."""
        schema = self.schema
        status = self.status
        if self._last_state is not None and state != self._last_state:
            left_active = self._last_state == self._active
            level = "warn" if left_active or state == self._states["IDLE"] else "info"
            if left_active:
                status.counters.session_drops += 1
            self._on_event(level, f"session {schema.enum_name('FRISessionState', self._last_state)} -> "
                                  f"{status.session_state} (quality {status.quality}, safety {status.safety_state})")
        if self._last_quality is not None and quality < self._last_quality:
            status.counters.quality_drops += 1
            previous = schema.enum_name("FRIConnectionQuality", self._last_quality)
            self._on_event("warn", f"connection quality dropped {previous} -> {status.quality}")
        self._last_state, self._last_quality = state, quality

    def _sample(self, monitoring, overlay, replied: bool) -> None:
        """The velocity estimate and the sample callback (messages with measured positions)."""
        status = self.status
        monitor = monitoring.monitorData
        if not monitor.HasField("measuredJointPosition"):
            return
        q = np.asarray(monitor.measuredJointPosition.value, dtype=float)
        if monitor.HasField("timestamp"):
            robot_time_s = monitor.timestamp.sec + 1e-9 * monitor.timestamp.nanosec
        else:
            robot_time_s = time.monotonic()
        velocity = self.velocity_filter.update(q, robot_time_s)
        if self._on_sample is None:
            return
        self._on_sample(RobotSample(
            robot_time_s=robot_time_s,
            sequence_counter=monitoring.header.sequenceCounter,
            position_rad=q,
            velocity_rad_per_s=velocity,
            measured_torque_nm=(np.asarray(monitor.measuredTorque.value, dtype=float)
                                if monitor.HasField("measuredTorque") else None),
            external_torque_nm=(np.asarray(monitor.externalTorque.value, dtype=float)
                                if monitor.HasField("externalTorque") else None),
            session_state=status.session_state,
            quality=status.quality,
            overlay_torque_nm=None if overlay is None else np.asarray(overlay),
            replied=replied,
        ))
