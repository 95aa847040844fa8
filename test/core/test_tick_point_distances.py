"""The tick's reported distances (``ControllerTick.point_distances_m``, ``min_wall_distance_m``):
for each constrained point, the smallest signed distance of its sphere to the walls acting
on it (eq. 16's distance, minus the radius), inf for a point no wall acts on. Oracle: the
point's world position from pinocchio's frame placement and each wall's
``signed_distance_m``."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control.controller import EnergyAwareController
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.core

# the configuration's points (name: link, offset, radius), two of them moved off their
# link's origin and given a sphere
POINTS = {"link_2": ("link_2", [0.0, 0.0, 0.0], 0.0), "link_3": ("link_3", [0.0, 0.0, 0.0], 0.0),
          "link_4": ("link_4", [0.02, -0.03, 0.05], 0.04), "link_5": ("link_5", [0.0, 0.0, 0.0], 0.0),
          "link_6": ("link_6", [0.0, 0.0, 0.0], 0.0), "link_7": ("link_7", [0.0, 0.0, 0.0], 0.01),
          "flange": ("link_ee", [0.0, 0.0, 0.0], 0.0)}
ACTS = {"C1": ["link_4", "link_7"], "C2": ["link_4"], "C3": ["link_7", "link_2"]}   # none on the others


def controller(dynamics):
    overrides = {}
    for name in ("link_4", "link_7"):
        _, offset, radius = POINTS[name]
        overrides.update({f"points.{name}.offset_m": offset, f"points.{name}.radius_m": radius})
    overrides.update({f"walls.{wall}.points": names for wall, names in ACTS.items()})
    return EnergyAwareController(EnergyAwareController.from_yaml(IIWA_CONFIG, overrides=overrides,
                                                                 urdf_path=IIWA_URDF).config,
                                 dynamics=dynamics, urdf_path=IIWA_URDF)


@pytest.mark.parametrize("dynamics", ["auto", "pinocchio"])
def test_each_points_distance_is_its_nearest_acting_wall(dynamics):
    ctrl = controller(dynamics)
    model = ctrl.robot.model
    data = model.createData()
    walls = {wall.name: wall for wall in ctrl.walls}
    rng = np.random.default_rng(8)
    lower, upper = ctrl.robot.limits.lower_rad, ctrl.robot.limits.upper_rad
    for _ in range(8):
        q = rng.uniform(0.8 * lower, 0.8 * upper)
        pin.framesForwardKinematics(model, data, q)
        expected = []
        for name, (link, offset, radius) in POINTS.items():
            position = data.oMf[ctrl.robot.frame_id(link)].act(np.array(offset))
            acting = [walls[wall] for wall, names in ACTS.items() if name in names]
            expected.append(min((w.signed_distance_m(position, radius) for w in acting), default=np.inf))
        tick = ctrl.compute_checked(q, np.zeros(7), ctrl.ee_pose(q), 1.0, 0.001)
        np.testing.assert_allclose(tick.point_distances_m, expected, rtol=0.0, atol=1e-12)
        assert np.isinf(tick.point_distances_m[[1, 3, 4, 6]]).all()
        assert tick.min_wall_distance_m == pytest.approx(min(expected), abs=1e-12)
