"""The tick time of a joint_states stamp (control/node_policies/state_time.py), without ROS,
and what it does to the loop when a stamping source starts its clock over."""
import numpy as np
import pytest

from energy_aware_controller.control import EnergyAwareController
from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.control.node_policies.controller_session import ControllerSession
from energy_aware_controller.control.node_policies.state_time import StateTime
from energy_aware_controller.config.node_parameters.controller import NODE_PARAMETERS
from energy_aware_controller.model.pose import Pose
from energy_aware_controller.model.robot_model import RobotModel
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.core

Q_START = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])
SETTINGS = {spec.name: spec.default for spec in NODE_PARAMETERS}  # watchdog 50 ms, goal hold 2 s


def never_read() -> int:
    raise AssertionError("the node clock was read for a stamped state")


def test_a_stamped_state_gives_its_stamp_and_never_reads_the_node_clock():
    clock = StateTime()
    assert clock.of(12, 500_000_000, never_read) == (12.5, 12, 500_000_000)
    assert clock.of(0, 1_000_000, never_read) == (0.001, 0, 1_000_000)


def test_unstamped_states_of_a_source_that_never_stamps_take_the_node_clock():
    clock = StateTime()
    assert clock.of(0, 0, lambda: 7_250_000_000) == (pytest.approx(7.25, abs=1e-12), 7, 250_000_000)
    assert clock.of(0, 0, lambda: 7_251_000_000) == (pytest.approx(7.251, abs=1e-12), 7, 251_000_000)


def test_a_zero_stamp_after_a_stamped_state_is_time_zero_not_the_node_clock():
    clock = StateTime()
    clock.of(4, 0, never_read)
    # the node clock under use_sim_time still reads the old run's last /clock
    assert clock.of(0, 0, lambda: 4_001_000_000) == (0.0, 0, 0)
    assert clock.of(0, 1_000_000, never_read) == (0.001, 0, 1_000_000)  # the new run goes on


@pytest.fixture(scope="module")
def controller():
    return EnergyAwareController.from_yaml(IIWA_CONFIG, urdf_path=IIWA_URDF)


def test_a_sim_restarted_at_time_zero_after_a_stall_reactivates_holding_its_pose(controller):
    """The old run: stamped states from 3 s on, a goal; the watchdog stops it. The new run's
    first state is stamped zero while the node clock (the old run's last /clock) reads just
    past the old run's last stamp: it must re-activate at the new pose, the goal dropped."""
    session = ControllerSession(ControlLoop(controller), dict(SETTINGS))
    clock = StateTime()
    q_moved = Q_START + 0.05
    wall_s = 0.0
    for k in range(100):
        stamp_s, _, _ = clock.of(3, k * 1_000_000, never_read)
        step = session.loop.step(q_moved, np.zeros(7), stamp_s)
        session.ticked(step, stamp_s, q_moved, wall_s, wall_s + 1e-4)
        session.tick_done(1e-4)
        wall_s += 1e-3
        if k == 10:
            session.loop.set_goal(Pose.from_position_quaternion([0.45, 0.1, 0.55], [0.0, 1.0, 0.0, 0.0]))
    assert session.watchdog(wall_s + 0.1)  # the old sim stopped
    old_last_clock_ns = 3_099_000_000 + 500_000
    stamp_s, _, _ = clock.of(0, 0, lambda: old_last_clock_ns)
    step = session.loop.step(Q_START, np.zeros(7), stamp_s)
    line = session.ticked(step, stamp_s, Q_START, wall_s + 1.0, wall_s + 1.0001)
    assert step.activated and not session.loop.has_user_goal
    pose = controller.ee_pose(Q_START)
    assert line.startswith(f"resuming: holding the current pose {np.round(pose.position_m, 4).tolist()} m")
    np.testing.assert_allclose(step.torque_nm, RobotModel.from_urdf(IIWA_URDF).gravity_torque_nm(Q_START),
                               atol=1e-6)  # the holding torque: no jump
