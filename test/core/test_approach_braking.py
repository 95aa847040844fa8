"""The approach braking in front of the walls (control/field_damping.py,
``wall_approach.*``): a point moving towards a wall faster than a deceleration a could
still stop it before the saturation distance is braked along the wall's push, with a
force (m/τ)·(excess speed), also outside the zone of eq. (19); nothing otherwise.

Oracles: a point mass decelerating at a from the allowed speed stops at the saturation
distance; the tick's torque change against pinocchio's Jacobian and mass matrix."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.control.field_damping import allowed_approach_speed_m_per_s
from helpers import IIWA_CONFIG, IIWA_URDF
from test_loop_stability import flange_at, mass_matrix

pytestmark = pytest.mark.core

DECELERATION = 4.0
TIME_CONSTANT = 0.02
C3_HEIGHT_M = 0.1     # the wall z = 0.1, the arm stays above
SATURATION_M = 0.005  # the wall's saturation distance
# the braking alone: no spring (the goal is where the flange is), no rate limit, no caps
# (the budget that scales every field damping is tested in test_loop_stability.py)
BASE = {"compensate_gravity": False, "compensate_coriolis": False, "torque_rate_limit_nm_per_s": 0.0,
        "stability_caps": False, "wall_approach.time_constant_s": TIME_CONSTANT}


def test_the_allowed_speed_stops_a_point_at_the_saturation_distance():
    """Integrate ẍ = −a from d0 at v_a(d0): the point stops at d_s (not before, not after)."""
    for d0 in (0.02, 0.1, 0.4):
        distance, speed, dt = d0, allowed_approach_speed_m_per_s(d0, SATURATION_M, DECELERATION), 1e-6
        while speed > 0.0:
            speed -= DECELERATION * dt
            distance -= max(speed, 0.0) * dt
        assert distance == pytest.approx(SATURATION_M, abs=2e-5)
    assert allowed_approach_speed_m_per_s(SATURATION_M, SATURATION_M, DECELERATION) == 0.0
    assert allowed_approach_speed_m_per_s(-0.01, SATURATION_M, DECELERATION) == 0.0  # behind the wall


def flange_above_c3(controller, height_m):
    """A configuration with the flange ``height_m`` above C3, at x = 0.35, y = 0."""
    return flange_at(controller, 0.35, C3_HEIGHT_M + height_m)


def flange_row_and_mass(controller, q):
    """nᵀ J_v of the flange along C3's push (+z) and the effective mass along it (pinocchio)."""
    model = controller.robot.model
    data = model.createData()
    flange = controller.robot.frame_id("link_ee")
    row = pin.computeFrameJacobian(model, data, q, flange, pin.LOCAL_WORLD_ALIGNED)[2]
    return row, 1.0 / (row @ np.linalg.solve(mass_matrix(controller, q), row))


@pytest.mark.parametrize("height_m", [0.08, 0.2])  # outside C3's zone (0.05 m): only the braking acts there
def test_a_fast_approach_is_braked_along_the_push_with_the_stated_force(height_m):
    braked = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        **BASE, "wall_approach.deceleration_m_per_s2": DECELERATION}, urdf_path=IIWA_URDF)
    unbraked = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        **BASE, "wall_approach.deceleration_m_per_s2": 0.0}, urdf_path=IIWA_URDF)
    q = flange_above_c3(braked, height_m)
    row, mass = flange_row_and_mass(braked, q)
    allowed = np.sqrt(2.0 * DECELERATION * (height_m - SATURATION_M))
    down = -row / (row @ row) * (allowed + 0.5)  # the flange falls towards C3, 0.5 m/s too fast
    goal = braked.ee_pose(q)
    with_braking = braked.compute_checked(q, down, goal, 1.0, 0.001)
    without = unbraked.compute_checked(q, down, goal, 1.0, 0.001)
    assert not with_braking.wall_contacts  # outside every zone: no push, no zone damping
    assert with_braking.braking_pairs >= 1 and without.braking_pairs == 0
    change = with_braking.torque_unsaturated_nm - without.torque_unsaturated_nm
    # the flange's own pair brakes with F = (m/τ)·0.5 N up; other points (link_7, link_6
    # just above it) add theirs, so compare the flange's share along its row
    flange_only = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        **BASE, "wall_approach.deceleration_m_per_s2": DECELERATION, "walls.C3.points": ["flange"]},
        urdf_path=IIWA_URDF)
    flange_change = (flange_only.compute_checked(q, down, goal, 1.0, 0.001).torque_unsaturated_nm
                     - without.torque_unsaturated_nm)
    np.testing.assert_allclose(flange_change, row * (mass / TIME_CONSTANT) * 0.5, rtol=1e-6, atol=1e-9)
    assert change @ down < 0.0  # it dissipates
    # the point's acceleration from the change alone points up, away from the wall
    assert row @ np.linalg.solve(mass_matrix(braked, q), change) > 0.0


@pytest.mark.parametrize("speed_fraction", [-1.0, 0.0, 0.9])
def test_nothing_when_moving_away_at_rest_or_slower_than_allowed(speed_fraction):
    braked = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        **BASE, "wall_approach.deceleration_m_per_s2": DECELERATION}, urdf_path=IIWA_URDF)
    unbraked = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        **BASE, "wall_approach.deceleration_m_per_s2": 0.0}, urdf_path=IIWA_URDF)
    q = flange_above_c3(braked, 0.15)
    row, _ = flange_row_and_mass(braked, q)
    allowed = np.sqrt(2.0 * DECELERATION * (0.15 - SATURATION_M))
    dq = -row / (row @ row) * allowed * speed_fraction
    goal = braked.ee_pose(q)
    tick = braked.compute_checked(q, dq, goal, 1.0, 0.001)
    assert tick.braking_pairs == 0
    np.testing.assert_array_equal(tick.torque_unsaturated_nm,
                                  unbraked.compute_checked(q, dq, goal, 1.0, 0.001).torque_unsaturated_nm)


def test_off_is_the_papers_law():
    """Deceleration 0: no braking at a 5 m/s fall onto C3, the command that of an allowed
    speed no fall reaches."""
    off = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={**BASE, "wall_approach.deceleration_m_per_s2": 0.0},
                                          urdf_path=IIWA_URDF)
    never = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        **BASE, "wall_approach.deceleration_m_per_s2": 1e3}, urdf_path=IIWA_URDF)
    q = flange_above_c3(off, 0.1)
    row, _ = flange_row_and_mass(off, q)
    dq = -row / (row @ row) * 5.0
    tick = off.compute_checked(q, dq, off.ee_pose(q), 1.0, 0.001)
    assert tick.braking_pairs == 0
    np.testing.assert_array_equal(tick.torque_unsaturated_nm,
                                  never.compute_checked(q, dq, off.ee_pose(q), 1.0, 0.001).torque_unsaturated_nm)
