"""The FRI client in its own process (no ROS): shared command slot, channel, lifetime.

The emulator runs in this process (a thread), the client loop in the child that
:class:`FriClientProcess` starts. Assertions are on states, counters and process
lifetimes, never on tight timings.
"""
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.model.robot_model import RobotModel
from energy_aware_controller.description import iiwa7_urdf_path
from energy_aware_controller.fri.client.client_config import FriClientConfig
from energy_aware_controller.fri.client.robot_sample import RobotSample
from energy_aware_controller.fri.client.channel import pack_sample, unpack
from energy_aware_controller.fri.client.process import FriClientProcess
from energy_aware_controller.fri.client.command_slot import SharedCommandSlot
from energy_aware_controller.fri.gravity import gravity_function
from energy_aware_controller.fri.emulator.config import EmulatorConfig
from energy_aware_controller.fri.emulator.robot import FriRobotEmulator
from helpers import pid_alive, wait_until

pytestmark = pytest.mark.integration

ROBOT = RobotModel.from_urdf(iiwa7_urdf_path())
URDF = str(iiwa7_urdf_path())


def _config(**kwargs) -> FriClientConfig:
    kwargs.setdefault("bind_port", 0)
    return FriClientConfig(torque_limit_nm=tuple(ROBOT.limits.effort_nm), bind_host="127.0.0.1", **kwargs)


# --- shared command slot ---

WRITER = textwrap.dedent("""
    import sys, time
    import numpy as np
    from energy_aware_controller.fri.client.command_slot import SharedCommandSlot
    slot = SharedCommandSlot.attach(int(sys.argv[1]))
    slot.set_torque_enabled(True)
    k = 0
    while True:  # until the test ends it
        k += 1
        slot.write(np.full(7, float(k)), float(k))  # every value of record k is k
""")


def test_shared_slot_reads_only_whole_records_from_another_process():
    slot = SharedCommandSlot.create()
    try:
        assert slot.read() == (None, 0.0, False)
        writer = subprocess.Popen([sys.executable, "-c", WRITER, str(slot.fileno())], pass_fds=(slot.fileno(),))
        torn = 0
        newest = 0.0
        seen = set()
        deadline = time.monotonic() + 60.0
        try:
            # read while the writer writes, until 1000 different records were seen mid-write
            while len(seen) < 1000 and time.monotonic() < deadline and writer.poll() is None:
                command = slot.read()
                if command.torque_nm is not None:
                    torn += not np.all(command.torque_nm == command.received_s)
                    assert command.received_s >= newest  # never an older record than one already seen
                    newest = command.received_s
                    seen.add(newest)
        finally:
            writer.kill()
            writer.wait(timeout=5)
        assert len(seen) >= 1000, f"only {len(seen)} records seen in 60 s"
        assert torn == 0
        final = slot.read()  # the writer was killed anywhere in a write: still a whole record
        assert final.received_s >= newest and np.all(final.torque_nm == final.received_s) and final.torque_enabled
    finally:
        slot.close()


# --- channel ---

def test_a_sample_crosses_the_channel_unchanged():
    sample = RobotSample(robot_time_s=12.25, sequence_counter=4_000_000_000, position_rad=np.arange(7.0),
                         velocity_rad_per_s=-np.arange(7.0), measured_torque_nm=np.full(7, 3.5),
                         external_torque_nm=None, session_state="COMMANDING_ACTIVE", quality="EXCELLENT",
                         overlay_torque_nm=np.full(7, -0.25), replied=True)
    kind, received = unpack(pack_sample(sample))
    assert kind == b"S"
    assert received.robot_time_s == sample.robot_time_s and received.sequence_counter == sample.sequence_counter
    for name in ("position_rad", "velocity_rad_per_s", "measured_torque_nm", "overlay_torque_nm"):
        np.testing.assert_array_equal(getattr(received, name), getattr(sample, name))
    assert received.external_torque_nm is None
    assert (received.session_state, received.quality, received.replied) == ("COMMANDING_ACTIVE", "EXCELLENT", True)


# --- the process against the emulator ---

class Bench:
    """A client process and an emulator, with a gravity-compensating "controller"."""

    def __init__(self, **emulator_kwargs):
        self.samples, self.events, self.exits = [], [], []
        self.process = FriClientProcess(_config(), URDF, on_sample=self.samples.append,
                                        on_event=lambda level, text: self.events.append((level, text)),
                                        on_exit=self.exits.append, report_period_s=0.02)
        self.port = self.process.start()[1]
        self.process.set_torque_enabled(True)
        emulator_kwargs.setdefault("send_period_ms", 2)
        emulator_kwargs.setdefault("reply_deadline_cycles", 10)
        emulator_kwargs.setdefault("bind_port", 0)
        self.emulator = FriRobotEmulator(EmulatorConfig(client_port=self.port, **emulator_kwargs))
        self.emulator.start()
        self.gravity_nm = gravity_function(ROBOT)
        self.extra_nm = np.zeros(7)

    def control(self, duration_s: float, until=None) -> bool:
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline:
            self.process.set_torque_command(self.gravity_nm(self.emulator.joint_position_rad()) + self.extra_nm)
            if until is not None and until():
                return True
            time.sleep(0.002)  # the controller's own period: the stimulus, not a wait for a condition
        return until is None

    def active(self) -> bool:
        return (self.emulator.status.session_state == "COMMANDING_ACTIVE"
                and self.process.report().status.session_state == "COMMANDING_ACTIVE")

    def close(self):
        self.emulator.close()
        self.process.stop()


@pytest.fixture
def bench():
    made = []

    def make(**kwargs):
        made.append(Bench(**kwargs))
        return made[-1]

    yield make
    for item in made:
        item.close()


def test_the_process_answers_with_the_latest_command(bench):
    rig = bench()
    pid = rig.process.pid
    assert rig.process.alive() and pid != os.getpid()
    assert rig.control(15.0, until=rig.active), (rig.emulator.status, rig.events)
    rig.extra_nm = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.4, -0.4])
    assert rig.control(10.0, until=lambda: np.allclose(rig.emulator.commanded_torque_nm(), rig.extra_nm, atol=0.05)), \
        rig.emulator.commanded_torque_nm()
    assert len(rig.samples) > 100 and rig.samples[-1].session_state == "COMMANDING_ACTIVE"
    np.testing.assert_allclose(rig.samples[-1].position_rad, rig.emulator.joint_position_rad(), atol=0.05)
    wait_until(lambda: rig.process.report().turnaround.count > 0, 3.0, "a measured turnaround")
    report = rig.process.report()
    assert report.status.counters.commands_received > 100 and report.status.counters.replies_sent > 100
    assert report.status.torque_enabled and report.status.command_fresh
    assert report.status.counters.internal_errors == 0
    assert any("overlay enabled" in text for _, text in rig.events)
    rig.process.stop()
    wait_until(lambda: not pid_alive(pid), 5.0, f"the stopped child {pid} to end")
    assert not rig.exits  # a stop is not an unexpected exit


def test_zero_overlay_without_fresh_commands(bench):
    rig = bench()
    rig.extra_nm = np.full(7, 0.3)
    assert rig.control(15.0, until=lambda: rig.active() and rig.emulator.commanded_torque_nm()[6] > 0.2)
    wait_until(lambda: not np.any(rig.emulator.commanded_torque_nm()), 3.0,  # no commands any more
               "the robot's applied torque to be zero")
    wait_until(lambda: rig.process.report().status.counters.command_timeouts >= 1, 3.0,
               "the child's command timeout")
    assert any("zero overlay torque" in text for _, text in rig.events)


def test_a_refused_command_keeps_the_previous_one(bench):
    rig = bench()
    with pytest.raises(Exception, match="not finite"):
        rig.process.set_torque_command([np.nan] * 7)
    with pytest.raises(Exception, match="6 values"):
        rig.process.set_torque_command([0.0] * 6)
    assert rig.process.report().status.counters.commands_rejected == 2
    assert rig.process.report().guard.rejected == 2


def test_a_child_that_cannot_start_says_why():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        process = FriClientProcess(_config(bind_port=taken.getsockname()[1]), URDF)
        with pytest.raises(ConfigError, match="cannot bind UDP"):
            process.start()
    assert process.pid is not None
    wait_until(lambda: not pid_alive(process.pid), 5.0, f"the child {process.pid} that could not bind to end")
    with pytest.raises(ConfigError, match="no_such.urdf"):
        FriClientProcess(_config(), "/nonexistent/no_such.urdf").start()


def test_a_child_that_dies_is_reported_not_lost(bench):
    rig = bench()
    pid = rig.process.pid
    os.kill(pid, signal.SIGKILL)
    wait_until(lambda: rig.exits, 5.0, "the child's exit to be reported")
    assert "ended unexpectedly" in rig.exits[0] and "SIGKILL" in rig.exits[0] and str(pid) in rig.exits[0]


PARENT = textwrap.dedent("""
    import sys, time
    from energy_aware_controller.model.robot_model import RobotModel
    from energy_aware_controller.description import iiwa7_urdf_path
    from energy_aware_controller.fri.client.client_config import FriClientConfig
    from energy_aware_controller.fri.client.process import FriClientProcess
    robot = RobotModel.from_urdf(iiwa7_urdf_path())
    process = FriClientProcess(FriClientConfig(torque_limit_nm=tuple(robot.limits.effort_nm),
                                               bind_host="127.0.0.1", bind_port=0), str(iiwa7_urdf_path()))
    process.start()
    print(process.pid, flush=True)
    time.sleep(60)  # a parent that lives on until the test kills it
""")


def test_the_child_dies_with_its_parent_even_on_sigkill():
    parent = subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True,
                              start_new_session=True)
    try:
        child = int(parent.stdout.readline())
        time.sleep(0.2)  # an observation window: the child runs on beside its parent
        assert pid_alive(child)
        os.kill(parent.pid, signal.SIGKILL)  # the parent only, not its group
        parent.wait(timeout=5)
        wait_until(lambda: not pid_alive(child), 5.0, f"FRI client process {child} to end with its parent")
    finally:
        if parent.poll() is None:
            os.killpg(parent.pid, signal.SIGKILL)
            parent.wait(timeout=5)
