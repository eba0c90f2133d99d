"""Eye-in-hand camera world on the Panda: eq. (8), twist tracking, limits, placement, a closed loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harvest_servo.errors import InvalidParameterError, UnreachableTargetError
from harvest_servo.geometry.se3 import SE3, integrate_body_twist, inverse_twist_transform, twist_transform
from harvest_servo.geometry.so3 import exp_so3, log_so3
from harvest_servo.robots.chain import forward_kinematics
from harvest_servo.robots.panda import PANDA_Q_HOME, panda
from harvest_servo.robots.resolved_rate import ResolvedRateConfig, ResolvedRateSolver
from harvest_servo.worlds.arm_world import ArmCameraWorld, ArmStepInfo, place_arm_for_camera

CHAIN = panda()
# camera 6 cm ahead of the flange, looking along the flange z axis, rotated 90 deg about it
CAM = SE3(exp_so3(np.array([0.0, 0.0, np.pi / 2])), np.array([0.06, 0.0, 0.03]))
DT = 0.01


def _body_twist_fd(P0: SE3, P1: SE3, h: float) -> np.ndarray:
    """Body twist (own frame) between two nearby poses, central-difference style (first order in h)."""
    return np.concatenate([P0.R.T @ (P1.t - P0.t) / h, log_so3(P0.R.T @ P1.R) / h])


def test_eq8_against_finite_differences_of_a_moving_rigid_body() -> None:
    rng = np.random.default_rng(0)
    ee_in_cam = CAM.inverse()  # (R_e, t_e): end-effector (flange) expressed in the camera frame
    W = twist_transform(ee_in_cam.R, ee_in_cam.t)
    for _ in range(5):
        R0, t0 = exp_so3(rng.normal(size=3)), rng.normal(size=3)
        v, w = rng.normal(size=3), rng.normal(size=3)
        h = 1e-6
        cams = []
        for s in (-h, h):
            R, t = integrate_body_twist(R0, t0, v, w, s)
            cams.append(SE3(R, t).compose(CAM))
        cam0 = SE3(R0, t0).compose(CAM)
        cam_fd = np.concatenate([  # central differences, expressed in the camera frame at time 0
            cam0.R.T @ (cams[1].t - cams[0].t) / (2 * h),
            log_so3(cams[0].R.T @ cams[1].R) / (2 * h),
        ])
        np.testing.assert_allclose(W @ np.concatenate([v, w]), cam_fd, atol=1e-7)
        np.testing.assert_allclose(inverse_twist_transform(ee_in_cam.R, ee_in_cam.t) @ W, np.eye(6), atol=1e-12)


def test_camera_pose_is_flange_times_hand_eye() -> None:
    world = ArmCameraWorld(CHAIN, PANDA_Q_HOME, CAM, DT)
    expect = forward_kinematics(CHAIN, PANDA_Q_HOME).compose(CAM)
    np.testing.assert_allclose(world.camera_pose().t, expect.t, atol=1e-12)
    np.testing.assert_allclose(world.camera_pose().R, expect.R, atol=1e-12)
    np.testing.assert_array_equal(world.camera_pose().matrix(), forward_kinematics(CHAIN, PANDA_Q_HOME, CAM).matrix())
    np.testing.assert_array_equal(world.flange_pose().matrix(), forward_kinematics(CHAIN, PANDA_Q_HOME).matrix())


def test_poses_follow_the_joints_after_steps_and_teleports() -> None:
    world = ArmCameraWorld(CHAIN, PANDA_Q_HOME, CAM, DT)
    world.camera_pose()
    world.apply_camera_twist([0.05, 0.0, 0.0], [0.0, 0.1, 0.0])
    np.testing.assert_array_equal(world.camera_pose().matrix(), forward_kinematics(CHAIN, world.q, CAM).matrix())
    q = PANDA_Q_HOME + 0.2
    world.set_q(q)
    np.testing.assert_array_equal(world.camera_pose().matrix(), forward_kinematics(CHAIN, q, CAM).matrix())
    np.testing.assert_array_equal(world.flange_pose().matrix(), forward_kinematics(CHAIN, q).matrix())


def test_step_equals_the_solver_on_the_base_frame_twist() -> None:
    """apply_camera_twist = (8)^-1, rotation into the base frame, the solver, Euler step (bit for bit)."""
    solver = ResolvedRateSolver(CHAIN, SE3(np.eye(3), np.array([0.0, 0.0, 0.1])))
    world = ArmCameraWorld(CHAIN, PANDA_Q_HOME, CAM, DT, solver)
    v_c, w_c = np.array([0.3, -0.2, 0.4]), np.array([0.5, 1.0, -0.8])
    ee_in_cam = CAM.inverse().compose(solver.tool)
    xi_ee = inverse_twist_transform(ee_in_cam.R, ee_in_cam.t) @ np.concatenate([v_c, w_c])
    R = forward_kinematics(CHAIN, PANDA_Q_HOME, solver.tool).R
    expect = solver.solve(PANDA_Q_HOME, np.concatenate([R @ xi_ee[:3], R @ xi_ee[3:]]), DT)
    info = world.apply_camera_twist(v_c, w_c)
    np.testing.assert_array_equal(info.qdot, expect.qdot)
    np.testing.assert_array_equal(info.q, np.clip(PANDA_Q_HOME + expect.qdot * DT, CHAIN.q_min, CHAIN.q_max))
    assert set(vars(info)) == {f.name for f in dataclasses.fields(ArmStepInfo)}


@pytest.mark.parametrize("use_tool_solver", [False, True])
def test_camera_moves_with_the_commanded_camera_frame_twist(use_tool_solver: bool) -> None:
    # the end-effector frame of (8) is the solver's tool (flange by default, or a TCP 0.1 m past it)
    solver = ResolvedRateSolver(CHAIN, SE3(np.eye(3), np.array([0.0, 0.0, 0.1]))) if use_tool_solver else None
    world = ArmCameraWorld(CHAIN, PANDA_Q_HOME, CAM, DT, solver)
    v_c, w_c = np.array([0.02, -0.01, 0.03]), np.array([0.05, 0.1, -0.08])
    h = 1e-4
    P0 = world.camera_pose()
    info = world.apply_camera_twist(v_c, w_c, h)
    P1 = world.camera_pose()
    np.testing.assert_allclose(_body_twist_fd(P0, P1, h), np.concatenate([v_c, w_c]), atol=1e-4)
    np.testing.assert_allclose(info.twist_achieved_c, np.concatenate([v_c, w_c]), atol=1e-12)
    assert info.tracking_error < 1e-12
    assert not (info.velocity_limited or info.at_position_limit or info.near_singular or info.clamped)
    np.testing.assert_allclose(info.q, world.q)
    np.testing.assert_allclose(info.q, PANDA_Q_HOME + info.qdot * h, atol=1e-15)


def test_constant_twist_over_many_steps_follows_the_se3_exponential() -> None:
    world = ArmCameraWorld(CHAIN, PANDA_Q_HOME, CAM, 1e-3)
    v_c, w_c = np.array([0.0, 0.02, 0.01]), np.array([0.0, 0.0, 0.2])
    P0 = world.camera_pose()
    for _ in range(500):
        world.apply_camera_twist(v_c, w_c)
    R, t = integrate_body_twist(P0.R, P0.t, v_c, w_c, 0.5)
    P = world.camera_pose()
    assert np.linalg.norm(P.t - t) < 1e-4  # first-order (Euler) drift only
    assert np.linalg.norm(log_so3(P.R.T @ R)) < 1e-3
    assert world.time == pytest.approx(0.5)


def test_excessive_twists_are_scaled_and_limits_hold_over_a_long_run() -> None:
    world = ArmCameraWorld(CHAIN, PANDA_Q_HOME, CAM, 0.02,
                           ResolvedRateSolver(CHAIN, config=ResolvedRateConfig(position_margin=0.01)))
    rng = np.random.default_rng(5)
    limited = at_limit = 0
    for k in range(600):
        if k % 100 == 0:
            bias = rng.normal(size=6) * 2.0
        info = world.apply_camera_twist(bias[:3], bias[3:])
        q = world.q
        assert np.all(np.isfinite(q)) and CHAIN.within_limits(q)
        assert not info.clamped
        assert np.all(np.abs(info.qdot) <= CHAIN.qdot_max + 1e-12)
        limited += info.velocity_limited
        at_limit += info.at_position_limit
    assert limited > 0 and at_limit > 0


def test_velocity_limited_step_keeps_the_camera_twist_direction() -> None:
    world = ArmCameraWorld(CHAIN, PANDA_Q_HOME, CAM, DT,
                           ResolvedRateSolver(CHAIN, config=ResolvedRateConfig(posture_gain=0.0)))
    xi = np.array([2.0, -1.0, 1.5, 3.0, 1.0, -2.0])
    info = world.apply_camera_twist(xi[:3], xi[3:])
    assert info.velocity_limited
    s = info.solver.velocity_scale
    np.testing.assert_allclose(info.twist_achieved_c, s * xi, atol=1e-9)


def test_bad_inputs_are_rejected() -> None:
    world = ArmCameraWorld(CHAIN, PANDA_Q_HOME, CAM, DT)
    with pytest.raises(InvalidParameterError, match="v_c contains NaN"):
        world.apply_camera_twist([np.nan, 0, 0], [0, 0, 0])
    with pytest.raises(InvalidParameterError, match="w_c has shape"):
        world.apply_camera_twist([0, 0, 0], [0, 0])
    with pytest.raises(InvalidParameterError, match=r"dt = -0\.1"):
        world.apply_camera_twist([0, 0, 0], [0, 0, 0], -0.1)
    with pytest.raises(InvalidParameterError, match=r"q0\[3\] = 0 rad is outside the valid range"):
        ArmCameraWorld(CHAIN, np.zeros(7), CAM, DT)
    with pytest.raises(InvalidParameterError, match=r"cam_in_flange\.R"):
        ArmCameraWorld(CHAIN, PANDA_Q_HOME, SE3(np.zeros((3, 3)), np.zeros(3)), DT)
    with pytest.raises(InvalidParameterError, match=r"solver\.chain"):
        ArmCameraWorld(CHAIN, PANDA_Q_HOME, CAM, DT, ResolvedRateSolver(panda()))
    np.testing.assert_array_equal(world.q, PANDA_Q_HOME)  # nothing moved


def test_place_arm_for_camera_reaches_the_desired_pose() -> None:
    q_true = PANDA_Q_HOME + np.array([0.4, 0.2, -0.3, 0.3, 0.2, -0.2, 0.5])
    desired = forward_kinematics(CHAIN, q_true, CAM)
    q0 = place_arm_for_camera(CHAIN, CAM, desired, PANDA_Q_HOME)
    world = ArmCameraWorld(CHAIN, q0, CAM, DT)
    got = world.camera_pose()
    assert np.linalg.norm(got.t - desired.t) < 1e-6
    assert np.linalg.norm(log_so3(got.R.T @ desired.R)) < 1e-5
    with pytest.raises(UnreachableTargetError):
        place_arm_for_camera(CHAIN, CAM, SE3(np.eye(3), np.array([0.0, 0.0, 2.5])), restarts=1,
                             max_iterations=50)


def test_closed_loop_camera_pose_regulation_converges() -> None:
    """A PBVS-like law in the camera frame, v_c = -k R^T (t - t*), w_c = -k log(R*^T R) ... drives the arm."""
    world = ArmCameraWorld(CHAIN, PANDA_Q_HOME, CAM, 0.02)
    P0 = world.camera_pose()
    goal = SE3(P0.R @ exp_so3(np.array([0.2, -0.1, 0.3])), P0.t + np.array([0.08, -0.05, 0.06]))
    k = 2.0
    for _ in range(300):
        P = world.camera_pose()
        v_c = -k * P.R.T @ (P.t - goal.t)
        w_c = -k * log_so3(goal.R.T @ P.R)
        world.apply_camera_twist(v_c, w_c)
    P = world.camera_pose()
    assert np.linalg.norm(P.t - goal.t) < 1e-4
    assert np.linalg.norm(log_so3(goal.R.T @ P.R)) < 1e-4
