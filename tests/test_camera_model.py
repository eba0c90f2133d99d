"""The one camera model: distortion in OpenCV's convention (agreement with cv2), undistortion round trip,
conversion to/from OpenCV and a ROS CameraInfo-style dict, and validation."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.cameras.pinhole import MEHTA_CIH, PinholeCamera
from harvest_servo.errors import InvalidParameterError

DIST = (-0.28, 0.09, 0.0012, -0.0008, -0.012)
CAM = PinholeCamera(600.0, 605.0, 322.0, 241.0, 640, 480, DIST)


def _points(rng, n=200):
    X = rng.uniform([-0.6, -0.45, 0.8], [0.6, 0.45, 3.0], size=(n, 3))
    return X


def test_projection_matches_opencv_project_points():
    X = _points(np.random.default_rng(0))
    K, dist, _ = CAM.to_opencv()
    ref, _ = cv2.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, dist)
    p, z = CAM.project(X)
    np.testing.assert_allclose(p, ref.reshape(-1, 2), atol=1e-9)
    np.testing.assert_array_equal(z, X[:, 2])


def test_undistortion_matches_opencv_and_round_trips():
    X = _points(np.random.default_rng(1))
    p, z = CAM.project(X)
    K, dist, _ = CAM.to_opencv()
    ref = cv2.undistortPoints(p.reshape(-1, 1, 2), K, dist,
                              criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14))
    xy = CAM.pixel_to_normalized(p)
    np.testing.assert_allclose(xy, ref.reshape(-1, 2), atol=1e-8)
    np.testing.assert_allclose(xy, X[:, :2] / X[:, 2:3], atol=1e-12)  # exact inverse of the model
    np.testing.assert_allclose(CAM.backproject(p, z), X, atol=1e-10)


@given(st.floats(-0.5, 0.5), st.floats(-0.4, 0.4))
@settings(max_examples=100, deadline=None)
def test_distort_undistort_round_trip(x, y):
    xy = np.array([x, y])
    np.testing.assert_allclose(CAM.undistort_normalized(CAM.distort_normalized(xy)), xy, atol=1e-12)


def test_zero_distortion_is_the_seed_pinhole_model():
    X = np.array([[0.1, -0.05, 1.2], [0.0, 0.0, 2.0]])
    p, _ = MEHTA_CIH.project(X)
    K = MEHTA_CIH.K
    expected = (X @ K.T)[:, :2] / X[:, 2:3]
    np.testing.assert_allclose(p, expected, rtol=1e-14)
    assert not MEHTA_CIH.has_distortion


def test_point_behind_the_camera_is_nan():
    p, z = CAM.project(np.array([0.1, 0.1, -1.0]))
    assert np.all(np.isnan(p)) and z < 0


def test_opencv_and_camera_info_round_trips():
    K, dist, size = CAM.to_opencv()
    assert PinholeCamera.from_opencv(K, dist, size) == CAM
    assert PinholeCamera.from_opencv(K, np.r_[dist, 0.0, 0.0, 0.0], size) == CAM  # 8-coefficient vector, zeros
    info = CAM.to_camera_info("cih_optical")
    assert info["distortion_model"] == "plumb_bob" and info["header"]["frame_id"] == "cih_optical"
    assert len(info["K"]) == 9 and len(info["P"]) == 12 and info["P"][3] == 0.0
    assert PinholeCamera.from_camera_info(info) == CAM
    lower = {k.lower() if k in ("D", "K", "R", "P") else k: v for k, v in info.items()}
    assert PinholeCamera.from_camera_info(lower) == CAM


def test_bad_camera_input_is_a_typed_error():
    with pytest.raises(InvalidParameterError, match="fx"):
        PinholeCamera(-1.0, 1.0, 1.0, 1.0, 10, 10)
    with pytest.raises(InvalidParameterError, match="distortion"):
        PinholeCamera(1.0, 1.0, 1.0, 1.0, 10, 10, (0.0, 0.0, 0.0))
    with pytest.raises(InvalidParameterError, match="k1"):
        PinholeCamera(1.0, 1.0, 1.0, 1.0, 10, 10, (float("nan"), 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(InvalidParameterError, match="skew"):
        PinholeCamera.from_opencv(np.array([[1.0, 0.1, 1.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]]), None, (10, 10))
    with pytest.raises(InvalidParameterError, match="plumb-bob"):
        PinholeCamera.from_opencv(CAM.K, np.r_[np.zeros(5), 0.1], (640, 480))
    with pytest.raises(InvalidParameterError, match="distortion_model"):
        PinholeCamera.from_camera_info({**CAM.to_camera_info(), "distortion_model": "equidistant"})
    with pytest.raises(InvalidParameterError, match="'K'"):
        PinholeCamera.from_camera_info({"width": 1, "height": 1, "D": []})
