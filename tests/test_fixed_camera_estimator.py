import numpy as np

from harvest_servo.analysis.depth_from_size import FruitGeometry, projected_area
from harvest_servo.cameras.pinhole import MEHTA_FIXED
from harvest_servo.estimation.fixed_camera import FixedCameraEstimator
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3

SPHERE = FruitGeometry(0.075, 0.075)


def test_noise_free_detection_recovers_the_fruit_in_the_base_frame():
    pose = SE3(exp_so3([0.05, -0.1, 0.02]), np.array([0.1, -0.2, 0.0]))
    est = FixedCameraEstimator(MEHTA_FIXED, pose, SPHERE)
    fruit_b = pose.apply(MEHTA_FIXED.backproject(np.array([[250.0, 60.0], [40.0, 200.0]]), np.array([2.5, 1.5])))
    Xf = pose.inverse().apply(fruit_b)
    p, z = MEHTA_FIXED.project(Xf)
    e = est.estimate(p, projected_area(z, MEHTA_FIXED, SPHERE))
    assert e.valid.all()
    np.testing.assert_allclose(e.m_b, fruit_b, atol=1e-5)  # fx != fy: (5) averages two depths


def test_invalid_detection_flagged_not_raised():
    est = FixedCameraEstimator(MEHTA_FIXED, SE3.identity(), SPHERE)
    e = est.estimate(np.array([[np.nan, 1.0], [100.0, 100.0], [-5.0, 10.0]]), np.array([500.0, -1.0, 500.0]))
    assert not e.valid.any() and np.all(np.isnan(e.m_b))
