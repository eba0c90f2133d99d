"""Wang's dual-camera IBVS (1)-(10) on the citrus world's free flyer (control/dual_camera_citrus.py, issue 10)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.benchmark.controllers import bench_controller
from harvest_servo.benchmark.scenarios import bench_scenario
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.config.load import ConfigKeyError, load_config
from harvest_servo.control.dual_camera_citrus import CitrusEventStage, DualCameraCitrus, DualCameraCitrusConfig
from harvest_servo.control.dual_camera_ibvs import DualCameraIbvsConfig
from harvest_servo.control.error_compensation import CumulativeErrorCompensation
from harvest_servo.control.rotate_then_translate import SwitchingConfig
from harvest_servo.errors import InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.runs.benchmark import bench_config
from harvest_servo.runs.citrus import run_citrus_config
from harvest_servo.runs.execute import check_kinds, execute
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.stages.records import FruitEstimate, Phase, RobotState, Status

CAM = PinholeCamera(382.23, 383.80, 162.11, 114.83, 320, 240)
ETH = PinholeCamera(436.06, 437.19, 155.85, 119.57, 320, 240)
LIMITS = TwistLimits(v_max=2.0, w_max=1.0)
RADIUS = 0.037


def _ctrl(**kw: object) -> DualCameraCitrus:
    cfg = DualCameraCitrusConfig(**{"speed_m_s": 1.0, **kw})  # type: ignore[arg-type]
    return DualCameraCitrus(CAM, cfg, SwitchingConfig(z_d=0.15, halt_on_proximity=True), eth_camera=ETH,
                            limits=LIMITS)


def _estimate(m_cam: np.ndarray, px: np.ndarray, z: float, valid: bool, stamp: float) -> FruitEstimate:
    return FruitEstimate(np.reshape(m_cam, (1, 3)), "cih", np.reshape(px, (1, 2)), np.array([z]),
                         np.array([valid]), np.array([0]), stamp)


def _loop(ctrl: DualCameraCitrus, fruit_b: np.ndarray, bias_b: np.ndarray, c0: np.ndarray, R: np.ndarray,
          t_end: float = 6.0, dt: float = 0.01) -> tuple[float | None, np.ndarray]:
    """A still fruit, a fixed-camera estimate with a constant bias, an ideal hand camera at every tick; the camera
    follows the twist exactly. Returns the time the IR switch fired (None if never) and the final position."""
    c = c0.astype(float).copy()
    t = 0.0
    while t < t_end:
        X = R.T @ (fruit_b - c)
        seen = X[2] > 0.05 and abs(X[0] / X[2] * CAM.fx) < 160 and abs(X[1] / X[2] * CAM.fy) < 120
        px = np.array([CAM.u0 + CAM.fx * X[0] / X[2], CAM.v0 + CAM.fy * X[1] / X[2]]) if seen else np.full(2, np.nan)
        prox = bool(0 < X[2] <= 0.15 and math.hypot(X[0], X[1]) <= RADIUS)
        est = _estimate(R.T @ (fruit_b + bias_b - c), px, float(X[2]), bool(seen), t)
        cmd = ctrl.step(est, RobotState(SE3(R[None], c[None]), proximity=np.array([prox]), time_s=t), t, dt)
        if prox:
            return t, c
        assert cmd.twist is not None
        v = np.asarray(cmd.twist.v)[0]
        assert np.all(np.isfinite(v)) and np.linalg.norm(v) <= LIMITS.v_max
        c = c + R @ v * dt
        t += dt
    return None, c


R_START = np.array([[0.4698, -0.1955, 0.8608], [0.1710, 0.9769, 0.1285], [-0.8660, 0.0868, 0.4924]])
U, _, VT = np.linalg.svd(R_START)
R_START = U @ VT  # the preset's rotation, re-orthonormalised
FRUIT = np.array([0.5, 0.4, 2.5])
BIAS = np.array([0.01, -0.008, 0.15])
C0 = np.array([0.02, 0.06, 0.65])


def test_reaches_a_still_fruit_in_a_small_loop() -> None:
    ctrl = _ctrl()
    t, _ = _loop(ctrl, FRUIT, BIAS, C0, R_START)
    assert t is not None and t < 6.0
    assert ctrl.stage == [CitrusEventStage.REACHED]
    started, converged = ctrl.events()
    assert started == 1 and converged == 1 and 1 <= ctrl.iterations() <= 10


def test_reaches_still_fruit_in_the_citrus_world() -> None:
    s = bench_scenario("still")
    ov = s.config_overrides(0)
    ov.update({"controller.kind": "dual_camera_citrus", "duration_s": 4.0})
    res = execute(load_config(s.preset, ov), log=False)
    assert res.metrics["reached"] is True
    assert res.metrics["controller"] == "dual_camera_citrus"
    assert 0.0 < res.metrics["t_depth_s"] < 4.0


def test_compensation_memory_follows_eqs_9_and_10() -> None:
    """Two events on the same constant ETH offset: each converged event's dislocation d(tau) (9) is the sum of its
    corrections and is recorded; the next event starts from m^F + sum d (10), as CumulativeErrorCompensation does."""
    ctrl = _ctrl()
    ref = CumulativeErrorCompensation()
    firsts = []
    for _ in range(3):
        ctrl.reset()  # a new event, the memory kept
        assert ctrl.stage == [CitrusEventStage.START]
        t, _ = _loop(ctrl, FRUIT, BIAS, C0, R_START)
        assert t is not None
        law = ctrl.law()
        d = law.dislocation_px
        # the event started at m^F + the memory so far (10): its desired pixel now is that start plus d (5), (9)
        X = R_START.T @ (FRUIT + BIAS - C0)
        m_F = np.array([ETH.u0 + ETH.fx * X[0] / X[2], ETH.v0 + ETH.fy * X[1] / X[2]])
        np.testing.assert_allclose(law.desired_eth_px, ref.apply(m_F) + d, atol=1e-9)
        firsts.append(ctrl.iterations())
        ref.record_event(d)
        np.testing.assert_allclose(ctrl.memory().total_px, ref.total_px, atol=1e-12)
        assert len(ctrl.memory().history) == len(ref.history)
    # the constant offset is learnt: the first event needs corrections, the later ones start inside the box (8)
    assert np.linalg.norm(ctrl.memory().history[0]) > 5.0
    assert firsts[0] > 1 and firsts[-1] == 1
    np.testing.assert_allclose(ctrl.memory().history[-1], 0.0)
    ctrl.forget()
    assert ctrl.memory().history == []


def test_compensation_off_records_nothing() -> None:
    ctrl = _ctrl(compensation=False)
    assert _loop(ctrl, FRUIT, BIAS, C0, R_START)[0] is not None
    np.testing.assert_array_equal(ctrl.memory().total_px, np.zeros(2))


finite = st.floats(-1e6, 1e6, allow_nan=False)
weird = st.sampled_from([math.nan, math.inf, -math.inf])


@settings(max_examples=60, deadline=None)
@given(m=st.tuples(finite, finite, finite), px=st.tuples(finite, finite), z=finite, valid=st.booleans(),
       c=st.tuples(finite, finite, finite), q=st.tuples(finite, finite, finite, finite), prox=st.booleans(),
       stamps=st.lists(st.floats(0.0, 100.0), min_size=1, max_size=12))
def test_finite_inputs_give_a_finite_command_within_the_limits(m, px, z, valid, c, q, prox, stamps) -> None:
    qa = np.array(q, float)
    R = np.eye(3)
    if np.linalg.norm(qa) > 1e-3:
        w, x, y, zq = qa / np.linalg.norm(qa)
        R = np.array([[1 - 2 * (y * y + zq * zq), 2 * (x * y - zq * w), 2 * (x * zq + y * w)],
                      [2 * (x * y + zq * w), 1 - 2 * (x * x + zq * zq), 2 * (y * zq - x * w)],
                      [2 * (x * zq - y * w), 2 * (y * zq + x * w), 1 - 2 * (x * x + y * y)]])
    ctrl = _ctrl()
    robot = RobotState(SE3(R[None], np.array(c)[None]), proximity=np.array([prox]))
    for k, stamp in enumerate(sorted(stamps)):
        cmd = ctrl.step(_estimate(np.array(m), np.array(px), z, valid, stamp), robot, 0.01 * k, 0.01)
        assert cmd.twist is not None
        v, w = np.asarray(cmd.twist.v), np.asarray(cmd.twist.w)
        assert np.all(np.isfinite(v)) and np.all(np.isfinite(w))
        assert np.linalg.norm(v) <= LIMITS.v_max and np.linalg.norm(w) <= LIMITS.w_max
        assert Status(int(cmd.status[0])) in Status and Phase(int(cmd.phase[0])) in Phase
        for e in cmd.errors.values():
            assert not np.any(np.isinf(e))


@settings(max_examples=40, deadline=None)
@given(bad=weird, where=st.sampled_from(["pose", "position", "pixel", "depth"]), warm=st.integers(0, 40))
def test_non_finite_inputs_give_an_explicit_status_and_zero(bad, where, warm) -> None:
    ctrl = _ctrl()
    t = 0.0
    for _ in range(warm):  # somewhere along a normal approach
        X = R_START.T @ (FRUIT - C0)
        ctrl.step(_estimate(R_START.T @ (FRUIT + BIAS - C0), np.full(2, np.nan), float(X[2]), False, t),
                  RobotState(SE3(R_START[None], C0[None])), t, 0.01)
        t += 0.01
    R, c = R_START.copy(), C0.copy()
    m = R_START.T @ (FRUIT + BIAS - C0)
    px, z, valid = np.array([160.0, 120.0]), 0.7, True
    if where == "pose":
        c[1] = bad
    elif where == "position":
        m[2] = bad
        valid = False
    elif where == "pixel":
        px[0] = bad
    else:
        z = bad
    cmd = ctrl.step(_estimate(m, px, z, valid, t), RobotState(SE3(R[None], c[None])), t, 0.01)
    assert cmd.twist is not None
    np.testing.assert_array_equal(np.asarray(cmd.twist.v), 0.0)
    np.testing.assert_array_equal(np.asarray(cmd.twist.w), 0.0)
    expected = {"pose": Status.NON_FINITE}.get(where, Status.INVALID_ESTIMATE)
    assert Status(int(cmd.status[0])) is expected


def test_config_is_validated() -> None:
    with pytest.raises(InvalidParameterError, match="speed_m_s"):
        DualCameraCitrusConfig(speed_m_s=0.0)
    with pytest.raises(InvalidParameterError, match="standoff_depth_m"):
        DualCameraCitrusConfig(standoff_depth_m=-1.0)
    with pytest.raises(InvalidParameterError, match="fruit_agree_px"):
        DualCameraCitrusConfig(fruit_agree_px=math.nan)
    with pytest.raises(InvalidParameterError, match="gain"):
        DualCameraCitrusConfig(DualCameraIbvsConfig(gain=0.0))
    with pytest.raises(ConfigKeyError, match=r"controller\.kind"):
        check_kinds(load_config("wang", {"controller.kind": "dual_camera_citrus"}))


def test_benchmark_runs_it_in_both_worlds() -> None:
    assert bench_config("dual_camera_ibvs", "still", 0).controller.kind == "dual_camera_citrus"
    assert bench_config("dual_camera_ibvs", "tomato_still", 0).controller.kind == "dual_camera_ibvs"


def _field_case(controller: str, seed: int, duration_s: float) -> dict[str, object]:
    s = bench_scenario("sway140_cam30_lat100")
    ov = s.config_overrides(seed)
    ov.update(dict(bench_controller(controller).overrides_for(s.world)))
    ov["duration_s"] = duration_s  # the trial cut short (the test's budget); reaching is decided before
    return run_citrus_config(load_config(s.preset, ov), log=False).metrics


def test_ours_beats_it_in_the_field_case() -> None:
    """Issue 10's field case (30 Hz, 100 ms latency, 140 mm sway), common seeds, 4 s: ours reaches on every seed and
    sooner than the dual-camera IBVS (or it does not reach)."""
    for seed in (0, 1):
        ours = _field_case("ours", seed, 4.0)
        wang = _field_case("dual_camera_ibvs", seed, 4.0)
        assert ours["reached"] is True
        assert not wang["reached"] or ours["t_depth_s"] < wang["t_depth_s"]  # type: ignore[operator]
