"""A FRI client core and the MuJoCo robot emulator talking over UDP on 127.0.0.1, both in
this process (each in its own thread), for the integration tests of the FRI session.

``pair_factory`` is a fixture of the whole tier (``conftest.py``); a test module that
wants the short switch interval imports ``short_switch_interval`` (autouse there).
"""
import sys
import time

import numpy as np
import pytest

from energy_aware_controller.model.robot_model import RobotModel
from energy_aware_controller.description import iiwa7_urdf_path
from energy_aware_controller.fri.client.client_config import FriClientConfig
from energy_aware_controller.fri.client.fri_client import FriClient
from energy_aware_controller.fri.gravity import gravity_function
from energy_aware_controller.fri.emulator.config import EmulatorConfig
from energy_aware_controller.fri.emulator.robot import FriRobotEmulator

ROBOT = RobotModel.from_urdf(iiwa7_urdf_path())


@pytest.fixture(autouse=True)
def short_switch_interval():
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)  # the socket threads must not wait 5 ms for the GIL
    yield
    sys.setswitchinterval(old)


class Pair:
    """A started client and emulator; ``controller()`` plays a gravity-compensating controller."""

    def __init__(self, client_kwargs=None, **emulator_kwargs):
        self.events = []
        self.samples = []  # (sequence counter, replied, session state) of every monitoring message with positions
        self.gravity_nm = gravity_function(ROBOT)
        self.client = FriClient(
            FriClientConfig(torque_limit_nm=tuple(ROBOT.limits.effort_nm), bind_host="127.0.0.1",
                            bind_port=0, **(client_kwargs or {})),
            gravity_nm=gravity_function(ROBOT), on_event=lambda level, text: self.events.append((level, text)),
            on_sample=lambda sample: self.samples.append((sample.sequence_counter, sample.replied,
                                                          sample.session_state)))
        port = self.client.start()[1]
        self.client.set_torque_enabled(True)
        emulator_kwargs.setdefault("send_period_ms", 5)
        # a reply may be up to 10 periods late before it counts as missed: this process runs
        # both ends and shares the machine with other work; the strict default (1) is tested
        # on its own (test_fri_emulator.py)
        emulator_kwargs.setdefault("reply_deadline_cycles", 10)
        emulator_kwargs.setdefault("bind_port", 0)  # any free port: test sessions run side by side
        self.emulator = FriRobotEmulator(EmulatorConfig(client_port=port, **emulator_kwargs))
        self.emulator.start()
        self.extra_nm = np.zeros(7)

    def controller(self, duration_s, until=None):
        """Send g(q) + extra at ~500 Hz for ``duration_s`` or until ``until()`` holds."""
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline:
            q = self.emulator.joint_position_rad()
            self.client.set_torque_command(self.gravity_nm(q) + self.extra_nm)
            if until is not None and until():
                return True
            time.sleep(0.002)  # the controller's own period: the stimulus, not a wait for a condition
        return until is None

    def close(self):
        self.emulator.close()
        self.client.stop()


@pytest.fixture
def pair_factory():
    pairs = []

    def make(*args, **kwargs):
        pairs.append(Pair(*args, **kwargs))
        return pairs[-1]

    yield make
    for pair in pairs:
        pair.close()


def both_active(pair) -> bool:
    """Both ends of ``pair`` in COMMANDING_ACTIVE."""
    return (pair.emulator.status.session_state == "COMMANDING_ACTIVE"
            and pair.client.status.session_state == "COMMANDING_ACTIVE")
