import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.analysis.fruit_estimate import base_to_cih, fixed_camera_estimate, fixed_to_cih
from harvest_servo.cameras.pinhole import MEHTA_CIH, PinholeCamera, add_pixel_noise
from harvest_servo.errors import HarvestServoError, InvalidParameterError
from harvest_servo.geometry.se3 import SE3, integrate_body_twist
from harvest_servo.geometry.so3 import exp_so3, is_rotation, log_so3, project_to_so3, rotation_between, skew

vec3 = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3).map(np.array)


@given(vec3)
@settings(max_examples=60, deadline=None)
def test_exp_log_roundtrip(w):
    R = exp_so3(w)
    assert is_rotation(R)
    th = np.linalg.norm(w)
    if th < np.pi - 1e-3:
        np.testing.assert_allclose(log_so3(R), w, atol=1e-8)


def test_skew_is_cross():
    a, b = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.1, -4.0])
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b))


def test_log_near_pi():
    w = np.array([0.0, np.pi, 0.0])
    np.testing.assert_allclose(exp_so3(log_so3(exp_so3(w))), exp_so3(w), atol=1e-8)


def test_integrate_body_twist_matches_fine_euler():
    rng = np.random.default_rng(1)
    R0, t0 = exp_so3(rng.normal(size=3)), rng.normal(size=3)
    v, w = rng.normal(size=3), rng.normal(size=3)
    R1, t1 = integrate_body_twist(R0, t0, v, w, 0.5)
    R, t = R0.copy(), t0.copy()
    n = 20000
    for _ in range(n):
        t = t + R @ v * (0.5 / n)
        R = R @ exp_so3(w * 0.5 / n)
    np.testing.assert_allclose(R1, R, atol=1e-4)
    np.testing.assert_allclose(t1, t, atol=1e-4)


def test_pose_inverse_compose():
    P = SE3(exp_so3([0.1, 0.2, -0.3]), np.array([1.0, 2.0, 3.0]))
    I = P.compose(P.inverse())
    np.testing.assert_allclose(I.R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(I.t, 0, atol=1e-12)
    with pytest.raises(InvalidParameterError):
        SE3.checked(np.ones((3, 3)), np.zeros(3))


def test_project_backproject_roundtrip_and_behind():
    cam = MEHTA_CIH
    X = np.array([[0.1, -0.05, 1.2], [0.0, 0.0, 0.3]])
    p, z = cam.project(X)
    np.testing.assert_allclose(cam.backproject(p, z), X)
    p_b, _ = cam.project(np.array([0.1, 0.0, -1.0]))
    assert np.all(np.isnan(p_b))
    assert not cam.in_image(p_b)
    assert cam.in_image(cam.principal_point)


def test_camera_validation_names_field():
    with pytest.raises(InvalidParameterError, match="fx"):
        PinholeCamera(-1.0, 100.0, 10.0, 10.0, 20, 20)
    with pytest.raises(ValueError, match="u0"):
        PinholeCamera(100.0, 100.0, 50.0, 10.0, 20, 20)
    assert issubclass(InvalidParameterError, HarvestServoError)


def test_pixel_noise_is_seeded():
    a = add_pixel_noise(np.zeros((100, 2)), 1.0, np.random.default_rng(3))
    b = add_pixel_noise(np.zeros((100, 2)), 1.0, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert 0.7 < a.std() < 1.3


def test_fixed_to_cih_and_identity_uncertainty():
    R_r = exp_so3([0.2, -0.1, 0.4])
    t_r = np.array([0.1, 0.2, 0.3])
    m_b = np.array([0.5, 0.4, 2.5])
    m_c = base_to_cih(m_b, R_r, t_r)
    np.testing.assert_allclose(R_r @ m_c + t_r, m_b)
    np.testing.assert_allclose(fixed_to_cih(m_b, np.eye(3), np.zeros(3), R_r, t_r), m_c)
    np.testing.assert_allclose(fixed_camera_estimate(m_b, MEHTA_CIH), m_b)
    est = fixed_camera_estimate(m_b, MEHTA_CIH, gamma_z=1.2)
    np.testing.assert_allclose(est, 1.2 * m_b)  # depth over-estimate scales along the ray


def test_rotation_between():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([-1.0, 0.5, 0.2])
    R = rotation_between(a, b)
    np.testing.assert_allclose(R @ a / np.linalg.norm(a), b / np.linalg.norm(b), atol=1e-12)
    assert is_rotation(project_to_so3(R + 1e-4))


def test_camera_from_matrix_and_fov():
    cam = PinholeCamera.from_matrix(MEHTA_CIH.K, 320, 240)
    assert cam == MEHTA_CIH
    hx, hy = cam.half_fov
    assert np.isclose(np.tan(hx) * cam.fx, min(cam.u0, cam.width - cam.u0))
    assert np.isclose(np.tan(hy) * cam.fy, min(cam.v0, cam.height - cam.v0))
    with pytest.raises(InvalidParameterError, match="skew"):
        PinholeCamera.from_matrix(np.array([[1.0, 0.1, 1.0], [0, 1.0, 1.0], [0, 0, 1.0]]), 4, 4)
