"""A goal step in the closed loop (control/tick_kernel.py, ``motion_torque_rise_nm_per_s``):
a safety Monte Carlo case with one tick of delay whose goal, 0.32 s in, is beyond E_max's
reach. Taken at once, the spring dumps E_max into the light wrist within ~20 ms: a torque
pulse on every joint (above 5 Hz: > 0.5 N m RMS on A1, A3, A4 over the first 2 s). Risen
at the limit, the pulse is gone."""
import pytest

from energy_aware_controller.tools.safety.case_runner import CaseRunner
from energy_aware_controller.tools.safety.case_sampling import make_case
from energy_aware_controller.tools.safety.run_settings import RunSettings

pytestmark = pytest.mark.integration

SEED = 20278  # goal "inside" at 0.32 s; the shove starts at 2.03 s, after this test's 2 s


def _run(**overrides):
    runner = CaseRunner(RunSettings(seconds=2.0, command_delay_ticks=1, controller_overrides=overrides))
    return runner.run(make_case(SEED, 6.0, runner.controller.ee_pose(runner.q_start_rad).rotation))


def test_a_goal_step_reaches_the_joints_without_a_torque_pulse():
    ramped = _run()
    assert max(ramped["joint_command_high_frequency_rms_nm"]) < 0.4, ramped["joint_command_high_frequency_rms_nm"]
    assert not any("commanded torque" in f for f in ramped["oscillation_failures"]), ramped["oscillation_failures"]
    pulse = _run(motion_torque_rise_nm_per_s=0.0)
    assert max(pulse["joint_command_high_frequency_rms_nm"]) > 0.6, pulse["joint_command_high_frequency_rms_nm"]
