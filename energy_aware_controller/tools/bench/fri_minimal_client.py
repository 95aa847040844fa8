"""The FRI benchmark's second floor: a minimal Python FRI client in its own process.

Answers the robot (emulator) sending to ``PORT`` on 127.0.0.1: in COMMANDING_ACTIVE
with TORQUE mode it parses the monitoring message, copies the measured positions into a
prepared command with zero torque and sends it; in the other states it sends what the
session state asks for (:func:`~..fri.commands.build_command`). No checks, no gravity, no
ROS: the missed replies and round trip this machine allows a Python client at all. Runs
until killed.

    python -m energy_aware_controller.tools.bench.fri_minimal_client PORT FRI_VERSION PRIORITY
"""
from __future__ import annotations

import argparse
import socket

from .measuring_process import freeze_gc, prepared_torque_command, reply_payload, use_fifo_priority


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("port", type=int, help="UDP port to answer on (127.0.0.1)")
    parser.add_argument("fri_version", choices=("1.15", "2.7"))
    parser.add_argument("priority", type=int, help="SCHED_FIFO priority (if allowed)")
    args = parser.parse_args()
    use_fifo_priority(args.priority)
    freeze_gc()
    from ...fri.schema import schema_for
    from ...fri.wire import unframe

    schema = schema_for(args.fri_version)
    framed = not schema.is_v1
    active = schema.enum_value("FRISessionState", "COMMANDING_ACTIVE")
    torque = schema.enum_value("ClientCommandMode", "TORQUE")
    monitoring = schema.monitoring_message()
    command = prepared_torque_command(schema)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", args.port))
    counter = 0
    while True:
        data, address = sock.recvfrom(65535)
        monitoring.ParseFromString(unframe(data) if framed else data)
        commanding = (monitoring.connectionInfo.sessionState == active
                      and monitoring.ipoData.clientCommandMode == torque)
        payload = reply_payload(schema, monitoring, command, counter, commanding,
                                monitoring.monitorData.measuredJointPosition.value)
        if payload is not None:
            sock.sendto(payload, address)
            counter = (counter + 1) % 2**32


if __name__ == "__main__":
    main()
