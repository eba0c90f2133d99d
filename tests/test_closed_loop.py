"""Closed-loop behaviour of the citrus system (stages on the runner) on the free-flying camera."""

from dataclasses import replace

import numpy as np
import pytest

from harvest_servo.analysis.depth_from_size import CITRUS, FruitGeometry
from harvest_servo.analysis.disturbance_bounds import bounding_gammas
from harvest_servo.cameras.pinhole import MEHTA_CIH, MEHTA_FIXED
from harvest_servo.control.gains import MEHTA_SIMULATION, GainTable
from harvest_servo.control.rotate_then_translate import SwitchingConfig
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import project_to_so3
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.scenarios.citrus import CitrusTiming, run_citrus
from harvest_servo.stages.records import Phase, Status
from harvest_servo.worlds.citrus_world import CitrusScene
from harvest_servo.worlds.fruit_motion import PendulumSway

R0 = project_to_so3(np.array([[0.4698, -0.1955, 0.8608], [0.1710, 0.9769, 0.1285], [-0.8660, 0.0868, 0.4924]]))
T0 = np.array([0.02, 0.06, 0.65])
FRUIT = np.array([0.5, 0.4, 2.5])
ESTIMATE = np.array([0.51, 0.392, 2.65])
FAST = TwistLimits(v_max=50.0, w_max=50.0)
SW = SwitchingConfig(halt_on_proximity=False)


def _scene(stems, estimate=ESTIMATE):
    B = len(stems)
    return CitrusScene(np.repeat(FRUIT[None], B, 0), np.repeat(estimate[None], B, 0),
                       PendulumSway(np.asarray(stems, float)), CITRUS)


def _run(stems, robust, hz=1000.0, duration=6.0, seed=0, gammas=None, limits=FAST, sw=SW, latency=0.0):
    g = MEHTA_SIMULATION if gammas is None else MEHTA_SIMULATION.with_gammas(*gammas)
    table = GainTable.stack([g] * len(stems), robust)
    B = len(stems)
    timing = CitrusTiming.at_camera_rate(hz, duration, latency_s=latency)
    pose0 = SE3(np.repeat(R0[None], B, 0), np.repeat(T0[None], B, 0))
    tr, _ = run_citrus(_scene(stems), MEHTA_CIH, table, sw, timing, np.random.default_rng(seed),
                       camera_pose0=pose0, limits=limits)
    return tr


def _steady_rms(tr, b, window=2.0):
    steady = tr.t >= tr.t[-1] - window
    n = np.linalg.norm(tr.p_true[steady, b] - MEHTA_CIH.principal_point, axis=-1)
    return float(np.sqrt(np.mean(n**2)))


def _reached(tr, b, z_d=0.15):
    return bool(np.any((tr.z_true[:, b] > 0) & (tr.z_true[:, b] <= z_d) & (tr.lateral_true[:, b] <= CITRUS.radius)))


def _gammas(stem):
    m = PendulumSway(stem)
    return bounding_gammas(float(m.max_speed()), MEHTA_CIH, 0.15 / 1.1, MEHTA_CIH.image_radius_px,
                           float(np.linalg.norm(FRUIT - T0) - m.sweep()), 1.1, 1.0, 0.8)


def test_stationary_fruit_converges_with_both_controllers():
    tr = _run([0.0, 0.0], [True, False], duration=8.0)
    for b in (0, 1):
        assert _reached(tr, b) and _steady_rms(tr, b) < 1.0
        assert abs(tr.z_true[-1, b] - 0.15 / 1.1) < 5e-3  # z -> z_d / alpha
    t_switch = [tr.t[np.argmax(tr.phase[:, b] >= Phase.TRANSLATE)] for b in (0, 1)]
    assert t_switch[0] < 0.5 * t_switch[1]  # the robust rotation term (gamma_w = 2 rad/s) is much faster


def test_robust_beats_nonrobust_under_fruit_motion():
    gb = _gammas(0.4)  # d_c = 139 mm
    tr = _run([0.4, 0.4], [True, False], gammas=gb)
    assert _reached(tr, 0) and not _reached(tr, 1)
    assert _steady_rms(tr, 0) < 5.0 and _steady_rms(tr, 0) < 0.1 * _steady_rms(tr, 1)


def test_deterministic_given_seed_and_noise_matters():
    a = _run([0.2], [True], duration=1.0, seed=5)
    b = _run([0.2], [True], duration=1.0, seed=5)
    d = _run([0.2], [True], duration=1.0, seed=6)
    np.testing.assert_array_equal(a.cam_t, b.cam_t)
    assert not np.array_equal(a.cam_t, d.cam_t)


def test_low_camera_rate_degrades_bounding_case():
    gb = _gammas(0.4)
    fast = _run([0.4], [True], gammas=gb)
    slow = _run([0.4], [True], hz=30.0, gammas=gb)
    assert _steady_rms(slow, 0) > 3 * _steady_rms(fast, 0)


def test_latency_and_default_limits_keep_commands_finite_and_limited():
    lim = TwistLimits(v_max=0.5, w_max=1.0)
    tr = _run([0.3], [True], hz=100.0, duration=3.0, limits=lim, latency=0.02)
    assert np.all(np.isfinite(tr.v_c)) and np.all(np.isfinite(tr.w_c))
    assert np.max(np.linalg.norm(tr.v_c, axis=-1)) <= 0.5 + 1e-9
    assert np.max(np.linalg.norm(tr.w_c, axis=-1)) <= 1.0 + 1e-9
    assert np.any(tr.status == Status.SATURATED)


def test_halts_at_the_proximity_switch():
    tr = _run([0.0], [True], duration=6.0, sw=replace(SW, halt_on_proximity=True))
    assert np.any(tr.phase == Phase.REACHED)
    after = tr.phase[:, 0] == Phase.REACHED
    assert np.all(tr.status[after, 0] == Status.HALTED) and np.all(tr.v_c[after] == 0)


def test_fixed_camera_estimate_reaches_a_still_fruit():
    B = 1
    sphere = FruitGeometry(0.075, 0.075)
    scene = CitrusScene(FRUIT[None], FRUIT[None], PendulumSway(0.0), sphere)
    tr, _ = run_citrus(scene, MEHTA_CIH, GainTable.stack([MEHTA_SIMULATION], [True]), SwitchingConfig(),
                       CitrusTiming(dt=1e-3, duration_s=3.0), np.random.default_rng(0),
                       camera_pose0=SE3(np.repeat(R0[None], B, 0), np.repeat(T0[None], B, 0)),
                       fixed_camera=(MEHTA_FIXED, SE3.identity()), limits=FAST)
    assert np.any(tr.phase == Phase.REACHED)
    assert np.all(np.isfinite(tr.v_c))


# --- memory: flat in the number of trials ------------------------------------------------------------------------

def _tiny_run(B, record, duration=0.3, **kw):
    g = GainTable.stack([MEHTA_SIMULATION] * B, [True] * B)
    pose0 = SE3(np.repeat(R0[None], B, 0), np.repeat(T0[None], B, 0))
    return run_citrus(_scene([0.2] * B), MEHTA_CIH, g, SW, CitrusTiming(dt=1e-3, duration_s=duration),
                      np.random.default_rng(0), camera_pose0=pose0, limits=FAST, record=record, **kw)


def _nbytes(tr):
    return sum(a.nbytes for a in tr)


def test_trace_memory_scales_with_decimation_not_more():
    from harvest_servo.worlds.citrus_recorder import recorded_ticks, trace_bytes

    full, s = _tiny_run(3, 1)
    dec, _ = _tiny_run(3, 5)
    assert s.ticks == 301 and full.t.shape == (301,) and dec.t.shape == (recorded_ticks(301, 5),) == (61,)
    assert _nbytes(full) == trace_bytes(3, 301, 1) and _nbytes(dec) == trace_bytes(3, 301, 5)
    assert _nbytes(full) / _nbytes(dec) == pytest.approx(301 / 61)
    np.testing.assert_array_equal(dec.cam_t, full.cam_t[::5])  # decimation keeps the same samples
    np.testing.assert_array_equal(dec.t, full.t[::5])
    assert _nbytes(_tiny_run(6, 5)[0]) == trace_bytes(6, 301, 5)  # linear in the trials, nothing else kept


def test_default_trace_is_decimated_to_the_budget():
    from harvest_servo.scenarios.citrus import TRACE_BUDGET_BYTES, record_every
    from harvest_servo.worlds.citrus_recorder import trace_bytes

    full, _ = _tiny_run(2, None)  # small: every tick
    assert full.t.shape == (301,)
    budget = trace_bytes(2, 301) / 7.5
    tr, _ = _tiny_run(2, None, trace_budget_bytes=budget)
    assert tr is not None and 1 < 301 / tr.t.shape[0] and _nbytes(tr) <= budget
    none, summary = _tiny_run(2, None, trace_budget_bytes=100.0)  # not even one tick fits: no trace
    assert none is None and summary.ticks == 301
    # 1e5 trials of an 8 s run at 1 kHz: the default keeps the trace under the budget (flat in the trials)
    every = record_every(None, 100000, 8001)
    assert every > 1 and trace_bytes(100000, 8001, every) <= TRACE_BUDGET_BYTES
    assert record_every(False, 10, 10) == 0 and record_every(True, 10**6, 10**6) == 1 and record_every(3, 1, 1) == 3


def test_bench_memory_reports_peak_rss_of_a_tiny_run():
    from bench.bench_memory import run

    out = run(trials=16, duration_s=0.02)
    assert out["ticks"] == 21 and out["trials"] == 16
    assert 0 < out["baseline_rss_mb"] <= out["peak_rss_mb"] < out["limit_mb"] and out["within_limit"]
