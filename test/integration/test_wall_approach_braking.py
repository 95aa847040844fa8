"""The approach braking in front of the walls (control/field_damping.py) in the closed loop:
a safety Monte Carlo case with one tick of delay whose 129 N shove on link_7 (resistible:
holding the arm still against it takes 64 % of A2's torque limit) lets the compliant arm
fall towards C3 at ~2 m/s. Within C3's 5 cm zone the field cannot stop that within the
torque limits and the flange goes 16 mm behind the wall; braked from where the
deceleration still suffices, it stays in front of it."""
import pytest

from energy_aware_controller.tools.safety.case_runner import CaseRunner
from energy_aware_controller.tools.safety.case_sampling import make_case
from energy_aware_controller.tools.safety.run_settings import RunSettings

pytestmark = pytest.mark.integration

SEED = 20273  # goal beyond C1 at ~0.3 s; the shove on link_7 from 2.76 s, the fall onto C3 at ~3.2 s


def _run(**overrides):
    runner = CaseRunner(RunSettings(seconds=3.5, command_delay_ticks=1, controller_overrides=overrides))
    return runner.run(make_case(SEED, 6.0, runner.controller.ee_pose(runner.q_start_rad).rotation))


def test_a_fast_fall_onto_a_wall_is_braked_in_time():
    braked = _run()
    assert braked["shove_resistible"], braked["shove_holding_torque_over_limit"]
    assert max(braked["penetration_m"].values()) == 0.0, braked["penetration_m"]
    assert braked["clearance_m"]["C3"] > 0.005, braked["clearance_m"]  # in front of the saturation distance
    unbraked = _run(**{"wall_approach.deceleration_m_per_s2": 0.0})
    assert unbraked["shove_resistible"]
    assert unbraked["penetration_m"]["C3"] > 0.01, unbraked["penetration_m"]
