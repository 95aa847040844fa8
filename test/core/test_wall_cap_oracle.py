"""The walls' stiffness cap (control/loop_stability.py, cap 6) against an oracle built from
pinocchio, the rule as the docstrings state it:

    demand_i = Σ_p k_p r_p,i² Δt² / m_i,    α_w,i = Σ_p 2 ζ √(k_p m_p) r_p,i² Δt / m_i,
    share_i  = the largest s ≤ 1 with demand_i s ≤ min(κ̂(α_lo,i + min(α_w,i √s, α_cap − α_lo,i)),
               κ̂(α_cap)) / g − κ_spring,i   (never below WALL_MIN_SHARE κ_budget,i / demand_i),
    factor_p = min over the joints p loads of share_i,

r_p = nᵀ J_v(p) from pinocchio's ``LOCAL_WORLD_ALIGNED`` Jacobian of the point, m_i =
1 / (M⁻¹)_ii and m_p = 1 / (r_p M⁻¹ r_pᵀ) from pinocchio's mass matrix, k_p eq. (19)'s
slope at the pair's distance, α_lo,i the joint's B_init within its share of the budget,
κ_spring,i the spring's joint stiffness bound (cap 3) after its scale (no joint-limit
field is active in these postures)."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control.loop_stability import (B_INIT_SHARE, WALL_MIN_SHARE, stiffness_bound_table,
                                                            velocity_feedback_bound)
from energy_aware_controller.control.wall_pairs import (PAIR_FORCE_WORLD, PAIR_PUSH_SCALE, PAIR_SATURATION,
                                                        PAIR_SIGNED, PAIR_STIFFNESS, PAIR_WRENCH)
from energy_aware_controller.control.wall_potential import push_stiffness_n_per_m
from energy_aware_controller.control.wall_stiffness_cap import knee_push_scale
from helpers import joint_space_inertia
from test_loop_stability import PERIOD_S, controller_for, flange_at

pytestmark = pytest.mark.core

NORMALS = {"C3": np.array([0.0, 0.0, 1.0]), "C1": np.array([-1.0, 0.0, 0.0])}
POINT_FRAMES = {"flange": "link_ee", "link_7": "link_7", "link_6": "link_6"}


def oracle_factors(controller, q, contacts, wall):
    """{point: expected stiffness factor} for ``contacts`` {point: (signed distance, l)} on ``wall``."""
    config = controller.config
    model = controller.robot.model
    data = model.createData()
    _, mass_inverse, inertia = joint_space_inertia(controller, q)
    period, delay, margin = config.loop_period_s, config.loop_delay_ticks, config.stability_gain_margin
    alpha_bound = velocity_feedback_bound(delay)
    alpha_cap = alpha_bound / margin
    table = stiffness_bound_table(delay)
    samples = np.linspace(0.0, alpha_bound, table.size)

    def bound(alpha):
        return float(np.interp(alpha, samples, table))

    b_effective = np.minimum(np.diag(controller.damping_nms_per_rad), B_INIT_SHARE * alpha_cap * inertia / period)
    alpha_low = b_effective * period / inertia
    budget = np.array([min(bound(a), bound(alpha_cap)) / margin for a in alpha_low])
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    ee = pin.computeFrameJacobian(model, data, q, model.getFrameId(config.ee_frame), pin.LOCAL_WORLD_ALIGNED)
    translational, rotational = controller.spring_stiffness_maxima
    tick = controller.compute_checked(q, np.full(7, 1e-3), controller.ee_pose(q), 1.0, PERIOD_S)
    spring = (translational * np.linalg.norm(ee[:3], axis=0) ** 2 + rotational * np.linalg.norm(ee[3:], axis=0) ** 2) \
        * period ** 2 / inertia * tick.spring_stability_scale
    rows, demand, damping = {}, np.zeros(7), np.zeros(7)
    for point, (distance, stiffness_l) in contacts.items():
        jacobian = pin.computeFrameJacobian(model, data, q, model.getFrameId(POINT_FRAMES[point]),
                                            pin.LOCAL_WORLD_ALIGNED)
        row = NORMALS[wall] @ jacobian[:3]
        slope = push_stiffness_n_per_m(distance, 0.05, 2.0, stiffness_l)
        point_mass = 1.0 / (row @ mass_inverse @ row)
        rows[point] = row
        demand += slope * row ** 2 * period ** 2 / inertia
        damping += 2.0 * 0.7 * np.sqrt(slope * point_mass) * row ** 2 * period / inertia
    share = np.ones(7)
    for i in range(7):
        if demand[i] <= 0.0:
            continue

        def fits(s, i=i):
            alpha = alpha_low[i] + min(damping[i] * np.sqrt(s), max(alpha_cap - alpha_low[i], 0.0))
            return demand[i] * s <= min(bound(alpha), bound(alpha_cap)) / margin - spring[i]

        if fits(1.0):
            continue
        low, high = 0.0, 1.0
        for _ in range(60):
            low, high = ((low + high) / 2, high) if fits((low + high) / 2) else (low, (low + high) / 2)
        share[i] = max(low, WALL_MIN_SHARE * budget[i] / demand[i])
    return {point: float(min(share[row != 0.0].min(), 1.0)) for point, row in rows.items()}


def wall_records(tick, wall):
    walls, points = tick.contact_names
    table = tick.contact_table
    w = walls.index(wall)
    return {p: table[points.index(p), w] for p in POINT_FRAMES if table[points.index(p), w, 0] > 0.0}


CASES = {  # wall, flange (x, z), C3's l, the pairs expected
    "C3, two pairs, Table I's wall, 8 mm": ("C3", (0.35, 0.108), 10.0, 2),
    "C3, one pair, a stiffer wall, 30 mm": ("C3", (0.35, 0.13), 200.0, 1),
    "C1, three pairs, 8 mm": ("C1", (0.492, 0.45), 10.0, 3),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_capped_stiffness_of_each_pair_matches_the_oracle(case):
    wall, flange_xz, c3_l, pairs = CASES[case]
    controller = controller_for(3, **{"walls.C3.repulsive_stiffness_n_per_m": [c3_l]})
    stiffness_l = c3_l if wall == "C3" else 10.0
    q = flange_at(controller, *flange_xz)
    tick = controller.compute_checked(q, np.full(7, 1e-3), controller.ee_pose(q), 1.0, PERIOD_S)
    records = wall_records(tick, wall)
    assert len(records) == pairs and len(tick.wall_contacts) == pairs
    expected = oracle_factors(controller, q, {p: (float(r[PAIR_SIGNED]), stiffness_l) for p, r in records.items()},
                              wall)
    for point, record in records.items():
        distance = float(record[PAIR_SIGNED])
        factor = record[PAIR_STIFFNESS] / push_stiffness_n_per_m(distance, 0.05, 2.0, stiffness_l)
        assert expected[point] < 1.0 or pairs == 3, f"{point}: the cap does not bind here"
        assert factor == pytest.approx(expected[point], rel=1e-6), point
        assert record[PAIR_PUSH_SCALE] == pytest.approx(knee_push_scale(distance, 0.05, 2.0, factor), rel=1e-9)
    assert tick.capped_wall_pairs == sum(f < 1.0 for f in expected.values()) >= 1


@pytest.mark.parametrize("flange_xz", [(0.35, 0.108), (0.492, 0.45)], ids=["C3", "C1"])
def test_a_capped_record_is_the_uncapped_one_scaled_and_keeps_its_saturation_distance(flange_xz):
    """The capped pairs' wrenches and forces are the uncapped field's (WallField.evaluate
    at the same pose) times their push scale, every component; the saturation distance
    stays (C3: pushes along z; C1: along −x)."""
    controller = controller_for(3)
    q = flange_at(controller, *flange_xz)
    tick = controller.compute_checked(q, np.full(7, 1e-3), controller.ee_pose(q), 1.0, PERIOD_S)
    model = controller.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    field = controller.wall_field
    positions, rotations = [], {}
    for u in field.used_points:
        point = controller.points[int(u)]
        placement = data.oMf[model.getFrameId(point.link)]
        positions.append(placement.translation + placement.rotation @ point.offset_in_link_m)
        rotations[int(u)] = placement.rotation
    _, pushes = field.evaluate(np.array(positions), lambda i: rotations[i])
    uncapped = {(p.wall, p.point): p for p in pushes}
    walls, points = tick.contact_names
    table = tick.contact_table
    capped = 0
    for u, w in zip(*np.nonzero(table[:, :, 0])):
        record, push = table[u, w], uncapped[(walls[w], points[u])]
        scale = record[PAIR_PUSH_SCALE]
        capped += scale < 1.0
        np.testing.assert_allclose(record[PAIR_WRENCH:PAIR_WRENCH + 6], scale * push.wrench_in_point, rtol=1e-9,
                                   atol=1e-12)
        force_world = -rotations[push.point_index] @ push.wrench_in_point[:3]
        np.testing.assert_allclose(record[PAIR_FORCE_WORLD:PAIR_FORCE_WORLD + 3], scale * force_world, rtol=1e-9,
                                   atol=1e-12)
        assert record[PAIR_SATURATION] == field.walls[w].saturation_distance_m
    assert capped >= 2 and capped == tick.capped_wall_pairs


def test_no_contact_no_capped_pair():
    controller = controller_for(3)
    q = flange_at(controller, 0.35, 0.3)
    tick = controller.compute_checked(q, np.full(7, 1e-3), controller.ee_pose(q), 1.0, PERIOD_S)
    assert not tick.wall_contacts and tick.capped_wall_pairs == 0


@pytest.mark.parametrize("gamma", [1.0, 2.0])
def test_at_the_zone_edge_the_knee_leaves_the_push_alone(gamma):
    """At d = x the push is 0 (for γ = 1 its slope is l/x > 0): nothing to scale."""
    assert knee_push_scale(0.05, 0.05, gamma, 0.5) == 1.0


def test_just_inside_the_zone_a_gentle_slope_is_capped_too():
    """0.1 mm inside the zone the slope (per l) is well below 1: the cap scales it as anywhere."""
    assert push_stiffness_n_per_m(0.0499, 0.05, 2.0, 1.0) < 1.0
    assert knee_push_scale(0.0499, 0.05, 2.0, 0.5) < 1.0


def test_one_joints_share_against_a_brute_force_search():
    """_joint_wall_share's bisection against a scan of s (one tick of delay: κ̂(α) =
    α (1 − α), sampled as the tick reads it). The walls' own damping 0.1 √s is credited
    below the room α_cap − α_lo, so the share depends on how it grows with s."""
    from energy_aware_controller.control.wall_stiffness_cap import _joint_wall_share
    table = stiffness_bound_table(1)
    bound = velocity_feedback_bound(1)
    samples = np.linspace(0.0, bound, table.size)
    demand, damping, alpha_low, alpha_cap, taken, margin = 0.5, 0.1, 0.05, 0.5, 0.0, 2.0

    def fits(s):
        alpha = alpha_low + min(damping * np.sqrt(s), alpha_cap - alpha_low)
        return demand * s <= min(np.interp(alpha, samples, table), np.interp(alpha_cap, samples, table)) / margin

    scan = np.linspace(0.0, 1.0, 200001)
    expected = scan[[fits(s) for s in scan]].max()
    share = _joint_wall_share(demand, damping, alpha_low, alpha_cap, taken, 0.0, table, bound, margin)
    assert 0.05 < share < 0.1
    assert share == pytest.approx(expected, abs=1e-5)
    # a floor above the search wins, never above 1
    assert _joint_wall_share(demand, damping, alpha_low, alpha_cap, taken, 0.3, table, bound, margin) == 0.3
    assert _joint_wall_share(demand, damping, alpha_low, alpha_cap, taken, 3.0, table, bound, margin) == 1.0
    # what fits at s = 1 is left whole (exactly 1), though twice as much would not fit
    small = 0.9 * min(np.interp(alpha_low + damping, samples, table), np.interp(alpha_cap, samples, table)) / margin
    assert _joint_wall_share(small, damping, alpha_low, alpha_cap, taken, 0.0, table, bound, margin) == 1.0
    assert _joint_wall_share(2.0 * small, damping, alpha_low, alpha_cap, taken, 0.0, table, bound, margin) < 1.0
