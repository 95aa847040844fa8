"""The translational spring kernel (eqs. 17–18, the K_t/G_t part of eqs. 5–6) *adds* its
body wrench to the output it is given, as documented: a caller can sum several springs
(the spatial spring's terms, a wall's field) into one wrench."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.model.so3 import antisymmetric_part, skew, unskew
from energy_aware_controller.control.spatial_spring import co_stiffness, translational_spring_body_wrench
from helpers import random_spd

pytestmark = pytest.mark.core


def printed_wrench(k_t, r, p, factor):
    """Eqs. (5)–(6)'s translational terms as printed, for the spring factor · K_t."""
    g_t = co_stiffness(factor * k_t)
    p_hat = skew(p)
    f_hat = -r.T @ antisymmetric_part(g_t @ p_hat) @ r - antisymmetric_part(g_t @ r.T @ p_hat @ r)
    m_hat = -antisymmetric_part(g_t @ r.T @ p_hat @ p_hat @ r)
    return np.concatenate((unskew(f_hat), unskew(m_hat)))


@pytest.mark.parametrize("seed", range(3))
def test_the_wrench_is_added_to_what_the_output_holds(seed):
    rng = np.random.default_rng(40 + seed)
    k_t = random_spd(rng, 800.0)
    r, p, factor = pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.2, 0.6
    before = rng.normal(size=6) * 50.0
    wrench = before.copy()
    translational_spring_body_wrench(k_t, co_stiffness(k_t), r, p, factor, wrench)
    np.testing.assert_allclose(wrench - before, printed_wrench(k_t, r, p, factor), rtol=1e-10, atol=1e-9)
