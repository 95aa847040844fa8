"""The emulator's monitoring message (step 5 of its cycle): filled from the robot's state, encoded for
the wire and sent."""
from __future__ import annotations

import time

from ..wire import MONITORING_MESSAGE_ID, NUMBER_OF_JOINTS, encode_monitoring, encode_payload, next_counter


SENT_HISTORY = 256  # monitoring messages remembered for judging the replies that reflect them


class MonitoringSender:
    """The monitoring message of :class:`.robot.FriRobotEmulator`: built once, refilled and sent every cycle."""

    def _monitoring_template(self):
        """The monitoring message, built once: every cycle only refills its values (a new
        message per cycle costs this process a good share of its period)."""
        schema = self.schema
        message = schema.monitoring_message()
        message.header.messageIdentifier = MONITORING_MESSAGE_ID
        info = message.robotInfo
        info.numberOfJoints = NUMBER_OF_JOINTS
        info.driveState.extend([0] * NUMBER_OF_JOINTS)
        info.operationMode = schema.enum_value("OperationMode", "TEST_MODE_1")
        info.controlMode = schema.enum_value("ControlMode", "JOINT_IMPEDANCE_CONTROLMODE")
        monitor = message.monitorData
        joint_arrays = [monitor.measuredJointPosition, monitor.measuredTorque, monitor.commandedTorque,
                        monitor.externalTorque]
        if schema.is_v1:
            joint_arrays.append(monitor.commandedJointPosition)
        for values in joint_arrays:
            values.value.extend([0.0] * NUMBER_OF_JOINTS)
        connection = message.connectionInfo
        connection.sendPeriod = int(self.config.send_period_ms)
        connection.receiveMultiplier = self._multiplier
        ipo = message.ipoData
        ipo.clientCommandMode = self._mode
        ipo.overlayType = schema.enum_value("OverlayType", "JOINT")
        ipo.trackingPerformance = 1.0
        return message

    def _build_monitoring(self) -> None:
        """Step 5's message, serialised (``self._prepared``; None when the loss
        impairment drops it): everything but the ``sendto``."""
        schema = self.schema
        message = self._monitoring
        self._sequence = next_counter(self._sequence)
        header = message.header
        header.sequenceCounter = self._sequence
        header.reflectedSequenceCounter = self._reflected
        info = message.robotInfo
        info.safetyState = schema.enum_value("SafetyState", self._safety)
        drive = "ACTIVE" if self._safety == "NORMAL_OPERATION" else "OFF"
        info.driveState[:] = [schema.enum_value("DriveState", drive)] * NUMBER_OF_JOINTS
        monitor = message.monitorData
        monitor.measuredJointPosition.value[:] = self.sim.q_rad.tolist()
        monitor.measuredTorque.value[:] = self._tau_drive.tolist()
        if schema.is_v1:
            monitor.commandedJointPosition.value[:] = self._q_cmd.tolist()
        monitor.commandedTorque.value[:] = self._tau_cmd.tolist()
        monitor.externalTorque.value[:] = self._external_torque.tolist()
        monitor.timestamp.sec = int(self._sim_time_s)
        monitor.timestamp.nanosec = int(round((self._sim_time_s % 1.0) * 1e9)) % 1_000_000_000
        connection = message.connectionInfo
        connection.sessionState = self._state
        connection.quality = schema.enum_value("FRIConnectionQuality", self.status.quality)
        ipo = message.ipoData
        if self._state in self._commanding_states:
            ipo.jointPosition.value[:] = self._q_hold.tolist()  # the planned path, not the client's command
        else:
            ipo.ClearField("jointPosition")  # only in the commanding states (docs/fri_protocol.md)
        if self._monitoring_checked:
            payload = encode_payload(schema, message.SerializeToString())
        else:  # the wire checks once, on the first message (the rest differ only in values)
            payload = encode_monitoring(message)
            self._monitoring_checked = True

        self.status.sequence_counter = self._sequence
        self._sent_state[self._sequence] = self._state
        self._sent_state.pop((self._sequence - SENT_HISTORY) % 2**32, None)
        self.status.safety_state = self._safety
        expects_reply = self._state != self._states["IDLE"] and self._sequence % self._multiplier == 0
        self._newest_answered = False
        counters = self.status.counters
        if self._loss and self._rng.random() < self._loss:
            counters.monitoring_dropped += 1
            if expects_reply:  # dropped by the impairment: its reply is missed for sure
                counters.missed_replies += 1
                self._window.append(False)
            self._prepared = None
            return
        self._prepared = (payload, expects_reply)

    def _transmit(self) -> None:
        """Send the prepared datagram (the deadline of its reply runs from here)."""
        prepared, self._prepared = self._prepared, None
        if prepared is None:
            return
        payload, expects_reply = prepared
        counters = self.status.counters
        copies = 2 if self._duplicate and self._rng.random() < self._duplicate else 1
        sent_ns = None
        for copy in range(copies):
            # the deadline runs from the sendto of the first copy: a reply can arrive
            # before sendto returns (it wakes the client, which may run first)
            before_ns = time.time_ns()
            if copy == 0:
                self._send_monotonic_ns = time.monotonic_ns()
            try:
                self._sock.sendto(payload, self._client)
            except OSError as exc:  # nobody listening yet (ICMP refused) and the like
                self.status.last_error = f"send to {self._client} failed: {exc}"
                break
            if copy == 0:
                sent_ns = before_ns
            else:
                counters.monitoring_duplicated += 1
            counters.monitoring_sent += 1
        if expects_reply:
            self._outstanding[self._sequence] = time.time_ns() if sent_ns is None else sent_ns
