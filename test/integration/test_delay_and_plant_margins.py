"""No limit cycle on any joint: the core ControlLoop closing the MuJoCo plant in-process,
the command acting 0-3 ticks late, wrist rotor inertia 10x lighter and 10x heavier than
the sim's default, and with the encoder model. A 20 ms, 5 N m kick on the wrist at rest
must die out; the paper's gains (caps off) with 3 ticks of delay ring instead."""
import numpy as np
import pytest

from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.description import iiwa7_urdf_path
from energy_aware_controller.sim.command_delay import CommandDelay
from energy_aware_controller.sim.encoder_model import EncoderModel
from energy_aware_controller.sim.mujoco_plant import PlantOptions
from energy_aware_controller.model.iiwa7 import IIWA7_START_POSE_RAD
from energy_aware_controller.sim.simulation import Simulation
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.integration

DT_S = 0.001
DEFAULT_ARMATURE = PlantOptions().armature_kgm2


def kicked(delay: int, armature: float, encoder_rad: float = 0.0, seconds: float = 2.0, **overrides):
    """Joint velocities (T × 7) and commands after a kick on A7 at rest, 0.2 s in."""
    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={"loop_delay_ticks": delay, **overrides},
                                                 urdf_path=IIWA_URDF)
    sim = Simulation.from_urdf(iiwa7_urdf_path(), PlantOptions(armature_kgm2=armature),
                               joint_names=controller.joint_names)
    sim.reset(IIWA7_START_POSE_RAD)
    loop = ControlLoop(controller)
    fifo = CommandDelay(7, delay)
    encoder = EncoderModel(encoder_rad, DT_S) if encoder_rad else None
    steps = int(seconds / DT_S)
    velocity, command = np.empty((steps, 7)), np.empty((steps, 7))
    for k in range(steps):
        q, dq = sim.q_rad, sim.qd_rad_per_s
        if encoder is not None:
            q, dq = encoder.measure(q)
        torque = loop.step(q, dq, k * DT_S).torque_nm
        kick = np.zeros(7)
        if 0.2 <= k * DT_S < 0.22:
            kick[6] = 5.0
        sim.set_external_joint_torques(kick)
        sim.step(fifo.push(torque))
        velocity[k], command[k] = sim.qd_rad_per_s, torque
    return velocity, command


def decay(velocity: np.ndarray) -> tuple[float, float]:
    """RMS joint speed (rad/s) right after the kick (0.25-0.75 s) and over the last 0.5 s."""
    return float(np.sqrt(np.mean(velocity[250:750] ** 2))), float(np.sqrt(np.mean(velocity[-500:] ** 2)))


@pytest.mark.parametrize("armature", [DEFAULT_ARMATURE / 10, DEFAULT_ARMATURE, DEFAULT_ARMATURE * 10])
@pytest.mark.parametrize("delay", [0, 1, 2, 3])
def test_a_kick_dies_out_at_every_delay_and_rotor_inertia(delay, armature):
    velocity, command = kicked(delay, armature, seconds=4.0)
    after, last = decay(velocity)
    assert after > 0.02, "the kick did not move the wrist"
    # a limit cycle keeps its amplitude; the heaviest, most delayed case decays to ~0.3 % in 3.5 s
    assert last < 0.02 * after, f"RMS speed {after:.4f} rad/s after the kick, still {last:.5f} rad/s 3.5 s later"
    assert np.ptp(command[-500:], axis=0).max() < 0.05


@pytest.mark.parametrize("delay", [1, 3])
def test_a_kick_dies_out_with_the_encoder_model(delay):
    # 2^-21 of a turn: a 21-bit encoder at the link side (docs/plant_model.md)
    velocity, command = kicked(delay, DEFAULT_ARMATURE, encoder_rad=2 * np.pi / 2 ** 21, seconds=4.0)
    after, last = decay(velocity)
    # at rest the differenced velocity is quantisation noise (one count per ms reads as 3 mrad/s);
    # what must not be there is a swing that keeps its amplitude
    assert last < max(0.05 * after, 3e-3), (after, last)


def test_the_paper_gains_ring_with_three_ticks_of_delay():
    """The check can fail: without the caps the same kick with 3 ticks of delay turns into
    a sustained oscillation (B_init = 5 N m s/rad on the ~0.01 kg m² wrist)."""
    velocity, _ = kicked(3, DEFAULT_ARMATURE, seconds=4.0, stability_caps=False)
    after, last = decay(velocity)
    assert last > 0.5 * after and last > 0.1, (after, last)
