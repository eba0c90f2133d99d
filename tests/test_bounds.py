import math

import numpy as np
import pytest

from harvest_servo.analysis import citrus_bounds as cb
from harvest_servo.analysis.disturbance_bounds import bounding_gammas
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.gains import MEHTA_SIMULATION
from harvest_servo.errors import InvalidParameterError

g = MEHTA_SIMULATION


def test_ultimate_bounds_exact():
    assert math.isclose(cb.rotation_ultimate_bound(0.5, 0.1), math.sqrt(0.2))
    assert math.isclose(cb.rotation_ultimate_bound(0.5, 0.1, lam1=0.5, lam2=1.0), math.sqrt(0.4))
    assert math.isclose(cb.image_ultimate_bound(2.0, 5.0, 1.1), math.sqrt(5.0 / 2.2))
    zeta = 2.0
    ev2 = cb.depth_ultimate_bound(2.0, 2.0, 1e-5, 5e-4, zeta, 1.1)
    assert math.isclose(ev2, math.sqrt(1 / (1.1 * 2.0) * (1.1 * 5e-4**2 * zeta**2 / 8.0 + 1e-5)))
    delta = cb.depth_delta(2.0, 2.0, 1e-5, 5e-4, zeta, 1.1)
    assert math.isclose(delta, math.sqrt(5e-4**2 * zeta**2 / 16 + 1e-5 / 2.2))


def test_envelopes_start_at_initial_error_and_decay_to_bound():
    t = np.array([0.0, 100.0])
    env = cb.rotation_error_envelope(t, 0.8, 0.5, 0.1)
    assert env[0] >= 0.8 - 1e-12 and math.isclose(env[1], cb.rotation_ultimate_bound(0.5, 0.1), rel_tol=1e-9)
    env = cb.image_error_envelope(t, 100.0, 2.0, 5.0, 1.1)
    assert env[0] >= 100.0 and math.isclose(env[1], cb.image_ultimate_bound(2.0, 5.0, 1.1), rel_tol=1e-9)


def test_finite_time_51_and_rigorous():
    # (51): lambda6 (log c - log b) / (alpha xi k_z1)
    t = cb.depth_time_bound(2.0, 0.01, 2.0, 2.0, 1e-5, 5e-4, 2.0, 1.1)
    assert math.isclose(t, 0.5 * (math.log(2.0) - math.log(0.5e-4)) / (1.1 * 2.0))
    tr = cb.depth_time_bound(2.0, 0.01, 2.0, 2.0, 1e-5, 5e-4, 2.0, 1.1, rigorous=True)
    assert tr > t
    assert cb.finite_time(1.0, 0.1, 1.0, 0.2, rigorous=True) == math.inf
    assert cb.finite_time(0.05, 0.1, 1.0) == 0.0
    with pytest.raises(InvalidParameterError, match="rate"):
        cb.finite_time(1.0, 0.1, 0.0)


def test_cycle_time_bound_sums_and_validity():
    ct = cb.cycle_time_bound(0.8, 2.0, 0.5, 0.01, g.k_w, g.eps_w, g.k_z1, g.k_z2, g.eps_z, g.w, 2.0, g.alpha)
    assert math.isclose(ct.total_s, ct.t_rotation_s + ct.t_depth_s)
    assert ct.valid  # 0.5 rad > e_w_inf = 0.447 rad
    ct2 = cb.cycle_time_bound(0.8, 2.0, 0.1, 0.01, g.k_w, g.eps_w, g.k_z1, g.k_z2, g.eps_z, g.w, 2.0, g.alpha)
    assert not ct2.valid


@pytest.mark.parametrize("rigorous", [True, False])
def test_gain_design_inverts_the_bound(rigorous):
    d = cb.design_gains_for_cycle_time(3.0, 0.8, 2.0, 0.1, 0.01, g.eps_w, g.eps_z, g.w, 25.0, g.alpha,
                                       rigorous=rigorous)
    assert d.bound.total_s <= 3.0 + 1e-6
    assert d.bound.valid or not rigorous
    # a longer budget never needs larger gains
    d5 = cb.design_gains_for_cycle_time(5.0, 0.8, 2.0, 0.1, 0.01, g.eps_w, g.eps_z, g.w, 25.0, g.alpha,
                                        rigorous=rigorous)
    assert d5.k_z <= d.k_z + 1e-9 and d5.k_w <= d.k_w + 1e-9


def test_bounding_gammas_bound_the_image_velocity():
    rng = np.random.default_rng(0)
    gb = bounding_gammas(0.5, PinholeCamera(380.0, 384.0, 160.0, 120.0, 320, 240), 0.14, 200.0, 1.5, 1.1)
    for _ in range(500):
        z = rng.uniform(0.14, 2.0)
        d = rng.normal(size=2)
        d *= rng.uniform(0, 200.0) / np.linalg.norm(d)
        v = rng.normal(size=3)
        v *= 0.5 / np.linalg.norm(v)
        J = np.array([[380.0, 0, -d[0]], [0, 384.0, -d[1]]])
        assert np.linalg.norm(J @ v) / z <= gb.gamma_p + 1e-9
        assert abs(1.1 * v[2]) <= gb.gamma_d + 1e-12
