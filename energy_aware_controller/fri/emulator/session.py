"""The emulator's FRI session state machine (steps 1–3 of its cycle): replies judged, connection
quality, session state."""
from __future__ import annotations

import numpy as np

from ..wire import NUMBER_OF_JOINTS
from .command_application import WRENCH_VALUES


QUALITY_THRESHOLDS = ((0.98, "EXCELLENT"), (0.80, "GOOD"), (0.50, "FAIR"))


class SessionMachine:
    """The session of :class:`.robot.FriRobotEmulator`: IDLE … COMMANDING_ACTIVE and back."""

    def _judge_reply(self) -> None:
        """Messages past their deadline without a reply count as missed (only those whose
        deadline passed before the socket was last read: a reply may still wait in it)."""
        self._cycle_index += 1
        latest_sent_ns = self._drained_until_ns - self._deadline_ns
        expired = [seq for seq, sent_ns in self._outstanding.items() if sent_ns < latest_sent_ns]
        for seq in expired:
            del self._outstanding[seq]
            self.status.counters.missed_replies += 1
            self._window.append(False)
        if len(self._window) > self.config.quality_window:
            del self._window[:len(self._window) - self.config.quality_window]

    def _quality(self) -> str:
        share = sum(self._window) / self.config.quality_window
        for threshold, name in QUALITY_THRESHOLDS:
            if share >= threshold:
                return name
        return "POOR"

    def _set_state(self, name: str, reason: str = "") -> None:
        self._state = self._states[name]
        self._state_since_s = self._sim_time_s
        if name in ("IDLE", "MONITORING_WAIT", "MONITORING_READY"):
            self._q_hold = self.sim.q_rad
            self._q_cmd = self._q_hold.copy()
            self._q_cmd_prev = None
            self._tau_cmd = np.zeros(NUMBER_OF_JOINTS)
            self._wrench_cmd = np.zeros(WRENCH_VALUES)
        if name in ("IDLE", "MONITORING_WAIT"):
            self._client_counter = None  # a restarted client is followed from here
        if name == "COMMANDING_WAIT":
            # the application's planned path starts (and, holding still, stays) here: the ipo
            # position; the first command's jump is judged from it
            self._q_hold = self.sim.q_rad
            self._q_cmd = self._q_hold.copy()
            self._q_cmd_prev = self._q_hold.copy()
            self._q_cmd_prev_cycle = self._sequence
            self._wait_valid = 0
        if name == "IDLE":
            self._window = []
            self._outstanding.clear()
        self._record_state(reason)

    def _record_state(self, reason: str = "") -> None:
        name = self.schema.enum_name("FRISessionState", self._state)
        self.status.session_state = name
        self.status.state_history.append((self._sim_time_s, name, reason))

    def _step_session(self) -> None:
        quality = self._quality()
        self.status.quality = quality
        good = quality in ("GOOD", "EXCELLENT")
        states = self._states
        state = self._state
        elapsed = self._sim_time_s - self._state_since_s
        if self._stop_request and self._safety == "NORMAL_OPERATION" and state != states["IDLE"]:
            self.status.counters.safety_stops += 1
            self._safety = "SAFETY_STOP_LEVEL_1"
            self.status.stop_reason = self._stop_request
            self._set_state("IDLE", self._stop_request)
            return
        self._stop_request = ""
        if state == states["IDLE"]:
            if self._safety == "NORMAL_OPERATION":
                self._set_state("MONITORING_WAIT", "session opened")
            return
        if state == states["MONITORING_WAIT"]:
            if good:
                self._set_state("MONITORING_READY", f"quality {quality}")
            return
        if not good:
            if state != states["MONITORING_READY"]:
                self.status.counters.overlay_aborts += 1
            self._set_state("MONITORING_WAIT", f"quality {quality}")
            return
        if state == states["MONITORING_READY"]:
            if self._commanding_enabled and elapsed >= self.config.commanding_delay_s:
                self._set_state("COMMANDING_WAIT", "overlay started")
            return
        if self._abort_request or not self._commanding_enabled:
            reason = self._abort_request or "overlay ended by the application"
            self._abort_request = ""
            self.status.counters.overlay_aborts += 1
            self._set_state("MONITORING_READY", reason)
            return
        if state == states["COMMANDING_WAIT"] and self._wait_valid >= self.config.commanding_wait_cycles:
            self._set_state("COMMANDING_ACTIVE", f"{self._wait_valid} valid commands")
