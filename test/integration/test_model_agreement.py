"""One description, two engines: pinocchio and the MuJoCo plant agree (docs/robot_description.md §2).

The plant deliberately adds rotor inertia (armature) and joint damping; they are
removed before comparing.
"""
import mujoco
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.description import iiwa7_urdf_path
from energy_aware_controller.sim.mujoco_plant import PlantOptions, build_plant

pytestmark = pytest.mark.integration

LINKS = ["link_1", "link_2", "link_3", "link_4", "link_5", "link_6", "link_7", "link_ee"]


@pytest.fixture(scope="module")
def engines():
    options = PlantOptions()
    plant = build_plant(iiwa7_urdf_path(), options)
    model = pin.buildModelFromUrdf(str(iiwa7_urdf_path()))
    return plant, model, options


def test_plant_actuators_and_additions(engines):
    plant, _, options = engines
    assert plant.nu == 7 and plant.opt.timestep == pytest.approx(0.001)
    np.testing.assert_allclose(plant.actuator_ctrlrange[:, 1], [176, 176, 110, 110, 110, 40, 40])
    np.testing.assert_allclose(plant.dof_armature, options.armature_kgm2)
    np.testing.assert_allclose(plant.dof_damping, options.joint_damping_nms_per_rad)


@pytest.mark.parametrize("seed", range(5))
def test_kinematics_mass_matrix_and_gravity_agree(engines, seed):
    plant, model, options = engines
    rng = np.random.default_rng(seed)
    q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
    data = mujoco.MjData(plant)
    data.qpos[:] = q
    mujoco.mj_forward(plant, data)
    pdata = model.createData()
    pin.framesForwardKinematics(model, pdata, q)
    for link in LINKS:
        np.testing.assert_allclose(data.body(link).xpos, pdata.oMf[model.getFrameId(link)].translation,
                                   atol=1e-9)
        np.testing.assert_allclose(data.body(link).xmat.reshape(3, 3),
                                   pdata.oMf[model.getFrameId(link)].rotation, atol=1e-9)
    mass_mujoco = np.zeros((7, 7))
    mujoco.mj_fullM(plant, data, mass_mujoco)
    mass_mujoco -= np.diag(plant.dof_armature)
    mass_pinocchio = pin.crba(model, pdata, q)
    mass_pinocchio = np.triu(mass_pinocchio) + np.triu(mass_pinocchio, 1).T
    assert np.abs(mass_mujoco - mass_pinocchio).max() <= 1e-6 * np.abs(mass_pinocchio).max()
    gravity = pin.computeGeneralizedGravity(model, pdata, q)
    assert np.abs(data.qfrc_bias - gravity).max() <= 1e-6 * max(np.abs(gravity).max(), 1.0)


def test_payload_adds_its_weight(engines):
    _, model, _ = engines
    heavy = build_plant(iiwa7_urdf_path(), PlantOptions(payload_mass_kg=2.0, payload_com_in_flange_m=(0, 0, 0.1)))
    assert heavy.body("payload").mass[0] == pytest.approx(2.0)
    data = mujoco.MjData(heavy)
    q = np.array([0.0, 0.5, 0.0, -1.0, 0.0, 0.5, 0.0])
    data.qpos[:] = q
    mujoco.mj_forward(heavy, data)
    bare = pin.computeGeneralizedGravity(model, model.createData(), q)
    assert abs(data.qfrc_bias[1]) > abs(bare[1]) + 2.0 * 9.81 * 0.3
