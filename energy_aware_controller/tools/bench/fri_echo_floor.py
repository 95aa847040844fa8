"""The FRI benchmark's first floor: a bare Python UDP echo in its own process.

Prints the port it listens on (127.0.0.1), then echoes the first 80 bytes of every
datagram back to its sender until it receives ``stop`` or nothing for 2 s, and prints
the JSON list of its turnarounds (``recvfrom`` returned → ``sendto`` returned, ns): the
cost of Python and the socket calls on this machine, without decoding, building or ROS.

    python -m energy_aware_controller.tools.bench.fri_echo_floor PRIORITY
"""
from __future__ import annotations

import argparse
import json
import socket
import time

from .measuring_process import freeze_gc, use_fifo_priority


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("priority", type=int, help="SCHED_FIFO priority (if allowed)")
    args = parser.parse_args()
    use_fifo_priority(args.priority)
    freeze_gc()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    print(sock.getsockname()[1], flush=True)
    samples = []
    while True:
        try:
            data, address = sock.recvfrom(65535)
        except socket.timeout:
            break
        t_rx = time.perf_counter_ns()
        if data == b"stop":
            break
        sock.sendto(data[:80], address)
        samples.append(time.perf_counter_ns() - t_rx)
    print(json.dumps(samples), flush=True)


if __name__ == "__main__":
    main()
