"""Finite-difference checks of the image Jacobians (14)-(16) and the rotation error (9)-(11)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.analysis.image_jacobian import J_v, J_v_double_prime, J_v_prime, J_w, interaction_matrix
from harvest_servo.analysis.rotation_error import L_w, det_L_w, rotation_error
from harvest_servo.cameras.pinhole import MEHTA_CIH
from harvest_servo.geometry.se3 import integrate_body_twist

cam = MEHTA_CIH


def _image_after(X, v, w, h):
    R, t = integrate_body_twist(np.eye(3), np.zeros(3), v, w, h)
    Xc = R.T @ (X - t)
    p, z = cam.project(Xc)
    return p, z


def test_interaction_matrix_finite_difference():
    rng = np.random.default_rng(0)
    for _ in range(20):
        X = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2), rng.uniform(0.3, 2.0)])
        v, w = rng.normal(size=3), rng.normal(size=3)
        p0, z0 = cam.project(X)
        h = 1e-6
        pp, _ = _image_after(X, v, w, h)
        pm, _ = _image_after(X, v, w, -h)
        fd = (pp - pm) / (2 * h)
        L = interaction_matrix(p0, z0, cam)
        np.testing.assert_allclose(fd, L @ np.concatenate([v, w]), rtol=1e-5, atol=1e-4)
        # (14): p_dot = -(1/z) J_v v - J_w w
        np.testing.assert_allclose(fd, -J_v(p0, cam) @ v / z0 - J_w(p0, cam) @ w, rtol=1e-5, atol=1e-4)


def test_split_jacobian_16():
    p = np.array([200.0, 50.0])
    Jv = J_v(p, cam)
    np.testing.assert_allclose(Jv[:, :2], J_v_prime(cam))
    np.testing.assert_allclose(Jv[:, 2], J_v_double_prime(p, cam))


def test_jacobians_batched():
    P = np.array([[10.0, 20.0], [300.0, 200.0]])
    np.testing.assert_allclose(J_v(P, cam)[1], J_v(P[1], cam))
    np.testing.assert_allclose(J_w(P, cam)[0], J_w(P[0], cam))


theta = st.floats(0.0, np.pi - 1e-3)
axis = st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda a: np.linalg.norm(a) > 0.1)


@given(axis, theta)
@settings(max_examples=80, deadline=None)
def test_L_w_properties(a, th):
    u = np.array(a) / np.linalg.norm(a)
    L = L_w(u, th)
    np.testing.assert_allclose(np.linalg.det(L), det_L_w(th), rtol=1e-9)
    e = u * th
    np.testing.assert_allclose(L @ e, e, atol=1e-12)


def test_rotation_error_definition_and_rate():
    m = np.array([0.3, -0.2, 1.0])
    err = rotation_error(m)
    n = m / np.linalg.norm(m)
    assert np.isclose(err.theta, np.arccos(n[2]))
    np.testing.assert_allclose(err.u, np.cross(n, [0, 0, 1]) / np.linalg.norm(np.cross(n, [0, 0, 1])))
    # sign convention: rotating the camera about +u increases theta at unit rate; d/dt e^T e = 2 e^T w
    rng = np.random.default_rng(2)
    for _ in range(10):
        w = rng.normal(size=3)
        h = 1e-6
        ep = rotation_error(_rotated(m, w, h)).e_w
        em = rotation_error(_rotated(m, w, -h)).e_w
        dnorm2 = (ep @ ep - em @ em) / (2 * h)
        np.testing.assert_allclose(dnorm2, 2 * err.e_w @ w, rtol=1e-5, atol=1e-7)


def _rotated(m, w, h):
    R, _ = integrate_body_twist(np.eye(3), np.zeros(3), np.zeros(3), w, h)
    return R.T @ m


def test_rotation_error_edge_cases():
    assert np.allclose(rotation_error([0, 0, 2.0]).e_w, 0)
    back = rotation_error([0, 0, -1.0])
    assert np.isclose(back.theta, np.pi) and np.isclose(np.linalg.norm(back.u), 1)
    batch = rotation_error(np.array([[0, 0, 1.0], [1.0, 0, 0]]))
    assert np.isclose(batch.theta[1], np.pi / 2)


def test_L_w_is_the_jacobian_of_the_angle_axis_error():
    """(10)-(11): for a rotation error theta u = log(R), d(theta u)/dt = L_w w under R <- exp(w dt) R."""
    from harvest_servo.geometry.so3 import exp_so3, log_so3

    rng = np.random.default_rng(4)
    for _ in range(20):
        e0 = rng.normal(size=3)
        e0 *= rng.uniform(0.1, 2.5) / np.linalg.norm(e0)
        R0 = exp_so3(e0)
        w = rng.normal(size=3)
        h = 1e-6
        fd = (log_so3(exp_so3(w * h) @ R0) - log_so3(exp_so3(-w * h) @ R0)) / (2 * h)
        th = np.linalg.norm(e0)
        np.testing.assert_allclose(fd, L_w(e0 / th, th) @ w, rtol=1e-5, atol=1e-7)
