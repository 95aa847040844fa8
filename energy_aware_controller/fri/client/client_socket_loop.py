"""The FRI client's socket side: binding, the receive loop in its thread, the newest of
the waiting datagrams, delivery and connection accounting.

``busy_poll``: the socket thread polls a non-blocking socket instead of sleeping in
``recvfrom``. It burns one CPU core but keeps the interpreter and caches hot, which
roughly halves the turnaround on a machine that idles between messages; meant for
a dedicated FRI PC, not for a shared one.
"""
from __future__ import annotations

import select
import socket
import threading
import time

from ...errors import ConfigError, InputError
from ..receive_timestamps import ANCILLARY_BYTES, arrival_ns, enable_receive_timestamps
from ..wire import parse_monitoring


class ClientSocketLoop:
    """The socket thread of :class:`.fri_client.FriClient`, which sets up the state
    these methods share with its datagram handling (:meth:`~.fri_client.FriClient.handle_datagram`)."""

    def open(self) -> tuple[str, int]:
        """Bind the socket; returns the bound address (port 0 picks a free one)."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        enable_receive_timestamps(sock)  # for the delivery latency (diagnostics only)
        try:
            sock.bind((self.config.bind_host, int(self.config.bind_port)))
        except OSError as exc:
            sock.close()
            raise ConfigError(f"cannot bind UDP {self.config.bind_host}:{self.config.bind_port}: {exc}") from None
        sock.settimeout(0.1)
        if self.config.remote_host:
            try:
                self._remote = (socket.gethostbyname(self.config.remote_host), int(self.config.remote_port))
            except OSError as exc:
                sock.close()
                raise ConfigError(f"cannot resolve remote_host {self.config.remote_host!r}: {exc}") from None
        self._sock = sock
        return sock.getsockname()

    def start(self) -> tuple[str, int]:
        """Run the loop in a new thread until :meth:`stop`; returns the bound address."""
        address = self.open() if self._sock is None else self._sock.getsockname()
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="fri_client", daemon=True)
        self._thread.start()
        return address

    def run(self) -> None:
        """Run the loop in the calling thread until :meth:`request_stop` (then close)."""
        if self._sock is None:
            self.open()
        try:
            self._loop()
        finally:
            self._sock.close()
            self._sock = None

    def request_stop(self) -> None:
        """End the loop within one ``recvfrom`` time-out (0.1 s); safe from a signal handler."""
        self._stop.set()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _loop(self) -> None:
        sock = self._sock
        self._poller = select.poll()
        self._poller.register(sock, select.POLLIN)
        busy = self.config.busy_poll
        if busy:
            sock.setblocking(False)
        idle_since = time.monotonic()
        while not self._stop.is_set():
            try:
                data, ancillary, _, address = sock.recvmsg(65535, ANCILLARY_BYTES)
            except (socket.timeout, BlockingIOError):
                if not busy:
                    self._check_connection()
                    self._poll()
                elif time.monotonic() - idle_since > 0.1:
                    self._check_connection()
                    self._poll()
                    idle_since = time.monotonic()
                continue
            except OSError:
                if self._stop.is_set():
                    break
                self.status.counters.internal_errors += 1
                time.sleep(0.01)
                continue
            received = (data, address, ancillary, time.perf_counter_ns(), time.thread_time_ns(), time.time_ns())
            data, address, ancillary, t_rx_ns, cpu_rx_ns, wall_rx_ns = self._newest(sock, received)
            try:
                if self.handle_datagram(data, address, t_rx_ns, cpu_rx_ns) is not None:
                    self._account_delivery(ancillary, wall_rx_ns, t_rx_ns)
            except Exception as exc:  # the loop must survive anything a datagram can do
                self._internal_error(f"internal error on datagram from {address}: {exc!r}")
            self._poll()
            idle_since = time.monotonic()

    def _poll(self) -> None:
        try:
            self._on_poll()
        except Exception as exc:  # noqa: BLE001 - a failing report must not end the replies
            self._internal_error(f"internal error in the poll callback: {exc!r}")

    def _internal_error(self, text: str) -> None:
        self.status.counters.internal_errors += 1
        self.status.last_error = text
        try:
            self._on_event("error", text)
        except Exception:  # noqa: BLE001
            pass

    def _newest(self, sock, received: tuple) -> tuple:
        """After a stall several datagrams may wait: answer only the newest monitoring
        message (the others are stale; their replies would carry stale positions).
        The older ones are still accounted: bad ones as bad, repeats as duplicates,
        the rest as ``stale_skipped``. ``received`` and the result: (data, address,
        ancillary data, perf_counter_ns, thread_time_ns, time_ns) of the datagram."""
        poller = self._poller
        while poller.poll(0):
            try:
                newer, ancillary, _, newer_address = sock.recvmsg(65535, ANCILLARY_BYTES)
            except (BlockingIOError, InterruptedError, socket.timeout):
                break
            except OSError:
                break
            self._account_skipped(received[0], received[1], newer)
            received = (newer, newer_address, ancillary, time.perf_counter_ns(), time.thread_time_ns(),
                        time.time_ns())
        return received

    def _account_delivery(self, ancillary, wall_rx_ns: int, t_rx_ns: int) -> None:
        """After a reply: how long the datagram waited in the kernel before this loop got
        it (``delivery``: this host's scheduling, not this code), and whether the reply
        left more than one send period after the datagram arrived (``replies_over_period``: the
        ones the robot is likely to miss)."""
        arrived_ns = arrival_ns(ancillary)
        if arrived_ns is None:
            return
        waited_ns = wall_rx_ns - arrived_ns
        self.delivery.add(waited_ns)
        period_ns = max(self.status.send_period_ms, 1) * self.status.receive_multiplier * 1_000_000
        if waited_ns + (self._sent_ns - t_rx_ns) > period_ns:
            self.status.counters.replies_over_period += 1
            if waited_ns > period_ns // 2:
                self.status.counters.delivered_late += 1

    def _account_skipped(self, data: bytes, address, newer: bytes) -> None:
        counters = self.status.counters
        if data == newer:
            counters.duplicates += 1
            return
        try:
            message = parse_monitoring(self.schema, data, self._scratch)
        except InputError as exc:
            self._bad_datagram(f"bad datagram from {address[0]}:{address[1]}: {exc}", exc)
            return
        counters.received += 1
        if message.header.sequenceCounter == self._last_robot_counter:
            counters.duplicates += 1
        else:
            counters.stale_skipped += 1
            counter = message.header.sequenceCounter
            if self._last_robot_counter is None or 0 < (counter - self._last_robot_counter) % 2**32 < 2**31:
                self._last_robot_counter = counter  # seen, so no gap when the newer one is answered

    def _check_connection(self) -> None:
        if self.status.connected and time.monotonic() - self._last_rx_s > self.config.connection_timeout_s:
            self.status.connected = False
            self.status.session_state = "NO_CONNECTION"
            self._last_state = None
            self._last_robot_counter = None
            self.guard.reset()
            self.velocity_filter.reset()
            self._on_event("warn", f"no monitoring message for {self.config.connection_timeout_s} s: connection lost")
