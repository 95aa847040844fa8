"""Cap 6 of control/loop_stability.py: the walls' push stiffness within each joint's budget.

Oracles: eq. (19)'s push F(d) = l σ(d) d and its slope by central differences (not the
code's slope formula) for the knee; through the assembled tick, the force each wall pair
reports, compared with eq. (19)'s at the same distance, and how it grows towards the wall.
The loop's stability with the cap (eigenvalues of the linearised tick, 3 ticks of delay,
millimetres from a wall) is checked in test_loop_stability.py.
"""
import numpy as np
import pytest

from energy_aware_controller.control.wall_potential import repulsive_potential
from energy_aware_controller.control.wall_stiffness_cap import knee_push_scale
from test_loop_stability import PERIOD_S, controller_for, flange_at

pytestmark = pytest.mark.core

ACTIVATION_M = 0.05


def push(d, gamma):
    return repulsive_potential(d, ACTIVATION_M, gamma) * d  # l = 1: the scale does not depend on l


def slope(d, gamma, step=1e-9):
    return abs(push(d + step, gamma) - push(d - step, gamma)) / (2 * step)


def knee(d, gamma, capped_slope):
    """The largest distance in [d, x] where the push's slope is still the capped one, by a
    fine scan of the numerical slope, refined by bisection."""
    grid = np.linspace(d, ACTIVATION_M - 1e-9, 20001)
    above = np.array([slope(g, gamma) > capped_slope for g in grid])
    if above.all():
        return ACTIVATION_M
    last = np.nonzero(above)[0]
    low = grid[last[-1]] if last.size else d
    high = grid[min(last[-1] + 1, grid.size - 1)] if last.size else grid[1]
    for _ in range(60):
        middle = 0.5 * (low + high)
        if slope(middle, gamma) > capped_slope:
            low = middle
        else:
            high = middle
    return 0.5 * (low + high)


@pytest.mark.parametrize("gamma", [1.0, 2.0, 3.0])
@pytest.mark.parametrize("distance_m", [0.004, 0.012, 0.03])
@pytest.mark.parametrize("factor", [0.05, 0.3, 0.8])
def test_the_capped_push_follows_eq_19_to_its_knee_then_continues_linearly(gamma, distance_m, factor):
    capped_slope = factor * slope(distance_m, gamma)
    d_knee = knee(distance_m, gamma, capped_slope)
    expected = push(d_knee, gamma) + capped_slope * (d_knee - distance_m) if d_knee < ACTIVATION_M \
        else capped_slope * (ACTIVATION_M - distance_m)
    scale = knee_push_scale(distance_m, ACTIVATION_M, gamma, factor)
    assert scale * push(distance_m, gamma) == pytest.approx(expected, rel=1e-5)
    assert 0.0 < scale < 1.0  # weaker than eq. (19) where its slope is steeper than the cap


def test_an_uncapped_factor_leaves_the_push_as_it_is():
    assert knee_push_scale(0.01, ACTIVATION_M, 2.0, 1.0) == 1.0
    assert knee_push_scale(0.01, ACTIVATION_M, 2.0, 1.5) == 1.0


@pytest.mark.parametrize("gamma", [1.0, 2.0])
def test_the_capped_push_still_grows_towards_the_wall(gamma):
    """At a fixed capped slope the knee is fixed, and below it the push grows linearly:
    every step towards the wall pushes harder."""
    d_start = 0.02
    capped_slope = 0.2 * slope(d_start, gamma)
    d_knee = knee(d_start, gamma, capped_slope)
    forces = []
    for d in np.linspace(d_start, 0.002, 10):
        factor = capped_slope / slope(d, gamma)
        forces.append(knee_push_scale(d, ACTIVATION_M, gamma, factor) * push(d, gamma))
        assert forces[-1] == pytest.approx(push(d_knee, gamma) + capped_slope * (d_knee - d), rel=1e-4)
    assert np.all(np.diff(forces) > 0.0)


def c3_push(controller, height_m):
    """(the flange's push from wall C3 along +z, N; the tick) with the flange height_m above C3."""
    q = flange_at(controller, 0.35, 0.1 + height_m)
    tick = controller.compute_checked(q, np.full(7, 1e-3), controller.ee_pose(q), 1.0, PERIOD_S)
    contact = next(c for c in tick.wall_contacts if c.wall == "C3" and c.point == "flange")
    return float(contact.force_world_n[2]), tick


def eq_19_push(height_m):
    """l σ(d) d with C3's Table I values (l = 10 N/m, γ = 2, x = 5 cm)."""
    return 10.0 * repulsive_potential(height_m, ACTIVATION_M, 2.0) * height_m


def test_the_cap_binds_near_a_wall_with_three_ticks_of_delay_and_not_with_none():
    """With no delay the stability budget holds eq. (19)'s push at 8 mm; with three ticks
    the push there is capped, still pushes away, and still grows towards the wall."""
    undelayed, tick = c3_push(controller_for(0), 0.008)
    assert tick.capped_wall_pairs == 0
    assert undelayed == pytest.approx(eq_19_push(0.008), rel=1e-4)
    delayed = controller_for(3)
    forces = []
    for height in (0.012, 0.008, 0.006):
        force, tick = c3_push(delayed, height)
        forces.append(force)
        assert tick.capped_wall_pairs >= 1, f"not capped at {height} m"
        assert 0.0 < force < eq_19_push(height), f"{height} m: {force} N against eq. (19)'s {eq_19_push(height)} N"
    assert np.all(np.diff(forces) > 0.0), forces


def test_the_paper_gains_leave_the_walls_uncapped():
    force, tick = c3_push(controller_for(3, stability_caps=False), 0.008)
    assert tick.capped_wall_pairs == 0
    assert force == pytest.approx(eq_19_push(0.008), rel=1e-4)


def test_with_one_tick_of_delay_the_walls_own_damping_lets_eq_19_push_through_at_8_mm():
    """The cap credits the damping that comes with the walls' stiffness (the stiffness
    bound grows with the damping): without that credit the push at 8 mm would be capped
    to ~280 N with one tick of delay."""
    force, tick = c3_push(controller_for(1), 0.008)
    assert tick.capped_wall_pairs == 0
    assert force == pytest.approx(eq_19_push(0.008), rel=1e-4)


def test_a_capped_pair_reports_its_capped_slope_and_push_scale():
    """The pair table of a capped pair: the push stiffness the wall's damping uses is the
    capped slope, and the force is eq. (19)'s times the knee's scale for that slope."""
    from energy_aware_controller.control.wall_pairs import PAIR_PUSH_SCALE, PAIR_SIGNED, PAIR_STIFFNESS
    from energy_aware_controller.control.wall_potential import push_stiffness_n_per_m
    force, tick = c3_push(controller_for(3), 0.008)
    table = tick.contact_table
    walls, points = tick.contact_names
    record = table[points.index("flange"), walls.index("C3")]
    distance = float(record[PAIR_SIGNED])
    uncapped_slope = push_stiffness_n_per_m(distance, ACTIVATION_M, 2.0, 10.0)
    factor = record[PAIR_STIFFNESS] / uncapped_slope
    assert 0.0 < factor < 1.0
    assert record[PAIR_PUSH_SCALE] == pytest.approx(knee_push_scale(distance, ACTIVATION_M, 2.0, factor), rel=1e-12)
    assert force == pytest.approx(record[PAIR_PUSH_SCALE] * eq_19_push(distance), rel=1e-9)
