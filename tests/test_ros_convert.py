"""Message conversions (issue 11): Image <-> array (rgb8 / bgr8 / 16UC1 / 32FC1, row padding, big-endian),
CameraInfo <-> PinholeCamera with plumb_bob distortion, TwistStamped frames, TransformStamped. No roscore needed;
skips where the ROS message packages do not import."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3
from harvest_servo.ros import convert as c

pytestmark = pytest.mark.skipif(c.ROS_IMPORT_ERROR is not None, reason=str(c.ROS_IMPORT_ERROR))


def _rgb(rng: np.random.Generator) -> np.ndarray:
    return rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)


def test_rgb8_and_bgr8_round_trip_in_rgb_order():
    rgb = _rgb(np.random.default_rng(0))
    m = c.rgb_to_image(rgb, 12.5, "camera_hand")
    assert (m.encoding, m.height, m.width, m.step, m.header.frame_id) == ("rgb8", 5, 7, 21, "camera_hand")
    assert m.header.stamp.to_sec() == pytest.approx(12.5)
    np.testing.assert_array_equal(c.image_to_rgb(m), rgb)
    b = c.rgb_to_image(rgb, 0.0, "x", encoding="bgr8")
    np.testing.assert_array_equal(c.image_to_array(b), rgb[..., ::-1])
    np.testing.assert_array_equal(c.image_to_rgb(b), rgb)


def test_padded_rows_and_big_endian_are_read():
    rgb = _rgb(np.random.default_rng(1))
    m = c.rgb_to_image(rgb)
    pad = 3
    m.data = b"".join(bytes(m.data[r * 21:(r + 1) * 21]) + b"\xff" * pad for r in range(5))
    m.step = 21 + pad
    np.testing.assert_array_equal(c.image_to_rgb(m), rgb)
    d = np.arange(12, dtype=np.float32).reshape(3, 4) / 7
    be = c.depth_to_image(d)
    be.data = d.astype(">f4").tobytes()
    be.is_bigendian = 1
    np.testing.assert_array_equal(c.image_to_depth_m(be), d)
    mm = c.depth_to_image(np.full((2, 2), 1.234), encoding="16UC1")
    mm.data = np.full((2, 2), 1234, ">u2").tobytes()
    mm.is_bigendian = 1
    np.testing.assert_allclose(c.image_to_depth_m(mm), 1.234)


def test_depth_encodings():
    d = np.array([[0.5, np.nan], [1.25, 70.0]])
    f = c.depth_to_image(d)
    assert (f.encoding, f.step) == ("32FC1", 8)
    np.testing.assert_array_equal(c.image_to_depth_m(f), d.astype(np.float32))
    u = c.depth_to_image(d, encoding="16UC1")
    assert (u.encoding, u.step) == ("16UC1", 4)
    np.testing.assert_array_equal(c.image_to_array(u), [[500, 0], [1250, 0]])  # NaN and > 65.535 m: no return
    back = c.image_to_depth_m(u)
    assert back[0, 0] == pytest.approx(0.5) and np.isnan(back[0, 1]) and np.isnan(back[1, 1])


def test_bad_images_raise_naming_the_field():
    m = c.rgb_to_image(_rgb(np.random.default_rng(2)))
    m.encoding = "yuv422"
    with pytest.raises(InvalidParameterError, match="encoding"):
        c.image_to_array(m)
    m = c.rgb_to_image(_rgb(np.random.default_rng(2)))
    m.step = 10
    with pytest.raises(InvalidParameterError, match="step"):
        c.image_to_array(m)
    with pytest.raises(InvalidParameterError, match="shape"):
        c.array_to_image(np.zeros((4, 4)), "rgb8")
    with pytest.raises(InvalidParameterError, match="depth image"):
        c.image_to_depth_m(c.rgb_to_image(_rgb(np.random.default_rng(2))))


def test_camera_info_round_trip_with_distortion():
    K = np.array([[764.46, 0, 324.22], [0, 767.6, 229.66], [0, 0, 1]])
    cam = PinholeCamera.from_opencv(K, np.array([-0.12, 0.03, 0.001, -0.002, 0.004]), (640, 480))
    m = c.model_to_camera_info(cam, "camera_hand", 3.0)
    assert m.distortion_model == "plumb_bob" and m.header.frame_id == "camera_hand"
    assert list(m.P) == [764.46, 0, 324.22, 0, 0, 767.6, 229.66, 0, 0, 0, 1, 0]
    back = c.camera_info_to_model(m)
    np.testing.assert_array_equal(back.K, cam.K)
    assert back.distortion == cam.distortion and (back.width, back.height) == (640, 480)
    m.D = []  # an uncalibrated driver: no distortion
    assert not c.camera_info_to_model(m).has_distortion
    m.D = [0.1, 0.2]
    with pytest.raises(InvalidParameterError, match="D"):
        c.camera_info_to_model(m)


def test_twist_stamped_keeps_frame_and_refuses_nan():
    m = c.twist_to_msg(np.array([0.1, -0.2, 0.3]), np.array([0.0, 0.5, -1.0]), "camera_hand", 4.25)
    v, w, frame, stamp = c.twist_from_msg(m)
    np.testing.assert_array_equal(v, [0.1, -0.2, 0.3])
    np.testing.assert_array_equal(w, [0.0, 0.5, -1.0])
    assert (frame, stamp) == ("camera_hand", pytest.approx(4.25))
    with pytest.raises(InvalidParameterError, match="finite"):
        c.twist_to_msg(np.array([np.nan, 0, 0]), np.zeros(3), "camera_hand", 0.0)


@pytest.mark.parametrize("axis_angle", [[0.0, 0.0, 0.0], [0.3, -0.2, 0.9], [np.pi - 1e-3, 0.0, 0.0],
                                        [0.0, 2.0, 2.0]])
def test_transform_round_trip(axis_angle):
    P = SE3(exp_so3(np.array(axis_angle)), np.array([0.3, -0.15, 0.45]))
    m = c.pose_to_transform(P, "base", "camera_hand", 1.0)
    assert (m.header.frame_id, m.child_frame_id) == ("base", "camera_hand")
    back = c.transform_to_pose(m)
    np.testing.assert_allclose(back.R, P.R, atol=1e-12)
    np.testing.assert_allclose(back.t, P.t)
