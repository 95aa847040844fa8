"""A shortened safety Monte Carlo: random goals and shoves against walls C1–C3
in MuJoCo with the core ControlLoop in-process. The full run is scripts/safety_monte_carlo
(docs/safety.md)."""
import numpy as np
import pytest

from dataclasses import replace

from energy_aware_controller.control import InputError
from energy_aware_controller.model.pose import Pose
from energy_aware_controller.tools.safety.aggregate import aggregate
from energy_aware_controller.tools.safety.case_runner import CaseRunner, run_cases
from energy_aware_controller.tools.safety.case_sampling import (
    SHOVE_DURATION_S, SHOVE_LINKS, SHOVE_MAX_FORCE_N, Case, Shove, make_case)
from energy_aware_controller.tools.safety.monte_carlo import DEFAULT_SEED
from energy_aware_controller.tools.safety.run_settings import RunSettings
from helpers import IIWA_URDF

pytestmark = pytest.mark.integration

SEEDS = list(range(DEFAULT_SEED, DEFAULT_SEED + 8))
SECONDS = 3.5
PENETRATION_TOLERANCE_M = 0.001
ENERGY_TOLERANCE = 0.01   # stored energy ≤ E_max (+1 %) outside the shoves, once T is back at E_max
SETTINGS = RunSettings(seconds=SECONDS)
RATE_LIMIT_OFF = replace(SETTINGS, torque_rate_limit_nm_per_s=0.0)


@pytest.fixture(scope="module")
def results():
    return run_cases(SEEDS, SETTINGS)


@pytest.fixture(scope="module")
def summary(results):
    return aggregate(results, e_max_j=2.0)


def test_start_pose_is_inside_every_wall():
    runner = CaseRunner(SETTINGS)
    assert runner.start_clearance_m > 0.05  # outside every activation zone too


def test_cases_are_drawn_from_their_seed_within_the_stated_ranges():
    rotation = np.eye(3)
    for seed in range(200):
        case = make_case(seed, 6.0, rotation)
        assert case == make_case(seed, 6.0, rotation)
        shove = case.shove
        assert shove.link in SHOVE_LINKS
        assert 0.0 <= shove.peak_force_n <= SHOVE_MAX_FORCE_N
        assert SHOVE_DURATION_S[0] <= shove.duration_s <= SHOVE_DURATION_S[1]
        assert shove.start_s >= 1.0 and shove.end_s <= 6.0 - 0.5
        assert np.linalg.norm(shove.direction) == pytest.approx(1.0)
        assert np.linalg.norm(shove.force_world_n(shove.start_s + shove.duration_s / 2)) == pytest.approx(
            shove.peak_force_n)
        assert not shove.force_world_n(shove.start_s).any() and not shove.force_world_n(shove.end_s).any()
    kinds = {make_case(seed, 6.0, rotation).goal_kind for seed in range(200)}
    assert kinds == {"inside", "beyond_C1", "beyond_C2", "beyond_C3"}
    with pytest.raises(InputError, match="-1"):
        make_case(-1, 6.0, rotation)
    with pytest.raises(InputError, match="1.0"):
        make_case(1, 1.0, rotation)


def test_no_case_fails_and_every_torque_is_finite_and_within_limits(results, summary):
    assert summary["failed_cases"] == []
    assert summary["all_torques_finite"]
    assert max(summary["max_torque_over_limit_per_joint"]) <= 1.0 + 1e-9
    assert all(r["simulated_s"] == pytest.approx(SECONDS) for r in results)


def assert_no_penetration(summary):
    worst = {wall: v["value"] for wall, v in summary["max_penetration_m"].items()}
    assert set(worst) == {"C1", "C2", "C3"}
    assert max(worst.values()) <= PENETRATION_TOLERANCE_M, (
        f"penetration {worst} m; cases {summary['penetrating_cases']}")


def test_no_constrained_point_gets_through_a_wall(summary):
    assert_no_penetration(summary)


def test_rate_limit_off_is_as_safe(summary):
    """The rate limit must not cost safety: the same cases without it hold the walls too, and
    the closest approach with it is not worse by more than 1 mm."""
    off_summary = aggregate(run_cases(SEEDS, RATE_LIMIT_OFF), e_max_j=2.0)
    assert_no_penetration(off_summary)
    assert off_summary["failed_cases"] == [] and off_summary["all_torques_finite"]
    for wall, off in off_summary["min_clearance_m"].items():
        on = summary["min_clearance_m"][wall]
        if off is not None and on is not None:
            assert on["value"] >= off["value"] - 0.001, (wall, on, off)


def test_stored_energy_stays_within_e_max_outside_the_shoves(summary):
    worst = summary["max_stored_energy_after_recovery_j"]
    assert worst["value"] <= summary["e_max_j"] * (1.0 + ENERGY_TOLERANCE), worst


def test_replaying_a_seed_reproduces_its_numbers(results):
    seed = SEEDS[3]
    replay = run_cases([seed], SETTINGS)[0]
    assert replay == results[SEEDS.index(seed)]


# -- designed cases: a shove presses one link against each wall ------------------------------
# The random cases above never bring a point closer than a couple of centimetres to a wall,
# so walls five times weaker pass them. Each designed case holds the flange near one wall
# and presses a link into it with a steady shove for 2 s; the wall must stop the link a
# few millimetres short. Where the link's wall alone balances the shove (C1, C2: no joint
# torque at its limit) it must also stop it no closer than where the field of eqs.
# (19)-(20), σ(d) l d, equals the shove; on the floor C3 the arm's weight adds to the
# shove (the shoulder torque saturates), so that case is pressed to ~2 mm and any weaker
# field lets the link through.
WALL_STIFFNESS_N_PER_M, ACTIVATION_M, GAMMA = 10.0, 0.05, 2.0   # config/iiwa7.yaml, Table I
DESIGNED = {
    # wall: (flange goal (base frame, m), shoved link, push direction, force (N), balanced by the wall)
    "C1": ((0.45, 0.0, 0.38), "link_6", (1.0, 0.0, 0.0), 550.0, True),
    "C2": ((0.10, 0.0, 0.86), "link_6", (0.0, 0.0, 1.0), 330.0, True),
    "C3": ((0.20, 0.0, 0.20), "link_7", (0.0, 0.0, -1.0), 240.0, False),
}
CLOSE_M = 0.012   # the designed shove must bring a point this close to its wall


def field_balance_distance_m(force_n):
    """d with σ(d) l d = force (eqs. 19-20, L = l I): bisection on the decreasing push."""
    low, high = 1e-4, ACTIVATION_M
    for _ in range(200):
        middle = 0.5 * (low + high)
        push = (1.0 / GAMMA) * (1.0 / middle - 1.0 / ACTIVATION_M) ** GAMMA * WALL_STIFFNESS_N_PER_M * middle
        low, high = (middle, high) if push > force_n else (low, middle)
    return 0.5 * (low + high)


def designed_case(runner, wall):
    goal_m, link, direction, force_n, _ = DESIGNED[wall]
    rotation = runner.controller.ee_pose(runner.q_start_rad).rotation
    goal = Pose(np.array(goal_m), rotation)
    return Case(0, f"designed_{wall}", goal_m, tuple(goal.quaternion_xyzw), 0.0,
                Shove(link, direction, force_n, 1.5, 2.0, 0.3))


@pytest.fixture(scope="module")
def designed_results():
    runner = CaseRunner(RunSettings(seconds=4.0))
    return {wall: runner.run(designed_case(runner, wall)) for wall in DESIGNED}


@pytest.mark.parametrize("wall", sorted(DESIGNED))
def test_a_link_pressed_against_each_wall_stops_millimetres_short(designed_results, wall):
    result = designed_results[wall]
    assert result["error"] is None and result["all_torques_finite"]
    clearance = result["clearance_m"][wall]
    assert result["penetration_m"][wall] == 0.0, f"{wall}: penetrated {result['penetration_m'][wall]} m"
    assert clearance <= CLOSE_M, f"{wall}: the designed shove kept {clearance} m from the wall"
    if DESIGNED[wall][4]:
        balance = field_balance_distance_m(DESIGNED[wall][3])
        assert clearance >= 0.8 * balance, (
            f"{wall}: {clearance * 1e3:.2f} mm, closer than the {balance * 1e3:.2f} mm where the field balances "
            f"the {DESIGNED[wall][3]} N shove")
    other = [w for w in DESIGNED if w != wall]
    assert all(result["penetration_m"][w] == 0.0 for w in other)


# -- designed cases: a steady external torque presses a joint towards its limit -------------
# The spring is made negligible (1 N/m, 0.01 N m/rad) so only the joint-limit field of eq.
# (23) holds the joint: it must stop where Ω/d² (1/d − 1/q_J) equals the torque (within
# 10 %: a field half as strong stops the joint at ~0.82 of that distance) and inside the
# zone; with the field off the joint runs into its limit.
JLA_GAIN, JLA_ACTIVATION_RAD = 0.025, 0.2   # config/iiwa7.yaml
JLA_CASES = {"A2": (1, 60.0), "A6": (5, 20.0)}   # joint index, torque towards the upper limit (N m)


def joint_limit_balance_distance_rad(torque_nm):
    low, high = 1e-4, JLA_ACTIVATION_RAD
    for _ in range(200):
        middle = 0.5 * (low + high)
        push = JLA_GAIN / middle ** 2 * (1.0 / middle - 1.0 / JLA_ACTIVATION_RAD)
        low, high = (middle, high) if push > torque_nm else (low, middle)
    return 0.5 * (low + high)


def closest_approach_to_upper_limit_rad(joint, torque_nm, seconds=3.0):
    """Closed loop in MuJoCo at 1 kHz (the core ControlLoop, as the Monte Carlo runs it) with
    the external joint torque ramped in over 0.3 s from t = 0.5 s."""
    from energy_aware_controller.control.control_loop import ControlLoop
    from energy_aware_controller.control.controller import EnergyAwareController
    from energy_aware_controller.description import config_path, iiwa7_urdf_path
    from energy_aware_controller.sim.mujoco_plant import PlantOptions
    from energy_aware_controller.model.iiwa7 import IIWA7_START_POSE_RAD
    from energy_aware_controller.sim.simulation import Simulation

    controller = EnergyAwareController.from_yaml(config_path("iiwa7.yaml"), overrides={
        "stiffness.translational_n_per_m": [1.0], "stiffness.rotational_nm_per_rad": [0.01]}, urdf_path=IIWA_URDF)
    sim = Simulation.from_urdf(iiwa7_urdf_path(), PlantOptions(), joint_names=controller.joint_names)
    sim.reset(np.array(IIWA7_START_POSE_RAD))
    loop = ControlLoop(controller)
    upper = controller.joint_limit_field.upper_rad[joint]
    closest = np.inf
    for k in range(int(round(seconds / sim.timestep_s))):
        time_s = k * sim.timestep_s
        step = loop.step(sim.q_rad, sim.qd_rad_per_s, time_s)
        assert np.all(np.isfinite(step.torque_nm))
        external = np.zeros(controller.n_joints)
        external[joint] = torque_nm * min(1.0, max(0.0, (time_s - 0.5) / 0.3))
        sim.set_external_joint_torques(external)
        sim.step(step.torque_nm)
        closest = min(closest, upper - sim.q_rad[joint])
    return closest


@pytest.mark.parametrize("joint_name", sorted(JLA_CASES))
def test_a_joint_pressed_towards_its_limit_stops_where_the_field_balances(joint_name):
    joint, torque_nm = JLA_CASES[joint_name]
    closest = closest_approach_to_upper_limit_rad(joint, torque_nm)
    balance = joint_limit_balance_distance_rad(torque_nm)
    assert closest < JLA_ACTIVATION_RAD / 2, f"{joint_name} kept {closest} rad from its limit"
    assert closest >= 0.9 * balance, (
        f"{joint_name}: {closest:.4f} rad from its limit, closer than the {balance:.4f} rad where eq. (23) "
        f"balances {torque_nm} N m")
