import numpy as np

from harvest_servo.estimation.fixed_camera import FixedCameraEstimator
from harvest_servo.control.gains import MEHTA_SIMULATION, GainTable
from harvest_servo.control.supervisor import SupervisorConfig
from harvest_servo.experiments.mehta2016.reproduction import SEED_CAM_T, SEED_FRUIT, SEED_R
from harvest_servo.cameras.pinhole import MEHTA_CIH, MEHTA_FIXED
from harvest_servo.analysis.depth_from_size import FruitGeometry, projected_area
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3
from harvest_servo.worlds.citrus_loop import CitrusScene, LoopTiming, run_citrus_loop
from harvest_servo.worlds.free_camera import FreeCameraWorld
from harvest_servo.worlds.fruit_motion import PendulumSway

SPHERE = FruitGeometry(0.075, 0.075)


def test_noise_free_detection_recovers_the_fruit_in_the_base_frame():
    pose = SE3(exp_so3([0.05, -0.1, 0.02]), np.array([0.1, -0.2, 0.0]))
    est = FixedCameraEstimator(MEHTA_FIXED, pose, SPHERE)
    fruit_b = pose.apply(MEHTA_FIXED.backproject(np.array([[250.0, 60.0], [40.0, 200.0]]), np.array([2.5, 1.5])))
    Xf = pose.inverse().apply(fruit_b)
    p, z = MEHTA_FIXED.project(Xf)
    e = est.estimate(p, projected_area(z, MEHTA_FIXED.fx, MEHTA_FIXED.fy, SPHERE))
    assert e.valid.all()
    np.testing.assert_allclose(e.m_b, fruit_b, atol=1e-5)  # fx != fy: (5) averages two depths


def test_invalid_detection_flagged_not_raised():
    est = FixedCameraEstimator(MEHTA_FIXED, SE3.identity(), SPHERE)
    e = est.estimate(np.array([[np.nan, 1.0], [100.0, 100.0], [-5.0, 10.0]]), np.array([500.0, -1.0, 500.0]))
    assert not e.valid.any() and np.all(np.isnan(e.m_b))


def test_loop_with_a_fixed_camera_estimate_reaches_a_still_fruit():
    scene = CitrusScene(SEED_FRUIT[None], SEED_FRUIT[None], PendulumSway(0.0), SPHERE, pixel_noise_px=1.0,
                        fixed_camera=(MEHTA_FIXED, SE3.identity()))
    world = FreeCameraWorld(SEED_R[None], SEED_CAM_T[None])
    tr = run_citrus_loop(world, scene, MEHTA_CIH, GainTable.stack([MEHTA_SIMULATION], [True]), SupervisorConfig(),
                         LoopTiming(dt=1e-3, controller_period=1e-3, camera_period=1e-3, duration_s=3.0),
                         np.random.default_rng(0))
    assert np.any(tr.phase == 2)  # REACHED: the IR switch fired
    assert np.all(np.isfinite(tr.v_c))
