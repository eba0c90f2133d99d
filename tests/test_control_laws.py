import numpy as np
import pytest

from harvest_servo.analysis.image_jacobian import J_v_double_prime, J_v_prime
from harvest_servo.cameras.pinhole import MEHTA_CIH
from harvest_servo.control.gains import MEHTA_EXPERIMENT, MEHTA_SIMULATION, GainTable, RobustGains, preset
from harvest_servo.control.robust_rotation import RobustRotationController, rotation_law
from harvest_servo.control.robust_translation import RobustTranslationController, translation_law
from harvest_servo.errors import ConfigurationError, HarvestServoError, InvalidGainError

cam = MEHTA_CIH
g = MEHTA_SIMULATION


def test_presets_in_si():
    assert g.k_w == 0.5 and g.gamma_w == 2 and g.eps_w == 0.1
    assert g.k_p == 2 and g.k_z == 4 and g.eps_p == 5 and g.gamma_p == 25
    assert np.isclose(g.eps_z, 10e-6) and np.isclose(g.gamma_d, 0.010) and np.isclose(g.w, 0.5e-3)
    assert g.alpha == 1.1
    assert MEHTA_EXPERIMENT.k_w == 4 and MEHTA_EXPERIMENT.gamma_p == 50 and MEHTA_EXPERIMENT.alpha == 1.0
    assert preset("experiment") is MEHTA_EXPERIMENT
    with pytest.raises(ConfigurationError, match="simulation"):
        preset("nope")


@pytest.mark.parametrize("field,value", [("k_w", -1.0), ("eps_p", 0.0), ("gamma_p", -3.0), ("alpha", 0.5),
                                         ("k_z1_fraction", 1.0), ("k_p", float("nan"))])
def test_invalid_gains_raise_typed(field, value):
    kw = g.to_dict()
    kw[field] = value
    with pytest.raises(InvalidGainError, match=field) as ei:
        RobustGains(**kw)
    assert isinstance(ei.value, ValueError) and isinstance(ei.value, HarvestServoError)
    assert "range" in str(ei.value)


def test_rotation_law_eq12():
    e = np.array([0.1, -0.2, 0.0])
    n = np.linalg.norm(e)
    expected = -g.k_w * e - e * g.gamma_w**2 / (n * g.gamma_w + g.eps_w)
    np.testing.assert_allclose(rotation_law(e, g.k_w, g.gamma_w, g.eps_w), expected)
    ng = g.non_robust()
    np.testing.assert_array_equal(rotation_law(e, ng.k_w, ng.gamma_w, ng.eps_w), -g.k_w * e)  # exactly the P term
    cmd = RobustRotationController(g).step(np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(cmd.w_c, 0.0)


def test_translation_law_gives_closed_loops_21_24():
    """Substituting (20)+(23) into the open loops (15), (19) gives (21), (24) for any depth ratio xi."""
    p = np.array([190.0, 80.0])
    z_true, xi = 0.8, 1.15
    z_hat = xi * z_true
    cmd = translation_law(p, z_hat, cam, 0.15, g)
    e1, e2 = cmd.e_v1, cmd.e_v2
    v_xy, vcz = cmd.v_c[:2], cmd.v_c[2]
    p_dot = -(J_v_prime(cam) @ v_xy) / z_true - J_v_double_prime(p, cam) * vcz / z_true
    ax = g.alpha * xi
    n1 = np.linalg.norm(e1)
    expected24 = -ax * g.k_p * e1 - ax * e1 * g.gamma_p**2 / (n1 * g.gamma_p + g.eps_p)
    np.testing.assert_allclose(p_dot, expected24, rtol=1e-10)
    # (20) itself
    expected20 = g.k_z * e2 + e2 * g.gamma_d**2 / (abs(e2) * g.gamma_d + g.eps_z) - g.w * n1**2
    assert np.isclose(vcz, expected20)
    # (21): e_v2_dot = -alpha xi v_cz (static fruit)
    assert np.isclose(-ax * vcz, -ax * g.k_z * e2 - ax * e2 * g.gamma_d**2 / (abs(e2) * g.gamma_d + g.eps_z)
                      + ax * g.w * n1**2)


def test_nonrobust_equals_zero_gammas():
    """"Non-robust" is expressed once: the same laws with zero gammas, which drop exactly the robust terms."""
    p = np.array([100.0, 150.0])
    a = translation_law(p, 0.7, cam, 0.15, g.non_robust()).v_c
    e1 = p - cam.principal_point
    n1sq = float(e1 @ e1)
    e2 = g.alpha * 0.7 - 0.15
    vcz = g.k_z * e2 - g.w * n1sq
    expected = np.r_[(g.alpha * 0.7 * g.k_p * e1 + e1 * vcz) / cam.focal, vcz]
    np.testing.assert_allclose(a, expected, rtol=1e-14)
    table = GainTable.stack([g, g], [True, False])
    c = translation_law(np.stack([p, p]), np.array([0.7, 0.7]), cam, 0.15, table).v_c
    np.testing.assert_allclose(c[1], a)
    full = translation_law(p, 0.7, cam, 0.15, g).v_c
    np.testing.assert_allclose(c[0], full)
    assert not np.allclose(full, a)


def test_translation_controller_wrapper_centred_fruit_only_moves_along_axis():
    c = RobustTranslationController(g, cam, 0.15)
    cmd = c.step(cam.principal_point, 1.0)
    np.testing.assert_allclose(cmd.v_c[:2], 0.0)
    assert cmd.v_c[2] > 0  # towards the fruit


def test_gain_table_length_mismatch():
    with pytest.raises(InvalidGainError):
        GainTable.stack([g], [True, False])
