"""The iiwa 7 R800 description against the data sheet (docs/robot_description.md)."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.model.robot_model import RobotModel
from energy_aware_controller.description import iiwa7_urdf_path
from helpers import panda_urdf

pytestmark = pytest.mark.core


@pytest.fixture(scope="module")
def iiwa():
    return RobotModel.from_urdf(iiwa7_urdf_path())


def test_flange_at_1266_mm_when_upright(iiwa):
    data = iiwa.model.createData()
    pin.framesForwardKinematics(iiwa.model, data, np.zeros(7))
    np.testing.assert_allclose(data.oMf[iiwa.frame_id("link_ee")].translation, [0, 0, 1.266], atol=1e-12)
    # characteristic lengths: base→A2 0.340, A2→A4 0.400, A4→A6 0.400 (z at q = 0)
    z = [data.oMf[iiwa.frame_id(f"link_{i}")].translation[2] for i in (2, 4, 6)]
    np.testing.assert_allclose(np.diff([0.0, *z]), [0.34, 0.40, 0.40], atol=1e-12)


def test_total_mass_23_9_kg(iiwa):
    assert sum(inertia.mass for inertia in iiwa.model.inertias) == pytest.approx(23.9, abs=1e-5)


def test_limits_are_the_data_sheet(iiwa):
    np.testing.assert_allclose(np.rad2deg(iiwa.limits.upper_rad), [170, 120, 170, 120, 170, 120, 175])
    np.testing.assert_allclose(-iiwa.limits.lower_rad, iiwa.limits.upper_rad)
    np.testing.assert_allclose(np.rad2deg(iiwa.limits.velocity_rad_per_s), [98, 98, 100, 130, 140, 180, 180])
    np.testing.assert_allclose(iiwa.limits.effort_nm, [176, 176, 110, 110, 110, 40, 40])
    assert iiwa.joint_names == ("A1", "A2", "A3", "A4", "A5", "A6", "A7")


def test_every_inertia_is_physical(iiwa):
    for inertia in list(iiwa.model.inertias)[1:]:
        eigenvalues = np.linalg.eigvalsh(inertia.inertia)
        assert eigenvalues.min() > 0
        assert 2 * eigenvalues.max() <= eigenvalues.sum() + 1e-12  # triangle inequality


def test_unknown_frame_named_in_error(iiwa):
    with pytest.raises(ConfigError, match="'link_9'.*link_7"):
        iiwa.frame_id("link_9")


def test_bad_files_and_locked_joints():
    with pytest.raises(ConfigError, match="not found"):
        RobotModel.from_urdf("/nonexistent.urdf")
    with pytest.raises(ConfigError, match="'finger'"):
        RobotModel.from_urdf(panda_urdf(), {"finger": 0.0})


def test_panda_with_fingers_locked_has_seven_joints():
    panda = RobotModel.from_urdf(panda_urdf(), {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
    assert panda.nq == 7
