"""The FRI client process: ``python -m energy_aware_controller.fri.client.process_main``.

Started only by :class:`~.client_process.FriClientProcess` (the ``fri_bridge``
node), never by hand. It runs :class:`~.client.FriClient`'s loop in its main
thread — the only Python thread of this interpreter, so the reply to a
monitoring message never waits for another thread's GIL — and

* reads the latest torque command from the shared command slot
  (:class:`~.command_slot.SharedCommandSlot`, file descriptor ``--command-fd``);
* sends every sample, event and, every ``--report-period-s``, a report to the node
  over the channel (``--channel-fd``, :mod:`.channel`), never blocking: a
  message that does not fit (the node stalled) is dropped and counted;
* starts with ``A`` (the bound address) or ``F`` (why it cannot start) and ends
  with ``F`` if the loop itself fails (the traceback, for the node's log).

Timing: with ``--realtime-priority`` > 0 the process asks for ``SCHED_FIFO`` at that
priority, so that no ordinary process preempts it between ``recvfrom`` and
``sendto`` (e.g. the peer its own ``sendto`` wakes up); without the permission
(``CAP_SYS_NICE`` or an ``rtprio`` limit) it runs normally and says so. Python's
cyclic garbage collector is taken off the reply path: everything built during
start-up is frozen (``gc.freeze``: a full collection of the start-up heap would take
tens of milliseconds), automatic collection is off, and the few young objects are
collected after a reply, once a second (a short collection: there are few of them).

Lifetime: it dies with the node. SIGINT is ignored (a Ctrl-C or a test's SIGINT
to the process group reaches the node, which then ends this process); SIGTERM ends
the loop within 0.1 s; the kernel sends SIGKILL when the node's main thread ends
(``PR_SET_PDEATHSIG``, Linux), and a parent that went away anyhow (the process id
of the parent changed, or the channel is closed) also ends it.
"""
from __future__ import annotations

import argparse
import gc
import json
import signal
import socket
import sys
import time
import traceback

from . import channel as channel_messages
from ..child_side import PeriodicWork, die_with_parent
from ..realtime_priority import use_realtime_priority
from .client_config import FriClientConfig
from .fri_client import FriClient
from .channel import ProcessCounters
from .command_slot import SharedCommandSlot

SLOW_PERIOD_S = 1.0  # garbage collection and turnaround percentiles


class ChannelWriter:
    """The child's end of the channel: never blocks, counts what it had to drop."""

    def __init__(self, sock: socket.socket, parent_pid: int, report_period_s: float):
        self.sock = sock
        self.sock.setblocking(False)
        self.periodic = PeriodicWork(parent_pid, report_period_s, SLOW_PERIOD_S, self._parent_gone)
        self.counters = ProcessCounters()
        self.client: FriClient | None = None
        self.commands: SharedCommandSlot | None = None

    def send(self, message: bytes) -> bool:
        try:
            self.sock.send(message)
            return True
        except BlockingIOError:
            return False
        except OSError:  # the node closed its end: it is gone
            self._parent_gone()
            return False

    def sample(self, sample) -> None:
        if not self.send(channel_messages.pack_sample(sample)):
            self.counters.samples_dropped += 1

    def event(self, level: str, text: str) -> None:
        if not self.send(channel_messages.pack(channel_messages.EVENT, (level, text))):
            self.counters.events_dropped += 1

    def poll(self) -> None:
        """After every datagram and idle time-out: the periodic report, the parent check,
        once a second the garbage collection and fresh turnaround percentiles (each a
        few hundred µs on a cold CPU: not every report)."""
        now_s = time.monotonic()
        if not self.periodic.report_due(now_s):
            return
        self.counters.stale_command_reads = self.commands.stale_reads
        report = self.client.report(turnaround_age_s=SLOW_PERIOD_S)
        self.send(channel_messages.pack(channel_messages.REPORT, (report, self.counters)))
        self.periodic.collect_if_due(now_s)  # automatic collection is off (see module docstring)

    def _parent_gone(self) -> None:
        if self.client is not None:
            self.client.request_stop()


def parse_arguments(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description="FRI client process of the fri_bridge node (internal)")
    parser.add_argument("--config-json", required=True, help="FriClientConfig as a JSON object")
    parser.add_argument("--urdf", required=True, help="URDF for g(q)")
    parser.add_argument("--channel-fd", type=int, required=True)
    parser.add_argument("--command-fd", type=int, required=True)
    parser.add_argument("--parent-pid", type=int, required=True)
    parser.add_argument("--report-period-s", type=float, default=0.05)
    parser.add_argument("--realtime-priority", type=int, default=0, help="SCHED_FIFO priority; 0 = normal")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_arguments(argv)
    die_with_parent(args.parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the node ends us (SIGTERM) after its own clean-up
    writer = ChannelWriter(socket.socket(fileno=args.channel_fd), args.parent_pid, args.report_period_s)
    try:
        from ...model.robot_model import RobotModel
        from ..gravity import gravity_function

        fields = json.loads(args.config_json)
        fields["torque_limit_nm"] = tuple(fields["torque_limit_nm"])
        config = FriClientConfig(**fields)
        writer.commands = SharedCommandSlot.attach(args.command_fd)
        client = FriClient(config, gravity_nm=gravity_function(RobotModel.from_urdf(args.urdf)),
                           on_sample=writer.sample, on_event=writer.event, on_poll=writer.poll,
                           commands=writer.commands)
        writer.client = client
        signal.signal(signal.SIGTERM, lambda signum, frame: client.request_stop())
        address = client.open()
    except Exception as exc:  # noqa: BLE001 - reported to the node, which refuses to start
        writer.send(channel_messages.pack(channel_messages.FATAL, f"{exc}"))
        return 1
    scheduling = use_realtime_priority(args.realtime_priority, "", "replies may be late")
    gc.collect()
    gc.freeze()
    gc.disable()
    writer.send(channel_messages.pack(channel_messages.ADDRESS, address))
    writer.event(*scheduling)
    try:
        client.run()
    except BaseException:  # noqa: BLE001 - the node logs it and shuts down
        text = "FRI client loop failed:\n" + traceback.format_exc()
        print(text, file=sys.stderr, flush=True)
        writer.sock.setblocking(True)
        writer.sock.settimeout(1.0)
        writer.send(channel_messages.pack(channel_messages.FATAL, text))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
