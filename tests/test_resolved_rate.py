"""Resolved-rate DLS solver (tracking, limits, null space, singularities) and the pose IK."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.errors import InvalidGainError, InvalidParameterError, UnreachableTargetError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3, log_so3
from harvest_servo.robots.chain import forward_kinematics, geometric_jacobian
from harvest_servo.robots.panda import PANDA_Q_HOME, panda
from harvest_servo.robots.resolved_rate import (
    ResolvedRateConfig,
    ResolvedRateResult,
    ResolvedRateSolver,
    damping_factor,
    dls_pseudoinverse,
    null_projector,
    solve_pose,
    svd_reduced,
)
from harvest_servo.robots.scara import ScaraGeometry, scara_chain

CHAIN = panda()
CAM = SE3(exp_so3(np.array([0.0, 0.0, np.pi / 2])), np.array([0.05, 0.0, 0.04]))
DT = 0.01


def test_tracks_a_reachable_twist_exactly_far_from_limits() -> None:
    solver = ResolvedRateSolver(CHAIN, CAM)
    twist = np.array([0.05, -0.02, 0.03, 0.1, -0.2, 0.15])
    r = solver.solve(PANDA_Q_HOME, twist, DT)
    J = geometric_jacobian(CHAIN, PANDA_Q_HOME, CAM)
    np.testing.assert_allclose(J @ r.qdot, twist, atol=1e-12)
    np.testing.assert_allclose(r.twist_achieved, twist, atol=1e-12)
    assert np.linalg.norm(r.twist_error) < 1e-12
    assert not (r.velocity_limited or r.at_position_limit or r.near_singular)
    assert r.damping == 0.0 and r.velocity_scale == 1.0
    assert r.manipulability == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)))


def test_motion_over_a_short_step_matches_the_twist() -> None:
    solver = ResolvedRateSolver(CHAIN, CAM)
    q = PANDA_Q_HOME + 0.05
    twist = np.array([0.02, 0.01, -0.03, 0.05, 0.02, -0.04])
    h = 1e-4
    r = solver.solve(q, twist, h)
    P0, P1 = forward_kinematics(CHAIN, q, CAM), forward_kinematics(CHAIN, q + r.qdot * h, CAM)
    np.testing.assert_allclose((P1.t - P0.t) / h, twist[:3], atol=1e-5)
    np.testing.assert_allclose(log_so3(P1.R @ P0.R.T) / h, twist[3:], atol=1e-5)


def test_velocity_limits_scale_uniformly_and_keep_the_direction() -> None:
    solver = ResolvedRateSolver(CHAIN, None, ResolvedRateConfig(posture_gain=0.0))
    twist = np.array([0.1, 0.05, -0.08, 0.3, -0.1, 0.2])
    small = solver.solve(PANDA_Q_HOME, twist, DT)
    big = solver.solve(PANDA_Q_HOME, 50 * twist, DT)
    assert not small.velocity_limited and big.velocity_limited
    assert np.all(np.abs(big.qdot) <= CHAIN.qdot_max + 1e-12)
    assert np.isclose(np.max(np.abs(big.qdot) / CHAIN.qdot_max), 1.0)
    np.testing.assert_allclose(big.qdot, 50 * big.velocity_scale * small.qdot, rtol=1e-9, atol=1e-12)
    # achieved tool twist is parallel to the requested one
    np.testing.assert_allclose(big.twist_achieved, 50 * big.velocity_scale * twist, atol=1e-9)


def test_null_space_posture_does_not_disturb_the_task() -> None:
    solver = ResolvedRateSolver(CHAIN, CAM, ResolvedRateConfig(posture_gain=2.0))
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = np.clip(PANDA_Q_HOME + rng.uniform(-0.5, 0.5, 7), CHAIN.q_min + 0.1, CHAIN.q_max - 0.1)
        r = solver.solve(q, np.zeros(6), DT)
        J = geometric_jacobian(CHAIN, q, CAM)
        if r.damping == 0.0:
            assert np.linalg.norm(r.qdot_null) > 1e-4
            np.testing.assert_allclose(J @ r.qdot_null, 0.0, atol=1e-10)
            np.testing.assert_allclose(J @ r.qdot, 0.0, atol=1e-10)
        # posture task moves toward home (projector is positive semi-definite)
        assert r.qdot @ (PANDA_Q_HOME - q) >= -1e-12


def test_exact_null_projector_never_leaks() -> None:
    q = np.array([0.0, 0.0, 0.0, -0.02, 0.0, 0.3, 0.0])  # close to the stretched singularity
    J = geometric_jacobian(CHAIN, q)
    Jp, s_min, lam, _ = dls_pseudoinverse(J, 0.05, 0.04)
    assert lam > 0.0 and s_min < 0.04
    z = np.random.default_rng(0).normal(size=7)
    np.testing.assert_allclose(J @ null_projector(J, Jp, "exact") @ z, 0.0, atol=1e-12)
    assert np.linalg.norm(J @ null_projector(J, Jp, "dls") @ z) > 1e-6  # the damped projector does leak


def test_damping_is_adaptive() -> None:
    assert damping_factor(0.1, 0.05, 0.04) == 0.0
    assert damping_factor(0.0, 0.05, 0.04) == pytest.approx(0.05)
    assert 0.0 < damping_factor(0.02, 0.05, 0.04) < 0.05


def test_dls_stays_finite_at_a_singular_posture() -> None:
    solver = ResolvedRateSolver(CHAIN)
    q = np.zeros(7)  # arm stretched straight up: joints 1, 3, 5 collinear (and q4 beyond its limit)
    for twist in (np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0, 0.0, 0.0, 1.0])):
        r = solver.solve(q, twist, DT)
        assert np.all(np.isfinite(r.qdot))
        assert r.near_singular and r.damping > 0.0 and r.manipulability < 1e-12
        assert np.all(np.abs(r.qdot) <= CHAIN.qdot_max + 1e-12)
        assert r.qdot[3] <= 0.0  # q4 = 0 is above its upper limit: it may only move back


def test_never_leaves_position_limits_over_a_long_random_run() -> None:
    solver = ResolvedRateSolver(CHAIN, CAM, ResolvedRateConfig(position_margin=0.02))
    rng = np.random.default_rng(42)
    q = PANDA_Q_HOME.copy()
    drift = rng.normal(size=6)
    hits = 0
    for k in range(1500):
        if k % 150 == 0:
            drift = rng.normal(size=6) * np.array([0.5, 0.5, 0.5, 1.5, 1.5, 1.5])
        r = solver.solve(q, drift + 0.2 * rng.normal(size=6), 0.02)
        assert np.all(np.isfinite(r.qdot))
        assert np.all(np.abs(r.qdot) <= CHAIN.qdot_max + 1e-12)
        q = q + r.qdot * 0.02  # no clamping: the solver alone must keep q inside
        assert CHAIN.within_limits(q, tol=1e-12), (k, q)
        hits += r.at_position_limit
    assert hits > 0  # the run did push joints into their limits


def test_saturated_joint_is_compensated_by_the_others() -> None:
    # joint 1 one small step from its upper limit: moving toward it is blocked, the others still do the task
    q = PANDA_Q_HOME.copy()
    q[0] = CHAIN.q_max[0] - 1e-4
    solver = ResolvedRateSolver(CHAIN, None, ResolvedRateConfig(posture_gain=0.0))
    J = geometric_jacobian(CHAIN, q)
    assert np.linalg.svd(J[:, 1:], compute_uv=False)[-1] > 0.1  # joints 2..7 alone still span the task
    free = solver.solve(q, np.zeros(6), DT)
    assert not free.at_position_limit
    # a twist that needs joint 1 to turn further (qdot_1 = 0.3 rad/s > 0.01 allowed) in the free solution
    twist = J[:, 0] * 0.3
    r = solver.solve(q, twist, DT)
    assert r.at_position_limit and 0 in r.saturated_joints and not r.velocity_limited
    assert q[0] + r.qdot[0] * DT <= CHAIN.q_max[0] + 1e-15
    np.testing.assert_allclose(r.twist_achieved, twist, atol=1e-9)  # 6 remaining joints still span the task


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_solver_output_is_always_bounded_and_finite(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q = rng.uniform(CHAIN.q_min, CHAIN.q_max)
    twist = rng.normal(size=6) * 10 ** rng.uniform(-3, 2)
    r = ResolvedRateSolver(CHAIN, CAM).solve(q, twist, DT)
    lo, hi = ResolvedRateSolver(CHAIN).position_bounds(q, DT)
    assert np.all(np.isfinite(r.qdot))
    assert np.all(r.qdot >= lo - 1e-12) and np.all(r.qdot <= hi + 1e-12)
    assert np.all(np.abs(r.qdot) <= CHAIN.qdot_max + 1e-12)


def test_solver_rejects_bad_inputs() -> None:
    s = ResolvedRateSolver(CHAIN)
    with pytest.raises(InvalidParameterError, match="twist has shape"):
        s.solve(PANDA_Q_HOME, np.zeros(5), DT)
    with pytest.raises(InvalidParameterError, match="twist contains NaN"):
        s.solve(PANDA_Q_HOME, [np.nan, 0, 0, 0, 0, 0], DT)
    with pytest.raises(InvalidParameterError, match=r"twist\[2\] = 1e\+300 is outside the valid range"):
        s.solve(PANDA_Q_HOME, [0, 0, 1e300, 0, 0, 0], DT)
    with pytest.raises(InvalidParameterError, match=r"dt = 0 is outside the valid range \(0, inf\)"):
        s.solve(PANDA_Q_HOME, np.zeros(6), 0.0)
    with pytest.raises(InvalidGainError, match="damping_max"):
        ResolvedRateConfig(damping_max=-1.0)
    with pytest.raises(InvalidGainError, match="posture_gain"):
        ResolvedRateConfig(posture_gain=float("nan"))
    with pytest.raises(InvalidParameterError, match="position_margin"):
        ResolvedRateSolver(CHAIN, config=ResolvedRateConfig(position_margin=2.0))
    with pytest.raises(ValueError, match="null_projector"):
        ResolvedRateConfig(null_projector="svd")
    with pytest.raises(InvalidParameterError, match=r"config.posture\[3\]"):
        ResolvedRateSolver(CHAIN, config=ResolvedRateConfig(posture=np.zeros(7)))


@pytest.mark.parametrize("seed", range(4))
def test_solve_pose_round_trips_forward_kinematics(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q_true = np.clip(PANDA_Q_HOME + rng.uniform(-0.8, 0.8, 7), CHAIN.q_min, CHAIN.q_max)
    target = forward_kinematics(CHAIN, q_true, CAM)
    sol = solve_pose(CHAIN, target, PANDA_Q_HOME, CAM)
    got = forward_kinematics(CHAIN, sol.q, CAM)
    assert np.linalg.norm(got.t - target.t) <= 1e-6 and sol.position_error <= 1e-6
    assert np.linalg.norm(log_so3(got.R @ target.R.T)) <= 1e-5
    assert CHAIN.within_limits(sol.q)


def test_solve_pose_with_random_restarts_reaches_a_far_configuration() -> None:
    rng = np.random.default_rng(7)
    q_true = rng.uniform(CHAIN.q_min, CHAIN.q_max)
    sol = solve_pose(CHAIN, forward_kinematics(CHAIN, q_true), PANDA_Q_HOME)
    assert sol.position_error <= 1e-6 and sol.rotation_error <= 1e-5


def test_unreachable_target_raises() -> None:
    far = SE3(np.eye(3), np.array([1.5, 0.0, 0.5]))  # the Panda reaches ~0.86 m from the shoulder
    with pytest.raises(UnreachableTargetError, match="not reachable") as info:
        solve_pose(CHAIN, far, restarts=2, max_iterations=60)
    assert isinstance(info.value, ValueError)
    assert "position error" in str(info.value)


def test_solver_settings_are_read_only() -> None:
    solver = ResolvedRateSolver(CHAIN)
    with pytest.raises(AttributeError):
        solver.config = ResolvedRateConfig()  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        solver.posture[0] = 1.0


def test_solve_pose_rejects_bad_inputs() -> None:
    with pytest.raises(InvalidParameterError, match=r"target_pose\.R"):
        solve_pose(CHAIN, SE3(np.ones((3, 3)), np.zeros(3)))
    with pytest.raises(InvalidParameterError, match=r"q0\[3\]"):
        solve_pose(CHAIN, forward_kinematics(CHAIN, PANDA_Q_HOME), np.zeros(7))


def test_result_is_a_frozen_record() -> None:
    r = ResolvedRateSolver(CHAIN).solve(PANDA_Q_HOME, np.zeros(6), DT)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.velocity_scale = 2.0  # type: ignore[misc]


def test_result_record_has_every_field() -> None:
    r = ResolvedRateSolver(CHAIN, CAM).solve(PANDA_Q_HOME + 0.05, np.ones(6) * 0.1, DT)
    assert set(vars(r)) == {f.name for f in dataclasses.fields(ResolvedRateResult)}
    assert dataclasses.replace(r) == r  # a regular dataclass instance


def test_solve_with_a_precomputed_jacobian_is_solve() -> None:
    solver = ResolvedRateSolver(CHAIN, CAM, ResolvedRateConfig(position_margin=0.05))
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = rng.uniform(CHAIN.q_min + 0.05, CHAIN.q_max - 0.05)
        tw = rng.normal(size=6)
        pose, J = solver.tool_kinematics(q)
        np.testing.assert_array_equal(J, geometric_jacobian(CHAIN, q, CAM))
        np.testing.assert_array_equal(pose.matrix(), forward_kinematics(CHAIN, q, CAM).matrix())
        a, b = solver.solve(q, tw, DT), solver.solve_with_jacobian(q, tw, DT, J)
        for f in dataclasses.fields(ResolvedRateResult):
            np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name))


def test_single_svd_matches_numpy() -> None:
    J = geometric_jacobian(CHAIN, PANDA_Q_HOME)
    for k in (7, 5, 2):
        U, S, Vt = svd_reduced(J[:, :k])
        Sn = np.linalg.svd(J[:, :k], compute_uv=False)
        np.testing.assert_allclose(S, Sn, rtol=1e-14)
        np.testing.assert_allclose((U * S) @ Vt, J[:, :k], atol=1e-14)


def test_scara_chain_with_a_prismatic_lift_tracks_twists_in_its_span() -> None:
    # 4 DOF (lift + 3 yaw joints): it can realise [vx, vy, vz, 0, 0, wz] exactly; the lift speed is the z rate
    chain = scara_chain(ScaraGeometry())
    solver = ResolvedRateSolver(chain, config=ResolvedRateConfig(posture_gain=0.0))
    q = np.array([0.5, 0.3, 1.1, 0.2])
    twist = np.array([0.02, -0.03, 0.05, 0.0, 0.0, 0.1])
    r = solver.solve(q, twist, DT)
    np.testing.assert_allclose(r.twist_achieved, twist, atol=1e-9)
    assert r.qdot[0] == pytest.approx(0.05)  # m/s
    assert r.near_singular  # fewer than 6 joints: sigma_min is reported as 0
    # the lift stops at its upper limit (0.85 m): moving up is blocked, the task is only partly achieved
    q_top = np.array([0.85, 0.3, 1.1, 0.2])
    r = solver.solve(q_top, twist, DT)
    assert r.qdot[0] <= 1e-15 and 0 in r.saturated_joints
