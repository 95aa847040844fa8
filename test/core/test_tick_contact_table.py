"""The tick's pair table is there exactly when a (point, wall) pair acts: ``contact_table``
is None when none does (ControllerTick's docstring), else the table, whose active
entries are the wall contacts."""
import numpy as np
import pytest

from energy_aware_controller.control.wall_pairs import PAIR_ACTIVE
from test_loop_stability import controller_for
from test_wall_cap_joint_limit import posture, tick_at

pytestmark = pytest.mark.core


@pytest.mark.parametrize("height_m, pairs", [(0.3, 0), (0.03, 1), (0.008, 2)])
def test_the_pair_table_is_there_when_a_pair_acts(height_m, pairs):
    """The flange above C3 (z = 0.1): out of every zone, then the flange alone, then the
    flange and link_7 in C3's 50 mm zone."""
    controller = controller_for(1)
    q = posture(controller, 0.35, 0.1 + height_m, [0.0, 0.6, 0.0, -1.6, 0.0, 1.0, 0.0])
    tick = tick_at(controller, q)
    assert len(tick.wall_contacts) == pairs
    if pairs == 0:
        assert tick.contact_table is None
        assert tick.min_wall_distance_m > 0.05
    else:
        table = tick.contact_table
        assert table is not None
        assert np.count_nonzero(table[:, :, PAIR_ACTIVE]) == pairs
        assert {(c.wall, c.point) for c in tick.wall_contacts} <= {("C3", "flange"), ("C3", "link_7")}
