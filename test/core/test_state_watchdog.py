"""The controller node's watchdog rules (control/node_policies/state_watchdog.py), without ROS."""
import pytest

from energy_aware_controller.control.node_policies.state_watchdog import goal_kept_after_stall, watchdog_period_s

pytestmark = pytest.mark.core


@pytest.mark.parametrize("timeout_s, period_s", [(0.05, 0.0125), (0.002, 0.001), (10.0, 0.1), (0.4, 0.1)])
def test_the_watchdog_looks_every_quarter_of_its_timeout_within_1_to_100_ms(timeout_s, period_s):
    assert watchdog_period_s(timeout_s) == pytest.approx(period_s)


@pytest.mark.parametrize("gap_s, moved_rad, kept", [
    (0.5, 0.0, True),      # a braked arm, a short stall
    (2.0, 0.01, True),     # at both bounds
    (2.001, 0.0, False),   # a longer stall
    (0.5, 0.0101, False),  # the arm moved
    (0.0, 0.0, False),     # no state time passed: a restart, not a stall
    (-1.0, 0.0, False),    # the state clock went back
])
def test_the_goal_is_kept_only_after_a_short_stall_of_an_arm_that_did_not_move(gap_s, moved_rad, kept):
    assert goal_kept_after_stall(gap_s, moved_rad, hold_timeout_s=2.0, tolerance_rad=0.01) is kept
