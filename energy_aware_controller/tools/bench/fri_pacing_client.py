"""The pacing benchmark's torque client, in its own process (:mod:`.fri_pacing`).

Prints the port it listens on (127.0.0.1) and answers the emulator so that its session
reaches COMMANDING_ACTIVE and stays there: in that state a prepared command with the
commanded positions and zero torque, in the others what the state asks for
(:func:`~..fri.commands.build_command`). Commands come on the ``CONTROL`` file, one a
line: ``start`` begins noting the kernel's receive time stamps (ns) of the messages in
COMMANDING_ACTIVE, ``stop`` prints them as a JSON list and ends the process.

    python -m energy_aware_controller.tools.bench.fri_pacing_client CONTROL FRI_VERSION PRIORITY
"""
from __future__ import annotations

import argparse
import json
import os
import socket

from .measuring_process import freeze_gc, prepared_torque_command, reply_payload, use_fifo_priority


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("control", help="file the start/stop lines come from (e.g. /dev/fd/N of a pipe)")
    parser.add_argument("fri_version", choices=("1.15", "2.7"))
    parser.add_argument("priority", type=int, help="SCHED_FIFO priority (if allowed)")
    args = parser.parse_args()
    use_fifo_priority(args.priority)
    from ...fri.receive_timestamps import enable_receive_timestamps, receive_with_timestamp
    from ...fri.schema import schema_for
    from ...fri.wire import parse_monitoring

    schema = schema_for(args.fri_version)
    active = schema.enum_value("FRISessionState", "COMMANDING_ACTIVE")
    monitoring = schema.monitoring_message()
    command = prepared_torque_command(schema)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    enable_receive_timestamps(sock)
    sock.settimeout(0.2)
    print(sock.getsockname()[1], flush=True)
    freeze_gc()
    counter = 0
    arrivals = []  # kernel receive time stamps (ns) of messages in COMMANDING_ACTIVE, while recording
    recording = False
    control = open(args.control)
    os.set_blocking(control.fileno(), False)
    while True:
        try:
            data, address, arrival_ns = receive_with_timestamp(sock)
        except socket.timeout:
            data = None
        line = control.readline()
        if line.strip() == "start":
            recording, arrivals = True, []
        elif line.strip() == "stop":
            print(json.dumps(arrivals), flush=True)
            break
        if data is None:
            continue
        parse_monitoring(schema, data, monitoring)
        commanding = monitoring.connectionInfo.sessionState == active
        if commanding and recording:
            arrivals.append(arrival_ns)
        payload = reply_payload(schema, monitoring, command, counter, commanding,
                                monitoring.ipoData.jointPosition.value)
        if payload is not None:
            sock.sendto(payload, address)
            counter = (counter + 1) % 2**32


if __name__ == "__main__":
    main()
