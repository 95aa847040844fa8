"""The safety Monte Carlo with the real path's delay: commands applied a tick late (d = 1),
every joint's oscillation measured, each shove classed resistible or not from the
torques that hold the arm against it (docs/safety.md)."""
from dataclasses import replace

import numpy as np
import pytest

from energy_aware_controller.control import InputError
from energy_aware_controller.tools.safety.aggregate import aggregate
from energy_aware_controller.tools.safety.case_runner import CaseRunner, run_cases
from energy_aware_controller.tools.safety.case_sampling import Case, Shove, make_case
from energy_aware_controller.tools.safety.monte_carlo import DEFAULT_SEED
from energy_aware_controller.tools.safety.resistibility import (
    RESISTIBILITY_MARGIN, classify_shove, shove_holding_torque_nm)
from energy_aware_controller.tools.safety.run_settings import RunSettings

pytestmark = pytest.mark.integration

SEEDS = list(range(DEFAULT_SEED, DEFAULT_SEED + 3))
SECONDS = 3.0
SETTINGS = RunSettings(seconds=SECONDS, command_delay_ticks=1)
JOINTS = 7


# -- resistibility, on constructed cases ---------------------------------------------------------
LIMITS_NM = np.array([176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0])


def test_holding_torque_is_gravity_minus_the_jacobian_transpose_of_the_force():
    jacobian = np.zeros((3, JOINTS))
    jacobian[0, 1] = 0.5                     # x moves 0.5 m per rad of A2
    jacobian[2, 3] = -0.2                    # z moves -0.2 m per rad of A4
    gravity = np.arange(JOINTS, dtype=float)
    force = np.array([100.0, 0.0, 50.0])
    expected = gravity.copy()
    expected[1] -= 50.0
    expected[3] += 10.0
    np.testing.assert_allclose(shove_holding_torque_nm(jacobian, force, gravity), expected)


def test_a_shove_that_needs_more_torque_than_a_joint_has_is_irresistible():
    needs = np.zeros((3, JOINTS))
    needs[1, 5] = 39.0                       # A6 at 97.5 % of its 40 N m at one peak tick
    verdict = classify_shove(needs, LIMITS_NM)
    assert not verdict["resistible"]
    assert verdict["worst_joint"] == 5 and verdict["holding_torque_over_limit"] == pytest.approx(39.0 / 40.0)
    beyond = np.zeros((1, JOINTS))
    beyond[0, 0] = -200.0                    # more than A1 has at all
    assert not classify_shove(beyond, LIMITS_NM)["resistible"]


def test_a_shove_that_needs_less_is_resistible_within_the_margin():
    needs = np.tile(0.85 * LIMITS_NM, (4, 1)) * np.array([1, -1, 1, -1, 1, -1, 1])
    verdict = classify_shove(needs, LIMITS_NM)
    assert verdict["resistible"] and verdict["holding_torque_over_limit"] == pytest.approx(0.85)
    edge = np.tile((1.0 - RESISTIBILITY_MARGIN) * LIMITS_NM, (1, 1))
    assert classify_shove(edge, LIMITS_NM)["resistible"]
    assert not classify_shove(edge * 1.001, LIMITS_NM)["resistible"]


def test_resistibility_refuses_bad_input_by_name():
    with pytest.raises(InputError, match="do not match 7 torque limits"):
        classify_shove(np.zeros((2, 6)), LIMITS_NM)
    with pytest.raises(InputError, match="margin"):
        classify_shove(np.zeros((2, JOINTS)), LIMITS_NM, margin=1.0)
    with pytest.raises(InputError, match="finite"):
        classify_shove(np.full((1, JOINTS), np.nan), LIMITS_NM)


@pytest.fixture(scope="module")
def runner():
    return CaseRunner(SETTINGS)


def test_plant_holding_torques_match_the_work_of_the_force_and_gravity(runner):
    """Oracle: the J_pᵀ F part is the gradient of F · p(q) by finite differences of the
    plant's link-origin position; with F = 0 the holding torque is gravity alone, which
    holds the plant at rest."""
    q = np.array(runner.q_start_rad) + np.array([0.2, -0.1, 0.3, 0.2, -0.4, 0.3, 0.1])
    force = np.array([30.0, -20.0, 60.0])
    holding = runner.holding_torques_nm(q[None], "link_6", force[None])[0]
    gravity = runner.holding_torques_nm(q[None], "link_6", np.zeros((1, 3)))[0]
    sim = runner.sim
    def work(qq):
        sim.reset(qq)
        return float(force @ sim.body_position_m("link_6"))
    step = 1e-6
    gradient = np.array([(work(q + step * e) - work(q - step * e)) / (2 * step) for e in np.eye(JOINTS)])
    np.testing.assert_allclose(gravity - holding, gradient, atol=1e-5)
    sim.reset(q)
    for _ in range(50):
        sim.step(gravity)
    assert np.abs(sim.qd_rad_per_s).max() < 1e-3


# -- a few cases with d = 1 ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def results():
    return run_cases(SEEDS, SETTINGS)


def test_cases_with_one_tick_of_delay_report_every_joint_and_the_resistibility(results):
    for r in results:
        assert r["error"] is None and r["all_torques_finite"]
        assert r["command_delay_ticks"] == 1 and r["encoder_resolution_rad"] == 0.0
        for key in ("joint_command_high_frequency_rms_nm", "joint_velocity_high_frequency_rms_rad_per_s",
                    "joint_command_high_frequency_rms_outside_shove_nm", "joint_reversals_in_field"):
            values = np.array(r[key], dtype=float)
            assert values.shape == (JOINTS,) and np.all(np.isfinite(values)) and np.all(values >= 0.0), key
        assert r["high_frequency_torque_rms_nm"] == pytest.approx(max(r["joint_command_high_frequency_rms_nm"]))
        speeds = r["max_approach_speed_in_zone_m_per_s"]
        assert set(speeds) == {"C1", "C2", "C3"} and all(np.isfinite(v) and v >= 0.0 for v in speeds.values())
        assert isinstance(r["shove_resistible"], bool)
        assert 0.0 <= r["shove_holding_torque_over_limit"] < 10.0
        # these shoves (seeds 20200-20202) are 12-118 N for 0.8-2.8 s: far from every joint's limit
        assert r["shove_resistible"] == (r["shove_holding_torque_over_limit"] <= 1.0 - RESISTIBILITY_MARGIN)
    summary = aggregate(results, e_max_j=2.0)
    assert summary["command_delay_ticks"] == 1
    assert summary["resistible_cases"] + len(summary["irresistible_cases"]) == len(SEEDS)
    assert summary["worst_case"]["seed"] in SEEDS
    assert len(summary["joint_command_high_frequency_rms_nm"]["median"]) == JOINTS
    assert summary["high_frequency_torque_rms_nm"]["median"] <= summary["high_frequency_torque_rms_nm"]["max"]
    assert not summary["penetrating_resistible_cases"], summary["penetrating_resistible_cases"]


def test_delay_and_encoder_settings_are_checked():
    with pytest.raises(InputError, match="command_delay_ticks"):
        RunSettings(command_delay_ticks=-1)
    with pytest.raises(InputError, match="command_delay_ticks"):
        RunSettings(command_delay_ticks=1.5)
    with pytest.raises(InputError, match="encoder_resolution_rad"):
        RunSettings(encoder_resolution_rad=float("nan"))
    with pytest.raises(InputError, match="controller_loop_delay_ticks"):
        RunSettings(controller_loop_delay_ticks=11)


def test_the_encoder_model_feeds_the_controller_and_the_run_stays_sane():
    settings = replace(SETTINGS, encoder_resolution_rad=2 * np.pi / 2 ** 20)
    runner = CaseRunner(settings)
    case = make_case(SEEDS[0], SECONDS, runner.controller.ee_pose(runner.q_start_rad).rotation)
    r = runner.run(case)
    assert r["error"] is None and r["all_torques_finite"] and r["encoder_resolution_rad"] > 0.0
    exact = CaseRunner(SETTINGS).run(case)
    # the quantisation is felt (the commands differ) but does not change the outcome
    assert r["high_frequency_torque_rms_nm"] != exact["high_frequency_torque_rms_nm"]
    assert max(r["penetration_m"].values()) == 0.0


# -- the metric can fail: a delay the caps were not made for ------------------------------------
def _rest_case(runner) -> Case:
    """Hold the start pose; a 15 N, 0.1 s sideways shove on link_7 at 0.5 s."""
    pose = runner.controller.ee_pose(runner.q_start_rad)
    return Case(seed=0, goal_kind="inside", goal_position_m=tuple(pose.position_m),
                goal_quaternion_xyzw=tuple(pose.quaternion_xyzw), goal_time_s=0.0,
                shove=Shove("link_7", (0.0, 1.0, 0.0), 15.0, 0.5, 0.1, 0.025))


def test_three_ticks_of_delay_with_the_papers_gains_rings_and_the_metric_shows_it():
    """The plant applies every command 3 ticks late while the controller uses the paper's
    gains (``stability_caps`` off): the light wrist falls into a limit cycle after the
    shove (the issue's reproduction); on time the same case is quiet, and so it is 3
    ticks late with the caps for that delay."""
    papers = RunSettings(seconds=2.5, command_delay_ticks=3, controller_loop_delay_ticks=0,
                         controller_overrides={"stability_caps": False})
    late = CaseRunner(papers)
    ringing = late.run(_rest_case(late))
    on_time = CaseRunner(replace(papers, command_delay_ticks=0))
    quiet = on_time.run(_rest_case(on_time))
    capped = CaseRunner(RunSettings(seconds=2.5, command_delay_ticks=3))
    capped_run = capped.run(_rest_case(capped))
    for r in (quiet, capped_run):
        assert r["high_frequency_torque_rms_outside_shove_nm"] < 0.2, (
            r["joint_command_high_frequency_rms_outside_shove_nm"])
        assert not r["oscillation_failures"], r["oscillation_failures"]
    assert capped_run["controller_loop_delay_ticks"] == 3
    assert ringing["high_frequency_torque_rms_outside_shove_nm"] > 1.0, \
        ringing["joint_command_high_frequency_rms_outside_shove_nm"]
    assert any(f.startswith("A7") for f in ringing["oscillation_failures"]), ringing["oscillation_failures"]
