"""A tool payload in the model: with the payload on the simulated arm and in the
controller's model the arm holds its pose in closed loop; left out of the model, it sags."""
import numpy as np
import pytest

from energy_aware_controller.control import EnergyAwareController
from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.description import iiwa7_urdf_path
from energy_aware_controller.sim.mujoco_plant import PlantOptions
from energy_aware_controller.model.iiwa7 import IIWA7_START_POSE_RAD
from energy_aware_controller.sim.simulation import Simulation
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.integration

PAYLOAD_KG = 2.0
PAYLOAD_COM_IN_FLANGE_M = (0.0, 0.0, 0.1)   # 0.1 m along the flange z axis
HOLD_S = 3.0
Q0 = np.array(IIWA7_START_POSE_RAD)


@pytest.fixture(scope="module")
def loaded_sim():
    return Simulation.from_urdf(iiwa7_urdf_path(), PlantOptions(
        payload_mass_kg=PAYLOAD_KG, payload_com_in_flange_m=PAYLOAD_COM_IN_FLANGE_M))


def controller_with_payload(mass_kg):
    overrides = {"payload.mass_kg": mass_kg, "payload.com_in_ee_m": list(PAYLOAD_COM_IN_FLANGE_M)}
    return EnergyAwareController.from_yaml(IIWA_CONFIG, overrides=overrides, urdf_path=IIWA_URDF)


def hold(sim, controller, seconds=HOLD_S):
    """Closed loop at the start pose with no goal (hold): flange drift over time (m)."""
    sim.reset(Q0)
    loop = ControlLoop(controller)
    start = sim.body_position_m("link_ee")
    drift = []
    for _ in range(int(round(seconds / sim.timestep_s))):
        step = loop.step(sim.q_rad, sim.qd_rad_per_s, sim.time_s)
        assert np.all(np.isfinite(step.torque_nm))
        sim.step(step.torque_nm)
        drift.append(np.linalg.norm(sim.body_position_m("link_ee") - start))
    return np.array(drift)


def test_controller_gravity_with_payload_matches_the_loaded_plant(loaded_sim):
    """Oracle: MuJoCo's bias force at rest on the loaded plant is its gravity torque (this
    caught the plant placing the payload's COM at twice the offset)."""
    controller = controller_with_payload(PAYLOAD_KG)
    loaded_sim.reset(Q0)
    dofs = [loaded_sim.model.joint(name).dofadr[0] for name in loaded_sim.joint_names]
    mujoco_gravity = loaded_sim.data.qfrc_bias[dofs]
    tick = controller.compute(Q0, np.zeros(7), controller.ee_pose(Q0))
    np.testing.assert_allclose(tick.gravity_torque_nm, mujoco_gravity, atol=1e-6)
    bare = EnergyAwareController.from_yaml(IIWA_CONFIG, urdf_path=IIWA_URDF)
    difference = tick.gravity_torque_nm - bare.compute(Q0, np.zeros(7), bare.ee_pose(Q0)).gravity_torque_nm
    assert np.abs(difference).max() > 5.0  # 2 kg on a ~0.5 m arm: the payload is not negligible


def test_arm_holds_its_pose_with_the_payload_in_the_model(loaded_sim):
    drift = hold(loaded_sim, controller_with_payload(PAYLOAD_KG))
    assert drift.max() < 0.002, f"flange drifted {1000 * drift.max():.2f} mm with the payload modelled"


def test_arm_sags_when_the_controller_is_not_told(loaded_sim):
    drift = hold(loaded_sim, controller_with_payload(0.0))
    # ≈ m g / K_t = 19.6 N / 2000 N/m ≈ 10 mm, plus the tilt from the payload's moment
    assert drift[-1] > 0.005, f"only {1000 * drift[-1]:.2f} mm sag without the payload in the model"
