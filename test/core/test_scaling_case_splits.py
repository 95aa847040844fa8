"""λ of eq. (12) and β and the motion scale of eq. (15) at their case splits, with
values whose floating-point sums round: E_total = T + U and P_motion = τ_Mᵀq̇ − q̇ᵀBq̇
as the tick computes them decide the case, and the first case is exact (λ = 1, β = 1)
even where the second's formula, rounded, is a little off 1."""
import numpy as np
import pytest

from energy_aware_controller.control.damping_injection import damping_scaling_factor_from_powers, inject_damping
from energy_aware_controller.control.energy_scaling import energy_scaling_factor

pytestmark = pytest.mark.core


def test_at_e_total_equal_to_e_max_lambda_is_one():
    """Eq. (12): E_total ≤ E_max leaves the spring unscaled. With T = 0.7 J and U = 0.1 J,
    (E_max − T) / U rounds to 1 − 1.3e-15 at E_max = T + U."""
    kinetic_j, spring_j = 0.7, 0.1
    assert (kinetic_j + spring_j - kinetic_j) / spring_j < 1.0   # the second case's formula, rounded
    assert energy_scaling_factor(kinetic_j, spring_j, kinetic_j + spring_j) == 1.0
    assert energy_scaling_factor(kinetic_j, spring_j, np.nextafter(kinetic_j + spring_j, 0.0)) < 1.0


@pytest.mark.parametrize("spring_power_w, damping_power_w", [(0.8, 0.3), (1.1, 0.1)])
def test_at_motion_power_equal_to_p_max_beta_is_one(spring_power_w, damping_power_w):
    """Eq. (15): P_motion = τ_Mᵀq̇ − q̇ᵀBq̇ ≤ P_max leaves B unscaled; at P_max = P_motion
    the formula (τ_Mᵀq̇ − P_max) / q̇ᵀBq̇ rounds to 1 + 2e-16 (and 1 + 9e-16)."""
    p_max_w = spring_power_w - damping_power_w
    assert (spring_power_w - p_max_w) / damping_power_w > 1.0   # the second case's formula, rounded
    assert damping_scaling_factor_from_powers(spring_power_w, damping_power_w, p_max_w) == 1.0


def test_eq15_acts_from_a_damping_power_of_1e_minus_12_w():
    """Below q̇ᵀBq̇ = 1e-12 W there is no motion to cap (β = 1); from it eq. (15) holds:
    β = (τ_Mᵀq̇ − P_max) / q̇ᵀBq̇, the resulting power P_max."""
    spring_power_w, p_max_w = 1.0, 0.5
    beta = damping_scaling_factor_from_powers(spring_power_w, 1e-12, p_max_w)
    assert beta == pytest.approx((spring_power_w - p_max_w) / 1e-12, rel=1e-12)
    assert spring_power_w - beta * 1e-12 == pytest.approx(p_max_w, rel=1e-9)
    assert damping_scaling_factor_from_powers(spring_power_w, np.nextafter(1e-12, 0.0), p_max_w) == 1.0


def test_with_beta_capped_the_motion_scale_never_exceeds_one():
    """τ_Mᵀq̇ = 0.9 W, q̇ᵀBq̇ = 0.2 W, P_max = 0.3 W: eq. (15)'s β = 3 rounds to 3 + 4e-16,
    above a cap of 3, and the scale (P_max + 3 q̇ᵀBq̇) / τ_Mᵀq̇ = 1 rounds above 1: the cap
    scales the motion torque down, never up."""
    beta, capped, motion_scale = inject_damping(0.9, 0.2, 0.3, 3.0)
    assert capped and beta == 3.0
    assert (0.3 + 3.0 * 0.2) / 0.9 > 1.0   # the scale's formula, rounded
    assert motion_scale == 1.0
