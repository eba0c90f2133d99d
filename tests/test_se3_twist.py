"""The one SE(3) type and the frame-tagged twist: composition, inverse, exp/log, adjoint (the seed's (8))."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.errors import InvalidParameterError
from harvest_servo.geometry.se3 import SE3, twist_transform
from harvest_servo.geometry.so3 import exp_so3, rot_x, rot_y, rot_z
from harvest_servo.geometry.twist import Twist

vec = st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3).map(np.array)


def _pose(r, t):
    return SE3(exp_so3(r), t)


@given(vec, vec, vec, vec)
@settings(max_examples=60, deadline=None)
def test_compose_inverse_apply(r1, t1, r2, t2):
    A, B = _pose(r1, t1), _pose(r2, t2)
    x = np.array([0.3, -0.2, 1.1])
    np.testing.assert_allclose((A @ B).apply(x), A.apply(B.apply(x)), atol=1e-12)
    np.testing.assert_allclose((A @ A.inverse()).matrix(), np.eye(4), atol=1e-12)
    np.testing.assert_allclose(A.apply_inverse(A.apply(x)), x, atol=1e-12)
    np.testing.assert_allclose((A @ B).matrix(), A.matrix() @ B.matrix(), atol=1e-12)


@given(vec, vec)
@settings(max_examples=60, deadline=None)
def test_exp_log_round_trip(rho, phi):
    phi = phi * (2.5 / max(2.5, float(np.linalg.norm(phi))))  # keep |phi| < pi
    P = SE3.exp(np.r_[rho, phi])
    np.testing.assert_allclose(P.log(), np.r_[rho, phi], atol=1e-9)


def test_batched_operations_match_single():
    rng = np.random.default_rng(0)
    R = exp_so3(rng.normal(size=(5, 3)))
    t = rng.normal(size=(5, 3))
    P = SE3(R, t)
    x = rng.normal(size=(5, 3))
    for b in range(5):
        np.testing.assert_allclose(P.apply(x)[b], P[b].apply(x[b]), atol=1e-12)
        np.testing.assert_allclose(P.inverse().t[b], P[b].inverse().t, atol=1e-12)
        np.testing.assert_allclose((P @ P).R[b], (P[b] @ P[b]).R, atol=1e-12)
    assert P.batch_shape == (5,)


def test_adjoint_is_eq_8_and_transforms_twists_of_a_rigid_body():
    """A camera rigidly mounted on an end-effector: the camera's body twist from the ee's (finite differences)."""
    rng = np.random.default_rng(3)
    cam_T_ee = _pose(rng.normal(size=3), rng.normal(size=3))
    np.testing.assert_allclose(cam_T_ee.adjoint(), twist_transform(cam_T_ee.R, cam_T_ee.t))
    w_T_ee = _pose(rng.normal(size=3), rng.normal(size=3))
    xi_ee = Twist(rng.normal(size=3), rng.normal(size=3), "ee")
    xi_cam = xi_ee.expressed_in("cam", cam_T_ee)
    assert xi_cam.frame == "cam"
    h = 1e-6
    w_T_cam = w_T_ee @ cam_T_ee.inverse()
    after = w_T_ee.integrate(xi_ee.v, xi_ee.w, h) @ cam_T_ee.inverse()
    rel = w_T_cam.inverse() @ after
    np.testing.assert_allclose(rel.log() / h, xi_cam.vector(), atol=1e-5)


def test_twist_algebra_and_frames():
    a = Twist(np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), "cam")
    b = Twist.from_vector([0, 1.0, 0, 0, 0, 0], "cam")
    np.testing.assert_array_equal((a + b).vector(), [1, 1, 0, 0, 0, 1])
    np.testing.assert_array_equal((-a).v, [-1, 0, 0])
    with pytest.raises(InvalidParameterError, match="frame"):
        a + Twist.zero("base")
    with pytest.raises(InvalidParameterError, match="6 entries"):
        Twist.from_vector([1, 2, 3], "cam")
    assert Twist.zero("cam", 4).v.shape == (4, 3)
    assert not bool(Twist(np.array([np.nan, 0, 0]), np.zeros(3), "c").is_finite())


def test_elementary_rotations():
    np.testing.assert_allclose(rot_z(0.3), exp_so3([0, 0, 0.3]), atol=1e-15)
    np.testing.assert_allclose(rot_x(-0.7), exp_so3([-0.7, 0, 0]), atol=1e-15)
    np.testing.assert_allclose(rot_y(1.1), exp_so3([0, 1.1, 0]), atol=1e-15)


def test_checked_rejects_non_rotations():
    with pytest.raises(InvalidParameterError, match="rotation"):
        SE3.checked(np.eye(3) * 2, np.zeros(3))
    with pytest.raises(InvalidParameterError, match="finite"):
        SE3.checked(np.eye(3), np.array([np.nan, 0, 0]))
    with pytest.raises(InvalidParameterError, match="4, 4"):
        SE3.from_matrix(np.eye(3))
