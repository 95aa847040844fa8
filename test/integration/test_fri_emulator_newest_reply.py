"""The emulator steps its plant with the newest reply: the torque a client sends in
answer to message k is the torque message k + 1 reports as commanded (and applied).

The emulator computes each cycle ahead of its send slot, as soon as the reply to the
previous message has arrived (``FriRobotEmulator.run``); a loop that prepared the
cycle before that reply was read would report (and apply) the reply to k − 1 instead.
The client runs in a process of its own (no shared GIL) and marks every torque with the
sequence counter it answers.
"""
import json
import subprocess
import sys
import textwrap

import pytest

from energy_aware_controller.fri.emulator.config import EmulatorConfig
from energy_aware_controller.fri.emulator.robot import FriRobotEmulator

pytestmark = pytest.mark.integration

MARK_NM = 1e-5  # torque per unit of (answered sequence counter mod 1000): far below anything that moves the arm

CLIENT = textwrap.dedent("""
    import json, socket, sys, time
    from energy_aware_controller.fri.client.commands import build_command
    from energy_aware_controller.fri.schema import schema_for
    from energy_aware_controller.fri.wire import COMMAND_MESSAGE_ID, encode_payload, parse_monitoring
    schema = schema_for(sys.argv[1])
    active = schema.enum_value("FRISessionState", "COMMANDING_ACTIVE")
    mark_nm, wanted = float(sys.argv[2]), int(sys.argv[3])
    monitoring, command = schema.monitoring_message(), schema.command_message()
    command.header.messageIdentifier = COMMAND_MESSAGE_ID
    command.commandData.jointPosition.value.extend([0.0] * 7)
    command.commandData.jointTorque.value.extend([0.0] * 7)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(5.0)
    print(sock.getsockname()[1], flush=True)
    counter, seen = 0, []  # (sequence counter, reported commanded torque of A1) in COMMANDING_ACTIVE
    while len(seen) < wanted:
        data, address = sock.recvfrom(65536)
        parse_monitoring(schema, data, monitoring)
        sequence = monitoring.header.sequenceCounter
        if monitoring.connectionInfo.sessionState == active:
            seen.append((sequence, monitoring.monitorData.commandedTorque.value[0]))
            command.header.sequenceCounter = counter
            command.header.reflectedSequenceCounter = sequence
            command.commandData.jointPosition.value[:] = monitoring.ipoData.jointPosition.value
            command.commandData.jointTorque.value[:] = [(sequence % 1000) * mark_nm] * 7
            payload = encode_payload(schema, command.SerializeToString())
        else:
            reply = build_command(schema, monitoring, counter, None)
            payload = None if reply is None else encode_payload(schema, reply.SerializeToString())
        if payload is not None:
            sock.sendto(payload, address)
            counter += 1
    print(json.dumps(seen), flush=True)
""")


@pytest.mark.parametrize("version", ["1.15", "2.7"])
def test_each_message_reports_the_torque_of_the_reply_to_the_message_before(version):
    wanted = 600
    client = subprocess.Popen([sys.executable, "-c", CLIENT, version, str(MARK_NM), str(wanted)],
                              stdout=subprocess.PIPE, text=True, start_new_session=True)
    emulator = None
    try:
        port = int(client.stdout.readline())
        emulator = FriRobotEmulator(EmulatorConfig(fri_version=version, send_period_ms=2, client_port=port,
                                                   bind_port=0, reply_deadline_cycles=5))
        emulator.start()
        seen = json.loads(client.communicate(timeout=60)[0].splitlines()[-1])
    finally:
        if emulator is not None:
            emulator.close()
        if client.poll() is None:
            client.kill()
            client.wait(10)
    pairs = list(zip(seen, seen[1:]))[10:]  # the first commands of COMMANDING_ACTIVE are still arriving
    consecutive = [(before, after) for before, after in pairs if after[0] == (before[0] + 1) % 2**32]
    assert len(consecutive) > 0.9 * len(pairs), f"too few consecutive messages: {len(consecutive)} of {len(pairs)}"
    newest = sum(abs(after[1] - (before[0] % 1000) * MARK_NM) < 1e-9 for before, after in consecutive)
    # a reply that arrives later than the cycle's preparation acts a cycle later: rare at a
    # 2 ms period (the client answers within a fraction of a millisecond)
    assert newest >= 0.9 * len(consecutive), (
        f"only {newest} of {len(consecutive)} messages report the torque of the reply to the message before; "
        f"first pairs: {consecutive[:5]}")
