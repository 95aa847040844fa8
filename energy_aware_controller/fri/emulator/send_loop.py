"""The emulator's send loop: one robot cycle per send slot of the monotonic clock, prepared ahead
of the slot, the sockets served while it waits."""
from __future__ import annotations

import select
import time

from ..receive_timestamps import receive_with_timestamp


PREPARE_MARGIN_S = 0.0003  # a cycle without a reply to the newest message is prepared this long before its slot


class SendLoop:
    """The timing of :class:`.robot.FriRobotEmulator`: its cycle on the grid of send slots."""

    def run(self, control=None, after_cycle=None) -> None:
        """The robot's cycle until ``stop()``, on a fixed grid of send slots of the
        monotonic clock (one every send period from the start).

        Each cycle is computed ahead of its slot and only sent at it: steps 1–4 and
        the message of step 5 (:meth:`_prepare_cycle`) run as soon as the reply to the
        newest message has arrived, or ``PREPARE_MARGIN_S`` before the slot without
        one; at the slot the ready datagram leaves (:meth:`_transmit`). What a
        message carries is what it carried when the cycle ran at the slot: the
        plant was advanced with the newest reply's command either way. A reply that
        arrives less than the margin before the slot acts from the next cycle on
        (as one arriving after the slot did), and still counts as in time if it
        met its deadline. Why: the cycle's work (~0.1–0.5 ms in Python, more when
        caches went cold during the wait) then does not delay the send.

        A slot's message leaves as soon as its time has come; one that leaves more
        than half a period after its slot is late (``pacing.late``). When the loop
        finds itself past the half of the next slot (this process was not scheduled),
        it skips to the next slot still ahead — no catch-up burst: a burst would
        advance the plant several periods faster than the client can see and answer,
        i.e. with torques older in simulated time than a real robot, which is never
        late, ever applies; the simulated time lags the wall clock instead
        (``overruns``, ``pacing.skipped``).

        ``control``: ``(socket, handler)`` watched besides the UDP socket (the
        emulator process's channel); ``after_cycle()`` runs after each send.
        """
        self._running.set()
        period_ns = int(round(self._period_s * 1e9))
        half_ns = period_ns // 2
        margin_ns = min(int(PREPARE_MARGIN_S * 1e9), half_ns)
        watched = [self._sock] if control is None else [self._sock, control[0]]
        pacing = self.pacing
        slot_ns = time.monotonic_ns()
        pacing.start()
        while self._running.is_set():
            self._wait(watched, control, slot_ns - margin_ns, until_answered=True)
            self._drain()
            try:
                with self._lock:
                    self._prepare_cycle()
            except Exception as exc:  # keep playing the robot; report
                self.status.last_error = f"emulator cycle failed: {exc!r}"
                self._prepared = None
            self._wait(watched, control, slot_ns, until_answered=False)
            self._send_monotonic_ns = 0
            try:
                with self._lock:
                    self._transmit()
            except Exception as exc:
                self.status.last_error = f"emulator send failed: {exc!r}"
            pacing.sent(slot_ns, self._send_monotonic_ns or time.monotonic_ns())
            if after_cycle is not None:
                after_cycle()
            slot_ns += period_ns
            late_ns = time.monotonic_ns() - slot_ns
            if late_ns > half_ns:
                skipped = late_ns // period_ns + (late_ns % period_ns > half_ns)
                self.status.counters.overruns += 1
                pacing.skipped += int(skipped)
                slot_ns += int(skipped) * period_ns

    def _wait(self, watched, control, until_ns: int, until_answered: bool) -> None:
        """Serve the sockets until ``until_ns`` (monotonic); with ``until_answered``
        also return once a reply to the newest message has been read."""
        while not (until_answered and self._newest_answered):
            wait_ns = until_ns - time.monotonic_ns()
            if wait_ns <= 0:
                return
            readable, _, _ = select.select(watched, [], [], wait_ns / 1e9)
            if self._sock in readable:
                self._drain()
            if control is not None and control[0] in readable:
                control[1]()

    def _drain(self) -> None:
        self._drained_until_ns = time.time_ns()
        while True:
            try:
                data, _, arrival_ns = receive_with_timestamp(self._sock)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self.status.last_error = f"receive failed: {exc}"
                return
            self.receive_command(data, arrival_ns=arrival_ns)
