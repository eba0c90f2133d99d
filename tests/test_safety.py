"""Every rule of the safety stage (harvest_servo.safety), property-tested: finite in -> finite and within the limits;
non-finite in -> zero and NON_FINITE; staleness -> a smooth halt at the configured deceleration; saturation keeps
the direction (overflow-safe); joint limits; setpoints; finite defaults; z_d against the working range."""

from __future__ import annotations

import dataclasses
import importlib
import math
import pkgutil
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import harvest_servo
from harvest_servo.analysis.depth_from_size import CITRUS, area_for_depth
from harvest_servo.cameras.pinhole import MEHTA_CIH
from harvest_servo.control.citrus_servo import CitrusServo
from harvest_servo.control.gains import MEHTA_SIMULATION, GainTable
from harvest_servo.control.rotate_then_translate import SwitchingConfig
from harvest_servo.errors import ConfigurationError, InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.twist import Twist
from harvest_servo.safety.limits import SHRINK, JointLimits, TwistLimits, row_norms, saturate_norm, scale_joint_rates
from harvest_servo.safety.scalar import ScalarSafety, decelerate3, norm3, saturate3
from harvest_servo.safety.stage import SafetyStage, decelerate
from harvest_servo.scenarios.citrus import CitrusTiming, citrus_runner
from harvest_servo.stages.records import Command, CommandKind, Detection, JointCommand, Phase, RobotState, Status
from harvest_servo.worlds.citrus_world import CitrusScene
from harvest_servo.worlds.fruit_motion import PendulumSway

BIG = 1e300
finite = st.floats(-BIG, BIG, allow_nan=False, allow_infinity=False)
nonfinite = st.sampled_from([math.nan, math.inf, -math.inf])
any_float = st.one_of(finite, nonfinite)
limit = st.floats(1e-3, 100.0)


def twist_cmd(v: np.ndarray, w: np.ndarray, status: np.ndarray | None = None) -> Command:
    B = v.shape[0]
    return Command(CommandKind.TWIST, np.zeros(B, int) if status is None else status, twist=Twist(v, w, "cih"))


def robot(B: int, R: np.ndarray | None = None, t: np.ndarray | None = None) -> RobotState:
    pose = SE3.identity(B) if R is None else SE3(R, t)
    return RobotState(pose)


def est(stamp: float | np.ndarray = math.nan) -> SimpleNamespace:
    return SimpleNamespace(stamp_s=stamp)


def norms_all_ways(x: np.ndarray) -> np.ndarray:
    """Row norms by numpy's vectorised norm and by the 1-D norm (a BLAS dot), the larger of the two."""
    with np.errstate(over="ignore"):
        a = np.linalg.norm(x, axis=-1)
        b = np.array([np.linalg.norm(r) for r in x])
    return np.maximum(a, b)


# --- rule 3 and rule 1 on any input ------------------------------------------------------------------------------

@given(B=st.integers(1, 4), data=st.data(), v_max=limit, w_max=limit, stamp=st.one_of(finite, st.just(math.nan)),
       t=st.floats(0.0, 1e6))
@settings(max_examples=200, deadline=None)
def test_any_finite_input_gives_a_finite_command_within_the_limits(B, data, v_max, w_max, stamp, t):
    v = data.draw(hnp.arrays(float, (B, 3), elements=finite))
    w = data.draw(hnp.arrays(float, (B, 3), elements=finite))
    R = data.draw(hnp.arrays(float, (B, 3, 3), elements=finite))
    tt = data.draw(hnp.arrays(float, (B, 3), elements=finite))
    lim = TwistLimits(v_max, w_max, timeout_s=0.5)
    stage = SafetyStage(lim)
    for k in range(2):  # twice: the second tick sees the stage's state
        out = stage.filter(twist_cmd(v, w), est(stamp), robot(B, R, tt), t + k * 1e-3, 1e-3)
        vo, wo = np.asarray(out.twist.v), np.asarray(out.twist.w)
        assert np.all(np.isfinite(vo)) and np.all(np.isfinite(wo))
        assert np.all(norms_all_ways(vo) <= v_max) and np.all(norms_all_ways(wo) <= w_max)
        for s in np.asarray(out.status):
            assert Status(int(s)) in (Status.OK, Status.SATURATED, Status.STALE)


@given(B=st.integers(1, 4), data=st.data())
@settings(max_examples=150, deadline=None)
def test_any_non_finite_twist_or_pose_gives_zero_and_non_finite(B, data):
    v = data.draw(hnp.arrays(float, (B, 3), elements=any_float))
    w = data.draw(hnp.arrays(float, (B, 3), elements=any_float))
    R = data.draw(hnp.arrays(float, (B, 3, 3), elements=st.one_of(st.floats(-2.0, 2.0), nonfinite)))
    tt = data.draw(hnp.arrays(float, (B, 3), elements=st.one_of(st.floats(-5.0, 5.0), nonfinite)))
    out = SafetyStage().filter(twist_cmd(v, w), est(), robot(B, R, tt), 0.0, 1e-3)
    vo, wo, status = np.asarray(out.twist.v), np.asarray(out.twist.w), np.asarray(out.status)
    bad = ~(np.all(np.isfinite(v), 1) & np.all(np.isfinite(w), 1) & np.all(np.isfinite(R), (1, 2))
            & np.all(np.isfinite(tt), 1))
    assert np.all(np.isfinite(vo)) and np.all(np.isfinite(wo))
    assert np.all(status[bad] == Status.NON_FINITE)
    assert np.all(vo[bad] == 0) and np.all(wo[bad] == 0)
    assert not np.any(status[~bad] == Status.NON_FINITE)
    np.testing.assert_array_less(norms_all_ways(vo), 0.5 + 1e-300)


def test_non_finite_single_robot_command():
    out = SafetyStage().filter(Command(CommandKind.TWIST, np.array([0]), twist=Twist(
        np.array([np.nan, 0.0, 0.0]), np.zeros(3), "cih")), est(), robot(1), 0.0, 1e-3)
    assert Status(int(out.status[0])) is Status.NON_FINITE and np.all(out.twist.v == 0) and out.twist.v.shape == (3,)


def test_invalid_dt_is_a_typed_error_naming_dt():
    with pytest.raises(InvalidParameterError, match="dt"):
        SafetyStage().filter(twist_cmd(np.zeros((1, 3)), np.zeros((1, 3))), est(), robot(1), 0.0, math.nan)


# --- saturation -----------------------------------------------------------------------------------------------

@given(hnp.arrays(float, (5, 3), elements=finite), limit)
@settings(max_examples=200, deadline=None)
def test_saturation_preserves_direction(x, lim):
    y, over = saturate_norm(x, lim)
    n = row_norms(x)
    assert np.array_equal(over, n > lim)
    assert np.all(norms_all_ways(y) <= lim)
    np.testing.assert_array_equal(y[~over], x[~over])
    for xi, yi in zip(x[over], y[over], strict=True):
        u, uy = xi / np.max(np.abs(xi)), yi / np.max(np.abs(yi))  # same direction: same normalised vector
        np.testing.assert_allclose(uy, u, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(yi), lim, rtol=1e-14)


def test_saturation_of_1e300_vectors_does_not_overflow():
    x = np.array([[1e300, 1e300, 0.0], [-1e308, 1e308, 1e308], [3.0, 4.0, 0.0]])
    with np.errstate(over="ignore"):
        assert np.isinf(np.linalg.norm(x[0]))  # the naive norm overflows ...
    y, over = saturate_norm(x, 0.5)
    assert over.tolist() == [True, True, True]
    np.testing.assert_allclose(y[0], [0.5 / math.sqrt(2), 0.5 / math.sqrt(2), 0.0], rtol=1e-14)  # ... ours not
    np.testing.assert_allclose(y[1], np.array([-1.0, 1.0, 1.0]) * 0.5 / math.sqrt(3), rtol=1e-14)
    np.testing.assert_allclose(y[2], [0.3, 0.4, 0.0], rtol=1e-14)
    np.testing.assert_allclose(row_norms(x[:1]), [math.sqrt(2) * 1e300], rtol=1e-15)
    assert saturate3(1e300, 1e300, 0.0, 0.5)[0] == pytest.approx((0.5 / math.sqrt(2), 0.5 / math.sqrt(2), 0.0))
    assert norm3(1e300, 1e300, 0.0) == pytest.approx(math.sqrt(2) * 1e300, rel=1e-15)
    stage = SafetyStage(TwistLimits(0.5, 1.0))
    out = stage.filter(twist_cmd(x, x.copy()), est(), robot(3), 0.0, 1e-3)
    assert np.all(out.status == Status.SATURATED) and np.all(norms_all_ways(out.twist.v) <= 0.5)


def test_saturated_status_only_where_the_controller_said_ok():
    v = np.array([[10.0, 0, 0], [10.0, 0, 0]])
    out = SafetyStage().filter(twist_cmd(v, np.zeros((2, 3)), np.array([int(Status.OK), int(Status.TARGET_LOST)])),
                               est(), robot(2), 0.0, 1e-3)
    assert [Status(int(s)) for s in out.status] == [Status.SATURATED, Status.TARGET_LOST]


# --- staleness -------------------------------------------------------------------------------------------------

@given(v0=hnp.arrays(float, (3,), elements=st.floats(-1.0, 1.0)), w0=hnp.arrays(float, (3,), elements=st.floats(-2, 2)),
       v_decel=st.floats(1.0, 20.0), w_decel=st.floats(1.0, 20.0), dt=st.sampled_from([5e-3, 1e-2, 1.0 / 30]),
       halted=st.booleans())
@settings(max_examples=100, deadline=None)
def test_frames_stop_then_smooth_halt_at_the_configured_deceleration(v0, w0, v_decel, w_decel, dt, halted):
    lim = TwistLimits(v_max=2.0, w_max=4.0, v_decel=v_decel, w_decel=w_decel, timeout_s=0.05)
    stage = SafetyStage(lim)
    t, stamp = 0.0, 0.0
    prev = stage.filter(twist_cmd(v0[None], w0[None]), est(stamp), robot(1), t, dt)  # fresh frame: passes
    assert Status(int(prev.status[0])) is Status.OK
    pv, pw = prev.twist.v[0], prev.twist.w[0]
    stale_seen = 0
    horizon = max(np.linalg.norm(v0) / v_decel, np.linalg.norm(w0) / w_decel) + lim.timeout_s
    for _ in range(int(horizon / dt) + 5):
        t += dt  # frames stopped: the estimate keeps the old stamp; the controller keeps commanding
        st_ = int(Status.HALTED) if halted else int(Status.OK)
        out = stage.filter(twist_cmd(v0[None] * 3, w0[None] * 3, np.array([st_])), est(stamp), robot(1), t, dt)
        if t - stamp <= lim.timeout_s:  # still fresh: the controller's command passes (this test starts the halt
            out = stage.filter(twist_cmd(v0[None], w0[None], np.array([st_])), est(t), robot(1), t, dt)  # from v0)
        v, w = out.twist.v[0], out.twist.w[0]
        if t - stamp > lim.timeout_s:
            stale_seen += 1
            assert Status(int(out.status[0])) is (Status.HALTED if halted else Status.STALE)
            dv, dw = np.linalg.norm(v - pv), np.linalg.norm(w - pw)
            assert dv <= v_decel * dt and dw <= w_decel * dt  # never a larger step
            # at the configured deceleration until zero
            assert dv == pytest.approx(min(v_decel * dt, np.linalg.norm(pv)), rel=1e-9, abs=1e-12)
            assert dw == pytest.approx(min(w_decel * dt, np.linalg.norm(pw)), rel=1e-9, abs=1e-12)
            if np.linalg.norm(pv) > 1e-12:  # along the same direction
                assert np.dot(v, pv) >= 0
        pv, pw = v, w
    assert stale_seen > 0
    assert np.all(pv == 0) and np.all(pw == 0)  # halted exactly


def test_before_any_frame_nothing_is_stale():
    stage = SafetyStage(TwistLimits(timeout_s=0.01))
    v = np.array([[0.1, 0.0, 0.0]])
    for t in (0.0, 5.0, 1e6):
        out = stage.filter(twist_cmd(v, np.zeros((1, 3))), est(math.nan), robot(1), t, 1e-3)
        assert Status(int(out.status[0])) is Status.OK and out.twist.v[0, 0] == 0.1
    out = stage.filter(twist_cmd(v, np.zeros((1, 3))), SimpleNamespace(), robot(1), 10.0, 1e-3)  # no stamp at all
    assert Status(int(out.status[0])) is Status.OK


def test_staleness_per_trial():
    stage = SafetyStage(TwistLimits(timeout_s=0.1))
    v = np.full((3, 3), 0.1)
    out = stage.filter(twist_cmd(v, np.zeros((3, 3))), est(np.array([1.0, 0.5, np.nan])), robot(3), 1.0, 1e-3)
    assert [Status(int(s)) for s in out.status] == [Status.OK, Status.STALE, Status.OK]
    assert np.all(out.twist.v[1] == 0)  # the previous safe command was zero


@given(hnp.arrays(float, (4, 3), elements=st.floats(-10, 10)), st.floats(1e-6, 5.0))
@settings(max_examples=100, deadline=None)
def test_decelerate_never_steps_more_than_asked(x, step):
    y = decelerate(x, step)
    assert np.all(norms_all_ways(x - y) <= step)
    n = np.linalg.norm(x, axis=-1)
    np.testing.assert_allclose(np.linalg.norm(y, axis=-1), np.maximum(n - step, 0.0), rtol=1e-12, atol=1e-12)
    for xi, yi in zip(x, y, strict=True):
        np.testing.assert_allclose(decelerate3(*xi, step), yi, rtol=1e-12, atol=1e-15)


# --- joint limits ---------------------------------------------------------------------------------------------

JL = JointLimits(np.array([-1.0, -2.0, 0.0]), np.array([1.0, 2.0, 0.5]), np.array([1.0, 0.5, 0.2]), margin=0.05)


def test_joint_speeds_scaled_into_qdot_max_direction_preserved():
    stage = SafetyStage(joints=JL)
    qdot = np.array([2.0, 0.5, 0.1])
    out = stage.filter_joints(JointCommand(velocity=qdot), np.array([0.0, 0.0, 0.25]), 1e-3)
    assert stage.last_joint_status is Status.JOINT_LIMIT
    assert np.all(np.abs(out.velocity) <= JL.qdot_max)
    np.testing.assert_allclose(out.velocity / np.linalg.norm(out.velocity), qdot / np.linalg.norm(qdot), rtol=1e-12)
    np.testing.assert_allclose(np.max(np.abs(out.velocity) / JL.qdot_max), 1.0, rtol=1e-12)


def test_motion_towards_a_bound_stops_at_the_bound_with_margin():
    stage = SafetyStage(joints=JL)
    q = np.array([0.94, -1.94, 0.25])
    out = stage.filter_joints(JointCommand(velocity=np.array([0.9, -0.3, 0.0])), q, 0.1)
    assert stage.last_joint_status is Status.JOINT_LIMIT
    np.testing.assert_allclose(q + out.velocity * 0.1, [1.0 - 0.05, -2.0 + 0.05, 0.25], atol=1e-12)
    # beyond a bound and moving further out: stopped; moving back in: allowed
    out = stage.filter_joints(JointCommand(velocity=np.array([0.5, 0.1, 0.0])), np.array([0.99, 0.0, 0.25]), 0.1)
    assert out.velocity[0] == 0.0 and out.velocity[1] == pytest.approx(0.1)
    out = stage.filter_joints(JointCommand(velocity=np.array([-0.5, 0.0, 0.0])), np.array([0.99, 0.0, 0.25]), 0.1)
    assert out.velocity[0] == pytest.approx(-0.5)
    # free motion inside: unchanged, OK
    qd = np.array([0.1, 0.1, 0.0])
    out = stage.filter_joints(JointCommand(velocity=qd), np.array([0.0, 0.0, 0.25]), 1e-3)
    assert stage.last_joint_status is Status.OK and np.array_equal(out.velocity, qd)


@given(hnp.arrays(float, (2, 3), elements=finite), hnp.arrays(float, (2, 3), elements=st.floats(-3.0, 3.0)),
       st.sampled_from([1e-3, 0.01, 0.1]))
@settings(max_examples=200, deadline=None)
def test_any_finite_joint_command_respects_the_limits(qdot, q, dt):
    stage = SafetyStage(joints=JL)
    out = stage.filter_joints(JointCommand(velocity=qdot), q, dt)
    qo = out.velocity
    assert np.all(np.isfinite(qo)) and np.all(np.abs(qo) <= JL.qdot_max)
    lo, hi = JL.q_min + JL.margin, JL.q_max - JL.margin
    q_next = q + qo * dt
    inside = (q >= lo) & (q <= hi)
    tol = 1e-12 * (1 + np.abs(q))
    assert np.all(q_next[inside] >= np.broadcast_to(lo, q.shape)[inside] - tol[inside])
    assert np.all(q_next[inside] <= np.broadcast_to(hi, q.shape)[inside] + tol[inside])
    # outside a bound: never further out
    assert np.all(q_next[q < lo] >= q[q < lo]) and np.all(q_next[q > hi] <= q[q > hi])
    changed = np.any(qo != qdot, axis=-1)
    assert np.all(out.info["joint_status"][changed] == Status.JOINT_LIMIT)


def test_non_finite_joint_command_is_zero():
    stage = SafetyStage(joints=JL)
    out = stage.filter_joints(JointCommand(velocity=np.array([np.nan, 0.1, 0.0])), np.zeros(3), 1e-3)
    assert stage.last_joint_status is Status.NON_FINITE and np.all(out.velocity == 0)
    out = stage.filter_joints(JointCommand(velocity=np.array([0.1, 0.1, 0.0])), np.array([np.inf, 0, 0]), 1e-3)
    assert stage.last_joint_status is Status.NON_FINITE and np.all(out.velocity == 0)


def test_scale_joint_rates_overflow_safe():
    out, over = scale_joint_rates(np.array([1e308, -1e308]), np.array([1e-9, 1e-9]))
    assert over and np.all(np.isfinite(out)) and np.all(np.abs(out) <= 1e-9)
    np.testing.assert_allclose(out, [1e-9 * SHRINK, -1e-9 * SHRINK], rtol=1e-14)


def test_joint_limit_validation_names_the_field():
    with pytest.raises(InvalidParameterError, match="qdot_max"):
        JointLimits(np.zeros(1), np.ones(1), np.array([np.inf]))
    with pytest.raises(InvalidParameterError, match="margin"):
        JointLimits(np.zeros(1), np.ones(1), np.ones(1), margin=-1.0)


# --- setpoints ------------------------------------------------------------------------------------------------

def _sp(x: np.ndarray) -> Command:
    x = np.asarray(x, float)
    return Command(CommandKind.SETPOINT, np.zeros(x.shape[0] if x.ndim > 1 else 1, int), setpoint_m=x)


def test_non_finite_setpoint_holds_the_last_safe_one():
    stage = SafetyStage()
    out = stage.filter(_sp(np.array([np.nan, 0, 0])), est(), robot(1), 0.0, 1e-3)
    assert out.kind is CommandKind.NONE and Status(int(out.status[0])) is Status.NON_FINITE  # nothing to hold yet
    good = np.array([0.1, 0.2, 0.3])
    assert stage.filter(_sp(good), est(), robot(1), 0.0, 1e-3).setpoint_m is not None
    out = stage.filter(_sp(np.array([np.inf, 0, 0])), est(), robot(1), 0.0, 1e-3)
    assert out.kind is CommandKind.SETPOINT and np.array_equal(out.setpoint_m, good)
    assert Status(int(out.status[0])) is Status.NON_FINITE
    # batched: per trial
    stage = SafetyStage()
    stage.filter(_sp(np.array([[0.0, 0, 0], [1.0, 1, 1]])), est(), robot(2), 0.0, 1e-3)
    out = stage.filter(_sp(np.array([[0.5, 0, 0], [np.nan, 1, 1]])), est(), robot(2), 0.0, 1e-3)
    np.testing.assert_array_equal(out.setpoint_m, [[0.5, 0, 0], [1.0, 1, 1]])
    assert [Status(int(s)) for s in out.status] == [Status.OK, Status.NON_FINITE]


# --- the scalar twin (CitrusServo's fast path) agrees with the stage ------------------------------------------

@given(st.lists(st.tuples(hnp.arrays(float, (3,), elements=st.one_of(st.floats(-1e3, 1e3), st.floats(-BIG, BIG),
                                                                        nonfinite)),
                          hnp.arrays(float, (3,), elements=st.floats(-10, 10)),
                          st.sampled_from([int(s) for s in (Status.OK, Status.TARGET_LOST, Status.HALTED)]),
                          st.one_of(st.just(math.nan), st.floats(-1.0, 1.0))), min_size=1, max_size=12),
       limit, limit)
@settings(max_examples=150, deadline=None)
def test_scalar_safety_agrees_with_the_stage(ticks, v_max, w_max):
    lim = TwistLimits(v_max, w_max, v_decel=3.0, w_decel=5.0, timeout_s=0.2)
    stage, scalar = SafetyStage(lim), ScalarSafety(lim)
    for k, (v, w, status, stamp) in enumerate(ticks):
        t = 0.05 * k
        a = stage.filter(twist_cmd(v[None], w[None], np.array([status])), est(stamp), robot(1), t, 0.01)
        bv, bw, bs = scalar.filter(tuple(v.tolist()), tuple(w.tolist()), status, stamp, t, 0.01)
        assert int(a.status[0]) == bs
        np.testing.assert_allclose(a.twist.v[0], bv, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(a.twist.w[0], bw, rtol=1e-9, atol=1e-12)


# --- CitrusServo: any measurement, never NaN, never over the limits ----------------------------------------------

AREA_1M = float(area_for_depth(1.0, MEHTA_CIH, CITRUS))
wild = st.one_of(st.floats(-1e3, 1e3), finite, nonfinite)


@given(st.lists(st.tuples(hnp.arrays(float, (3,), elements=wild), hnp.arrays(float, (2,), elements=wild),
                          st.one_of(wild, st.floats(1.0, 1e5), st.just(AREA_1M)), st.booleans(),
                          st.booleans(), st.one_of(st.none(), finite, nonfinite)), min_size=1, max_size=8),
       st.booleans())
@settings(max_examples=200, deadline=None)
def test_citrus_servo_any_measurement_is_safe(ticks, batched):
    lim = TwistLimits(0.5, 1.0, timeout_s=0.05)
    servo = CitrusServo(MEHTA_CIH, MEHTA_SIMULATION, CITRUS, SwitchingConfig(), lim, dt=0.01, batched=batched)
    for m, p, area, valid, prox, stamp in ticks:
        cmd = servo.step(m, Detection(p, area, valid), prox, stamp)
        assert np.all(np.isfinite(cmd.v_c)) and np.all(np.isfinite(cmd.w_c))
        assert np.linalg.norm(cmd.v_c) <= lim.v_max and np.linalg.norm(cmd.w_c) <= lim.w_max
        assert isinstance(cmd.status, Status) and isinstance(cmd.phase, Phase)


def test_citrus_servo_stale_detections_halt_smoothly():
    lim = TwistLimits(v_max=5.0, w_max=5.0, w_decel=4.0, timeout_s=0.05)
    servo = CitrusServo(MEHTA_CIH, MEHTA_SIMULATION, CITRUS, SwitchingConfig(), lim, dt=0.01)
    none = Detection(np.array([np.nan, np.nan]), math.nan, False)
    w_prev = servo.step([0.5, 0.3, 1.0], none).w_c
    assert np.linalg.norm(w_prev) > 0.1
    statuses = []
    for _ in range(200):  # the camera stopped at t = 0: the same old frame every tick
        cmd = servo.step([0.5, 0.3, 1.0], none, stamp_s=0.0)
        statuses.append(cmd.status)
        assert np.linalg.norm(cmd.w_c - w_prev) <= 4.0 * 0.01 + 1e-15
        w_prev = cmd.w_c
    assert Status.STALE in statuses and np.all(w_prev == 0)


# --- defaults are safe ----------------------------------------------------------------------------------------

def test_default_twist_limits_are_finite():
    lim = TwistLimits()
    assert (lim.v_max, lim.w_max) == (0.5, 1.0)
    for f in dataclasses.fields(TwistLimits):
        assert math.isfinite(getattr(lim, f.name)), f.name
    for name, bad in (("v_max", math.inf), ("w_max", math.nan), ("v_decel", 0.0), ("timeout_s", -1.0)):
        with pytest.raises(InvalidParameterError, match=name):
            TwistLimits(**{name: bad})


def _public_config_types() -> list[type]:
    out = []
    for pkg in ("control", "safety", "estimation"):
        mod = importlib.import_module(f"harvest_servo.{pkg}")
        for info in pkgutil.iter_modules(mod.__path__):
            m = importlib.import_module(f"harvest_servo.{pkg}.{info.name}")
            for obj in vars(m).values():
                if isinstance(obj, type) and obj.__module__ == m.__name__ and not obj.__name__.startswith("_"):
                    out.append(obj)
    return out


def test_no_public_config_type_has_an_infinite_default():
    """Dataclass fields and NamedTuple defaults of every public type in control/, safety/ and estimation/ (NaN
    defaults, "unknown" markers of result records, are allowed; an infinite limit is not)."""
    assert harvest_servo.__name__
    offenders = []
    for typ in _public_config_types():
        defaults: dict[str, object] = {}
        if dataclasses.is_dataclass(typ):
            defaults = {f.name: f.default for f in dataclasses.fields(typ) if f.default is not dataclasses.MISSING}
        elif hasattr(typ, "_field_defaults"):
            defaults = dict(typ._field_defaults)  # type: ignore[attr-defined]
        for name, d in defaults.items():
            vals = np.asarray(d).ravel() if isinstance(d, (int, float, np.ndarray, tuple)) else []
            if any(isinstance(x, (float, np.floating)) and math.isinf(x) for x in list(vals)):
                offenders.append(f"{typ.__module__}.{typ.__qualname__}.{name} = {d!r}")
    assert not offenders, offenders


def test_z_d_is_checked_against_the_working_range():
    with pytest.raises(ConfigurationError, match="z_d"):
        CitrusServo(MEHTA_CIH, MEHTA_SIMULATION, CITRUS, SwitchingConfig(z_d=20.0), dt=0.01)
    with pytest.raises(ConfigurationError, match="z_d"):  # z_d / alpha below the range
        CitrusServo(MEHTA_CIH, MEHTA_SIMULATION, CITRUS, SwitchingConfig(z_d=0.15), dt=0.01, depth_range_m=(0.14, 5))
    with pytest.raises(ConfigurationError, match="depth_range_m"):
        CitrusServo(MEHTA_CIH, MEHTA_SIMULATION, CITRUS, dt=0.01, depth_range_m=(0.02, math.inf))
    scene = CitrusScene(np.array([[0.5, 0.4, 2.5]]), np.array([[0.5, 0.4, 2.5]]), PendulumSway(0.0), CITRUS)
    g = GainTable.stack([MEHTA_SIMULATION], [True])
    with pytest.raises(ConfigurationError, match="z_d") as err:
        citrus_runner(scene, MEHTA_CIH, g, SwitchingConfig(z_d=12.0), CitrusTiming(duration_s=0.1),
                      camera_pose0=SE3.identity(1))
    assert isinstance(err.value, ValueError)
    citrus_runner(scene, MEHTA_CIH, g, SwitchingConfig(z_d=0.15), CitrusTiming(duration_s=0.1),
                  camera_pose0=SE3.identity(1))
