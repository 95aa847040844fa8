"""The power cap as a relaxation oscillator (control/loop_stability.py, cap 5): a safety
Monte Carlo case with one tick of delay whose goal lies beyond A6's limit field. With β
and the motion scale jumped at once to hold the power at P_max, A6 rings in its field
at ~55 Hz for the rest of the run; moved at ``power_cap_rate_per_s`` it settles."""
import pytest

from energy_aware_controller.tools.safety.case_runner import CaseRunner
from energy_aware_controller.tools.safety.case_sampling import make_case
from energy_aware_controller.tools.safety.run_settings import RunSettings

pytestmark = pytest.mark.integration

SEED = 20240  # goal at 0.43 s drives A6 into its limit field; the shove on link_4 starts at 2.66 s
A6 = 5


def _run(**overrides):
    runner = CaseRunner(RunSettings(seconds=2.6, command_delay_ticks=1, controller_overrides=overrides))
    return runner.run(make_case(SEED, 6.0, runner.controller.ee_pose(runner.q_start_rad).rotation))


def test_a_rate_limited_power_cap_leaves_the_joint_in_its_field_quiet():
    quiet = _run()
    assert quiet["joint_reversals_in_field"][A6] <= 4, quiet["joint_reversals_in_field"]
    ringing = _run(power_cap_rate_per_s=0.0)  # the cap at once (the scale's rise still limited)
    assert ringing["joint_reversals_in_field"][A6] > 50, ringing["joint_reversals_in_field"]
