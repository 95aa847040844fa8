"""The emulator's side of the client's commands: impairments, decoding, the reply deadline and the
header and safety checks of every command."""
from __future__ import annotations

import time

import numpy as np

from ...errors import InputError
from ..wire import FramingError, decode_command
from .command_application import WRENCH_VALUES
from .monitoring import SENT_HISTORY


class CommandReception:
    """The commands :class:`.robot.FriRobotEmulator` receives: judged against the message they answer."""

    def receive_command(self, data: bytes, arrival_ns: int | None = None) -> None:
        """A datagram from the client (impairments applied here); ``arrival_ns``: when it
        arrived, ``time.time_ns()`` clock, default now."""
        counters = self.status.counters
        if self._loss and self._rng.random() < self._loss:
            counters.commands_dropped += 1
            self._lost_reply(data)
            return
        arrival_ns = time.time_ns() if arrival_ns is None else arrival_ns
        if self._delay_s > 0:  # the robot sees it delay_s later
            self._pending.append((arrival_ns + int(self._delay_s * 1e9), data))
            return
        self._process_command(data, arrival_ns)

    def _lost_reply(self, data: bytes) -> None:
        """A reply the impairment dropped is missed for sure (no later reply may cover it)."""
        try:
            reflected = decode_command(self.schema, data).header.reflectedSequenceCounter
        except InputError:
            return
        with self._lock:
            if self._outstanding.pop(reflected, None) is not None:
                self.status.counters.missed_replies += 1
                self._window.append(False)

    def _release_delayed(self) -> None:
        now_ns = time.time_ns()
        due = [item for item in self._pending if item[0] <= now_ns]
        self._pending = [item for item in self._pending if item[0] > now_ns]
        for arrival_ns, data in due:
            self._process_command(data, arrival_ns)

    def _process_command(self, data: bytes, arrival_ns: int) -> None:
        counters = self.status.counters
        try:
            command = decode_command(self.schema, data)
        except InputError as exc:
            counters.bad_commands += 1
            counters.framing_errors += isinstance(exc, FramingError)
            self.status.last_error = str(exc)
            return
        counters.commands_received += 1
        header = command.header
        self._reflected = header.sequenceCounter
        reflected = header.reflectedSequenceCounter
        answered_state = self._sent_state.get(reflected)
        if answered_state is None:  # reflects no message this robot sent lately
            counters.unknown_reflected += 1
            self.status.last_error = (f"command {header.sequenceCounter} reflects sequence counter {reflected}, "
                                      f"which none of the last {SENT_HISTORY} monitoring messages carried "
                                      f"(newest {self._sequence})")
            return
        if reflected == self._sequence:
            self._newest_answered = True
        if not self._client_counter_advances(header.sequenceCounter):
            self._outstanding.pop(reflected, None)  # answered wrongly: a missed reply
            counters.missed_replies += 1
            self._window.append(False)
            return
        sent_ns = self._outstanding.pop(reflected, None)
        if sent_ns is not None and arrival_ns - sent_ns <= self._deadline_ns:
            counters.timely_replies += 1
            self._window.append(True)
            self.latency.add(arrival_ns - sent_ns)
            # a client that skipped older waiting messages to answer this newer one in
            # time is keeping up: those whose deadline this reply still met count as
            # answered (the others are missed)
            for seq in [seq for seq in self._outstanding if seq < reflected]:
                superseded = arrival_ns - self._outstanding.pop(seq) <= self._deadline_ns
                counters.superseded_replies += superseded
                counters.missed_replies += not superseded
                self._window.append(superseded)
        elif sent_ns is not None:  # arrived after its deadline, before this emulator judged it
            counters.late_replies += 1
            counters.missed_replies += 1
            self._window.append(False)
        else:
            counters.late_replies += 1
        commanding = self._commanding_states
        if answered_state in commanding and self._state in commanding:
            self._check_command(command)
        elif self._state in commanding:
            # a reply to a message of a monitoring state, arriving after the switch: judged as
            # the monitoring reply it is (no command content is required of it)
            counters.monitoring_replies_after_switch += 1

    def _client_counter_advances(self, counter: int) -> bool:
        """The client's counter must advance with every command (gaps are lost replies)."""
        last = self._client_counter
        if last is not None and not 0 < (counter - last) % 2**32 < 2**31:
            self.status.counters.client_counter_stalls += 1
            self.status.last_error = (f"client sequence counter {counter} does not advance "
                                      f"(previous command carried {last})")
            return False
        self._client_counter = counter
        return True

    def _check_command(self, command) -> None:
        data = command.commandData
        missing = [name for name, needed in (("jointPosition", True), ("jointTorque", self._torque_mode),
                                             ("cartesianWrenchFeedForward", self._wrench_mode))
                   if needed and not data.HasField(name)]
        if missing:
            self._abort_request = "command without " + " / ".join(missing)
            return
        q_cmd = np.asarray(data.jointPosition.value, dtype=float)
        reflected = command.header.reflectedSequenceCounter
        if not np.all(np.isfinite(q_cmd)):
            self._stop_request = f"commanded position {q_cmd.tolist()} is not finite"
            return
        outside = np.flatnonzero((q_cmd < self._lower) | (q_cmd > self._upper))
        if outside.size:
            joint = int(outside[0])
            self._stop_request = (f"commanded position of A{joint + 1} {q_cmd[joint]:.4f} rad is outside "
                                  f"[{self._lower[joint]:.4f}, {self._upper[joint]:.4f}]")
            return
        if self._q_cmd_prev is not None:
            cycles = max(1, (reflected - self._q_cmd_prev_cycle) % 2**32)  # lost messages: more time passed
            step = np.abs(q_cmd - self._q_cmd_prev)
            limit = self._max_step_rad * cycles
            if np.any(step > limit):
                joint = int(np.argmax(step - limit))
                self._stop_request = (f"commanded position of A{joint + 1} jumped {step[joint]:.4f} rad in "
                                      f"{cycles} cycle(s) (limit {limit[joint]:.4f} rad)")
                return
        if self._torque_mode:
            tau = np.asarray(data.jointTorque.value, dtype=float)
            if not np.all(np.isfinite(tau)):
                self._stop_request = f"commanded torque {tau.tolist()} is not finite"
                return
            if self._state == self._states["COMMANDING_ACTIVE"]:
                self._tau_cmd = tau
                self._tau_cmd_cycle = self._cycle_index
        if self._wrench_mode:
            wrench = np.asarray(data.cartesianWrenchFeedForward.element, dtype=float)
            if wrench.shape != (WRENCH_VALUES,) or not np.all(np.isfinite(wrench)):
                self._stop_request = (f"commanded wrench {wrench.tolist()} is not {WRENCH_VALUES} finite values")
                return
            if self._state == self._states["COMMANDING_ACTIVE"]:
                self._wrench_cmd = wrench
                self._tau_cmd_cycle = self._cycle_index
        if 0 < (reflected - self._q_cmd_prev_cycle) % 2**32 < 2**31 or self._q_cmd_prev is None:
            self._q_cmd_prev = q_cmd
            self._q_cmd_prev_cycle = reflected
        if self._state == self._states["COMMANDING_ACTIVE"]:
            self._q_cmd = q_cmd
        else:
            self._wait_valid += 1
