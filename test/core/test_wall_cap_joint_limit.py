"""The walls' stiffness cap (control/loop_stability.py, cap 6) on a joint inside its
joint-limit zone, against an oracle built from pinocchio and the rules as the
docstrings state them. Joint i's room for the walls is what is left of its stiffness
bound after the spring and the joint-limit field (eqs. (23)-(24), after cap 2):

    share_i = the largest s ≤ 1 with demand_i s ≤ min(κ̂(α_lo,i + min(α_w,i √s, α_cap − α_lo,i)),
              κ̂(α_cap)) / g − κ_spring,i − κ_JLA,i,   never below WALL_MIN_SHARE κ_budget,i / demand_i,
    factor_p = min over the joints pair p loads of share_i,

with demand_i = Σ_p k_p r_p,i² Δt² / m_i and α_w,i = Σ_p 2 ζ √(k_p m_p) r_p,i² Δt / m_i
(r_p = nᵀ J_v of the point, m_i = 1 / (M⁻¹)_ii, m_p = 1 / (r_p M⁻¹ r_pᵀ)), κ_budget,i
the bound at B_init's damping alone, and α_lo,i the joint's damping before the walls':
B_init within its share plus the joint-limit field's 2 ζ √(k_JLA M_ii) (within the budget
left). k_JLA is eq. (23)'s slope Ω (3/δ⁴ − 2/(q_J δ³)), or where that does not fit,
cap 2's: the largest k with k Δt²/m_i ≤ min(κ̂(α_B + α_JLA(k)), κ̂(α_cap)) / g −
SPRING_SHARE κ_budget,i (test_tick_joint_limit_cap.py's oracle, which checks the tick's
field against it).

Two postures load a joint whose field is active: A6 inside its zone (the field's own
slope fits, so its torque is eq. (23)'s), the flange 30 mm above a stiff C3; and A7
inside its zone with the flange's point 0.1 m off A7's axis (A7 pushes it against the
wall), where the spring takes its whole share of A7 (its cap binds there) and the field
the rest: the walls keep only their floor."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control.loop_stability import (B_INIT_SHARE, SPRING_SHARE, WALL_MIN_SHARE,
                                                            stiffness_bound_table, velocity_feedback_bound)
from energy_aware_controller.control.wall_pairs import PAIR_SATURATION, PAIR_SIGNED, PAIR_STIFFNESS
from energy_aware_controller.control.wall_potential import push_stiffness_n_per_m
from helpers import joint_space_inertia
from test_loop_stability import PERIOD_S, controller_for
from test_tick_joint_limit_cap import field_oracle

pytestmark = pytest.mark.core

NORMALS = {"C1": np.array([-1.0, 0.0, 0.0]), "C2": np.array([0.0, 0.0, -1.0]), "C3": np.array([0.0, 0.0, 1.0])}
ACTIVATION_M, GAMMA, WALL_DAMPING_RATIO = 0.05, 2.0, 0.7


def posture(controller, x_m, z_m, q_start):
    """``q_start`` with A2 and A4 moved so the flange's frame is at (x, 0, z)."""
    model = controller.robot.model
    flange = controller.robot.frame_id("link_ee")
    q = np.array(q_start, dtype=float)
    for _ in range(100):
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        error = data.oMf[flange].translation[[0, 2]] - (x_m, z_m)
        if np.abs(error).max() < 1e-10:
            return q
        jacobian = pin.computeFrameJacobian(model, data, q, flange, pin.LOCAL_WORLD_ALIGNED)[[0, 2]][:, [1, 3]]
        q[[1, 3]] -= np.linalg.lstsq(jacobian, error, rcond=None)[0]
    raise AssertionError(f"no configuration puts the flange at ({x_m}, 0, {z_m})")


class Oracle:
    """Each joint's share of the walls' stiffness at ``q`` for the active pairs of ``tick``
    (``wall_l_n_per_m`` {wall: l})."""

    def __init__(self, controller, q, tick, wall_l_n_per_m):
        config = controller.config
        model = controller.robot.model
        data = model.createData()
        _, mass_inverse, inertia = joint_space_inertia(controller, q)
        self.inertia = inertia
        period, margin = config.loop_period_s, config.stability_gain_margin
        alpha_bound = velocity_feedback_bound(config.loop_delay_ticks)
        self.alpha_cap = alpha_cap = alpha_bound / margin
        table = stiffness_bound_table(config.loop_delay_ticks)
        samples = np.linspace(0.0, alpha_bound, table.size)
        self.margin = margin

        def bound(alpha):
            return float(np.interp(alpha, samples, table))

        self.bound = bound
        damping_budget = alpha_cap * inertia / period  # N m s/rad
        b_effective = np.minimum(np.diag(controller.damping_nms_per_rad), B_INIT_SHARE * damping_budget)
        alpha_b = b_effective * period / inertia
        self.stiffness_budget = np.array([min(bound(a), bound(alpha_cap)) / margin for a in alpha_b])

        # the joint-limit field after cap 2 (the oracle of test_tick_joint_limit_cap.py)
        self.field_slope, self.field_stiffness, _, field_gain, _ = field_oracle(controller, q)
        self.alpha_low = (b_effective + field_gain) * period / inertia
        self.field_kappa = self.field_stiffness * period ** 2 / inertia

        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        ee = pin.computeFrameJacobian(model, data, q, model.getFrameId(config.ee_frame), pin.LOCAL_WORLD_ALIGNED)
        translational, rotational = controller.spring_stiffness_maxima
        self.spring_kappa = (translational * np.linalg.norm(ee[:3], axis=0) ** 2
                             + rotational * np.linalg.norm(ee[3:], axis=0) ** 2) \
            * period ** 2 / inertia * tick.spring_stability_scale

        # the pairs' demand and damping, from each point's Jacobian
        walls, points = tick.contact_names
        table_ = tick.contact_table
        self.rows, self.demand, self.wall_alpha = {}, np.zeros(7), np.zeros(7)
        for u, w in zip(*np.nonzero(table_[:, :, 0])):
            record, normal = table_[u, w], NORMALS[walls[w]]
            point = next(p for p in controller.points if p.name == points[u])
            frame = model.getFrameId(point.link)
            jacobian = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
            lever = data.oMf[frame].rotation @ point.offset_in_link_m
            row = normal @ jacobian[:3] + np.cross(lever, normal) @ jacobian[3:]
            slope = push_stiffness_n_per_m(max(record[PAIR_SIGNED], record[PAIR_SATURATION]), ACTIVATION_M, GAMMA,
                                           wall_l_n_per_m[walls[w]])
            self.rows[points[u], walls[w]] = row
            self.demand += slope * row ** 2 * period ** 2 / inertia
            self.wall_alpha += 2.0 * WALL_DAMPING_RATIO * np.sqrt(slope / (row @ mass_inverse @ row)) * row ** 2 \
                * period / inertia

    def search(self, i):
        """The largest s ∈ [0, 1] that fits joint i (no floor)."""
        def fits(s):
            room = max(self.alpha_cap - self.alpha_low[i], 0.0)
            alpha = self.alpha_low[i] + min(self.wall_alpha[i] * np.sqrt(s), room)
            return self.demand[i] * s <= min(self.bound(alpha), self.bound(self.alpha_cap)) / self.margin \
                - self.spring_kappa[i] - self.field_kappa[i]

        if fits(1.0):
            return 1.0
        low, high = 0.0, 1.0
        for _ in range(60):
            low, high = ((low + high) / 2, high) if fits((low + high) / 2) else (low, (low + high) / 2)
        return low

    def floor(self, i):
        return WALL_MIN_SHARE * self.stiffness_budget[i] / self.demand[i]

    def share(self, i):
        return 1.0 if self.demand[i] <= 0.0 else min(max(self.search(i), self.floor(i)), 1.0)

    def factor(self, pair):
        row = self.rows[pair]
        return min(self.share(i) for i in range(7) if row[i] != 0.0)


def pair_factors(tick, wall_l_n_per_m):
    """{(point, wall): capped stiffness / eq. (19)'s slope} of the tick's active pairs."""
    walls, points = tick.contact_names
    table = tick.contact_table
    return {(points[u], walls[w]): table[u, w, PAIR_STIFFNESS] / push_stiffness_n_per_m(
        max(table[u, w, PAIR_SIGNED], table[u, w, PAIR_SATURATION]), ACTIVATION_M, GAMMA, wall_l_n_per_m[walls[w]])
        for u, w in zip(*np.nonzero(table[:, :, 0]))}


def assert_pairs_match(tick, oracle, wall_l_n_per_m):
    factors = pair_factors(tick, wall_l_n_per_m)
    assert set(factors) == set(oracle.rows)
    for pair, factor in factors.items():
        assert factor == pytest.approx(oracle.factor(pair), rel=1e-6), pair
    assert tick.capped_wall_pairs == sum(oracle.factor(pair) < 1.0 for pair in factors)
    return factors


def tick_at(controller, q):
    return controller.compute_checked(q, np.full(7, 1e-3), controller.ee_pose(q), 1.0, PERIOD_S)


def test_a_joint_in_its_limit_zone_leaves_the_walls_what_the_spring_and_the_field_do_not_take():
    """A6 at 1.95 rad (0.144 rad from its limit, inside the 0.2 rad zone), the flange 30 mm
    above C3 with l = 200 N/m (link_6 and link_7 in C3's zone too, link_6 in C1's): A6
    bounds the flange's and link_7's pairs, and its field's stiffness (over a third of A6's
    stiffness budget) is subtracted with the spring's."""
    wall_l = {"C1": 10.0, "C2": 10.0, "C3": 200.0}
    controller = controller_for(3, **{"walls.C3.repulsive_stiffness_n_per_m": [wall_l["C3"]]})
    q = posture(controller, 0.35, 0.13, [0.0, 0.6, 0.0, -1.6, 0.0, 1.95, 0.0])
    tick = tick_at(controller, q)
    oracle = Oracle(controller, q, tick, wall_l)
    a6 = 5
    # the field's own slope fits: its torque is eq. (23)'s
    field = controller.joint_limit_field
    distance = field.upper_rad[a6] - q[a6]
    assert 0.0 < distance < field.activation_distance_rad[a6]
    assert oracle.field_stiffness[a6] == oracle.field_slope[a6]
    torque = -field.gain_omega / distance ** 2 * (1.0 / distance - 1.0 / field.activation_distance_rad[a6])
    assert tick.joint_limit_torque_nm[a6] == pytest.approx(torque, rel=1e-9)
    assert oracle.field_kappa[a6] > 0.3 * oracle.stiffness_budget[a6]
    factors = assert_pairs_match(tick, oracle, wall_l)
    # A6 binds the flange's pair, above its floor, well below 1
    assert oracle.factor(("flange", "C3")) == oracle.share(a6) == oracle.search(a6) > oracle.floor(a6)
    assert 0.01 < factors["flange", "C3"] < 0.5


@pytest.mark.parametrize("q7", [2.92, -2.92])
def test_where_the_spring_and_the_field_take_a_joints_budget_the_walls_keep_their_floor(q7):
    """A7 0.134 rad from a limit (either side) with the flange's point 0.1 m off A7's axis,
    30 mm above C3 (l = 10 N/m): the spring's cap binds on A7 (it takes SPRING_SHARE of
    A7's budget), the field is capped to the rest (cap 2), and the walls' share on A7 is its
    floor WALL_MIN_SHARE κ_budget / demand, far above what the bound alone leaves."""
    wall_l = {"C1": 10.0, "C2": 10.0, "C3": 10.0}
    controller = controller_for(3, **{"points.flange.offset_m": [0.1, 0.0, 0.0]})
    q = posture(controller, 0.35, 0.13, [0.0, 0.6, 0.0, -1.6, 0.0, 1.0, q7])
    tick = tick_at(controller, q)
    oracle = Oracle(controller, q, tick, wall_l)
    a7 = 6
    assert oracle.spring_kappa[a7] == pytest.approx(SPRING_SHARE * oracle.stiffness_budget[a7], rel=1e-6)
    assert 0.0 < oracle.field_stiffness[a7] < 0.5 * oracle.field_slope[a7]  # cap 2 binds
    assert abs(tick.joint_limit_torque_nm[a7]) > 0.5
    assert oracle.rows["flange", "C3"][a7] != 0.0
    factors = assert_pairs_match(tick, oracle, wall_l)
    assert oracle.factor(("flange", "C3")) == oracle.share(a7) == pytest.approx(oracle.floor(a7), rel=1e-12)
    assert oracle.search(a7) < 0.2 * oracle.floor(a7)
    assert 0.05 < factors["flange", "C3"] < 0.5
