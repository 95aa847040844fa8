"""The in-process closed loop (sim/closed_loop.py) and the plant's side of a step
(sim/plant_stepper.py) on the MuJoCo arm: the same numbers as the loop written out by
hand, the command delay and the encoder in their places, inputs at their stamps."""
import numpy as np
import pytest

from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.description import iiwa7_urdf_path
from energy_aware_controller.sim.closed_loop import ClosedLoop
from energy_aware_controller.sim.command_delay import CommandDelay
from energy_aware_controller.sim.encoder_model import EncoderModel
from energy_aware_controller.sim.plant_stepper import PlantStepper
from energy_aware_controller.model.iiwa7 import IIWA7_START_POSE_RAD
from energy_aware_controller.sim.simulation import Simulation
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.integration

STEPS = 300


@pytest.fixture(scope="module")
def controller():
    return EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={"loop_delay_ticks": 2}, urdf_path=IIWA_URDF)


def _sim(controller):
    return Simulation.from_urdf(iiwa7_urdf_path(), joint_names=controller.joint_names)


def _goal(controller):
    start = controller.ee_pose(np.array(IIWA7_START_POSE_RAD))
    return type(start)(start.position_m + np.array([0.0, 0.1, -0.05]), start.rotation)


def by_hand(controller, delay_ticks, resolution_rad):
    """The loop written out: read, measure, answer, push through the delay, step."""
    sim = _sim(controller)
    sim.reset(IIWA7_START_POSE_RAD)
    loop = ControlLoop(controller)
    loop.set_goal(_goal(controller))
    fifo = CommandDelay(7, delay_ticks)
    encoder = EncoderModel(resolution_rad, sim.timestep_s) if resolution_rad else None
    torques, states = [], []
    for k in range(STEPS):
        q, dq = sim.q_rad, sim.qd_rad_per_s
        if encoder is not None:
            q, dq = encoder.measure(q)
        torque = loop.step(q, dq, k * sim.timestep_s).torque_nm
        sim.step(fifo.push(torque))
        torques.append(torque)
        states.append(np.concatenate([sim.q_rad, sim.qd_rad_per_s]))
    return np.array(torques), np.array(states)


@pytest.mark.parametrize("delay_ticks, resolution_rad", [(0, 0.0), (2, 0.0), (1, 2e-5)])
def test_the_closed_loop_gives_the_numbers_of_the_loop_written_out(controller, delay_ticks, resolution_rad):
    expected_torques, expected_states = by_hand(controller, delay_ticks, resolution_rad)
    sim = _sim(controller)
    loop = ControlLoop(controller)
    loop.set_goal(_goal(controller))
    encoder = EncoderModel(resolution_rad, sim.timestep_s) if resolution_rad else None
    closed = ClosedLoop(loop.step, PlantStepper(sim, delay_ticks), encoder)
    closed.reset(IIWA7_START_POSE_RAD)
    torques, states = [], []
    for k in range(STEPS):
        assert closed.time_s == k * sim.timestep_s
        tick = closed.step()
        assert tick.time_s == k * sim.timestep_s
        torques.append(tick.torque_nm)
        states.append(np.concatenate([sim.q_rad, sim.qd_rad_per_s]))
    np.testing.assert_array_equal(np.array(torques), expected_torques)
    np.testing.assert_array_equal(np.array(states), expected_states)


def test_shape_decides_what_is_sent_and_a_failing_control_leaves_the_plant_alone(controller):
    sim = _sim(controller)
    calls = []
    closed = ClosedLoop(lambda q, dq, t: controller.compute(q, dq, controller.ee_pose(q)), PlantStepper(sim))
    closed.reset(IIWA7_START_POSE_RAD)

    def zero(answer, time_s):
        calls.append(time_s)
        return np.zeros(7)
    tick = closed.step(zero)
    assert calls == [0.0] and not tick.torque_nm.any() and not sim.applied_torque_nm.any()

    def failing(q, dq, t):
        raise ValueError("no answer")
    closed.control = failing
    q_before = sim.q_rad.copy()
    with pytest.raises(ValueError, match="no answer"):
        closed.step()
    assert closed.plant.step_count == 1
    np.testing.assert_array_equal(sim.q_rad, q_before)


def test_inputs_act_from_the_first_step_at_or_after_their_stamp_and_reset_clears_them(controller):
    sim = _sim(controller)
    plant = PlantStepper(sim)
    plant.reset(IIWA7_START_POSE_RAD)
    torques = np.linspace(0.5, 3.5, 7)
    assert plant.inputs.add(plant.time_ns, 3 * plant.dt_ns, "joint_torques", values=torques)
    assert plant.inputs.add(plant.time_ns, 5 * plant.dt_ns, "wrench", "link_7", (0.0, 0.0, 5.0, 0.0, 0.0, 0.0))
    seen = []
    for _ in range(7):  # what acts in each step is set at its start: seen after it
        plant.step(np.zeros(7))
        seen.append((bool(sim.external_joint_torques_nm.any()), sim.external_wrench_bodies))
    assert seen == [(False, ())] * 3 + [(True, ())] * 2 + [(True, ("link_7",))] * 2
    np.testing.assert_array_equal(sim.external_joint_torques_nm, torques)
    assert plant.inputs.add(plant.time_ns, 100 * plant.dt_ns, "joint_torques", values=np.zeros(7))
    plant.reset(IIWA7_START_POSE_RAD)
    assert plant.step_count == 0 and len(plant.inputs) == 0 and sim.external_wrench_bodies == ()
