"""The walls' stiffness cap (control/loop_stability.py, cap 6) scales every active pair on a
joint whose share is below 1, however gentle: a pair 0.01 mm inside its zone (eq. (19)'s
slope below 1 N/m) loads the same joints as a steep one and gets the same factor
(test_wall_cap_joint_limit.py's oracle)."""
import numpy as np
import pytest

from energy_aware_controller.control.wall_pairs import PAIR_SIGNED
from energy_aware_controller.control.wall_potential import push_stiffness_n_per_m
from test_wall_cap_joint_limit import Oracle, assert_pairs_match, posture, tick_at
from test_loop_stability import controller_for

pytestmark = pytest.mark.core


def test_a_pair_just_inside_its_zone_is_capped_with_the_steep_ones():
    """The flange 8 mm above C3 (capped) and 0.01 mm inside C1's 50 mm zone."""
    wall_l = {"C1": 10.0, "C2": 10.0, "C3": 10.0}
    controller = controller_for(3)
    q = posture(controller, 0.5 - 0.04999, 0.108, [0.0, 0.6, 0.0, -1.6, 0.0, 1.0, 0.0])
    tick = tick_at(controller, q)
    walls, points = tick.contact_names
    record = tick.contact_table[points.index("flange"), walls.index("C1")]
    assert record[PAIR_SIGNED] == pytest.approx(0.04999, abs=1e-9)
    assert 0.0 < push_stiffness_n_per_m(0.04999, 0.05, 2.0, 10.0) < 1.0
    oracle = Oracle(controller, q, tick, wall_l)
    factors = assert_pairs_match(tick, oracle, wall_l)
    assert factors["flange", "C1"] == pytest.approx(factors["flange", "C3"], rel=1e-9)
    assert 0.1 < factors["flange", "C1"] < 0.9
    assert np.isfinite(tick.torque_nm).all()
