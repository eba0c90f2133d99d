"""Closed-loop behaviour of the citrus visual servo on the free-flying camera."""

from dataclasses import replace

import numpy as np
import pytest

from harvest_servo.errors import InvalidParameterError
from harvest_servo.experiments.mehta2016.reproduction import (
    Mehta2016Config,
    RunCase,
    gammas_for,
    paper_gammas,
    run_metrics,
    simulate_cases,
)
from harvest_servo.worlds.citrus_loop import LoopTiming
from harvest_servo.worlds.fruit_motion import PendulumSway

CFG = replace(Mehta2016Config(), duration_s=6.0)


def _run(cases, hz=1000.0, seed=0, cfg=CFG):
    tr = simulate_cases(cfg, cases, hz, np.random.default_rng(seed))
    return tr, [run_metrics(tr, b, cfg, c) for b, c in enumerate(cases)]


def test_stationary_fruit_converges_with_both_controllers():
    g = paper_gammas(CFG.gains)
    _, ms = _run([RunCase("robust", "paper", 0.0, 1000.0, g), RunCase("nonrobust", "paper", 0.0, 1000.0, g)],
                 cfg=replace(CFG, duration_s=8.0))
    for m in ms:
        assert m["reached"], m
        assert m["steady_rms_px"] < 1.0
        assert abs(m["final_depth_error_mm"] + CFG.z_d * 1e3 * (1 - 1 / CFG.gains.alpha)) < 5.0  # z -> z_d/alpha
    # the robust rotation term makes the rotation phase much faster (gamma_w = 2 rad/s)
    assert ms[0]["t_switch_s"] < 0.5 * ms[1]["t_switch_s"]


def test_robust_beats_nonrobust_under_fruit_motion():
    stem = 0.4  # d_c = 139 mm
    gb = gammas_for(CFG, PendulumSway(stem))
    _, (rob, non) = _run([RunCase("robust", "bounding", stem, 1000.0, gb),
                          RunCase("nonrobust", "bounding", stem, 1000.0, gb)])
    assert rob["gamma_p_holds"]
    assert rob["reached"] and not non["reached"]
    assert rob["steady_rms_px"] < 0.1 * non["steady_rms_px"]
    assert rob["steady_rms_px"] < 5.0


def test_paper_gammas_do_not_bound_the_disturbance():
    stem = 0.4
    _, (m,) = _run([RunCase("robust", "paper", stem, 1000.0, paper_gammas(CFG.gains))])
    assert m["max_dp_px_s"] > 10 * CFG.gains.gamma_p
    assert m["gamma_p_holds"] is False


def test_deterministic_given_seed_and_noise_matters():
    g = paper_gammas(CFG.gains)
    c = [RunCase("robust", "paper", 0.2, 1000.0, g)]
    cfg = replace(CFG, duration_s=1.0)
    a, _ = _run(c, seed=5, cfg=cfg)
    b, _ = _run(c, seed=5, cfg=cfg)
    d, _ = _run(c, seed=6, cfg=cfg)
    np.testing.assert_array_equal(a.cam_t, b.cam_t)
    assert not np.array_equal(a.cam_t, d.cam_t)


def test_low_camera_rate_degrades_bounding_case():
    stem = 0.4
    gb = gammas_for(CFG, PendulumSway(stem))
    _, (fast,) = _run([RunCase("robust", "bounding", stem, 1000.0, gb)])
    _, (slow,) = _run([RunCase("robust", "bounding", stem, 30.0, gb)], hz=30.0)
    assert slow["steady_rms_px"] > 3 * fast["steady_rms_px"]


def test_timing_multiples_checked():
    with pytest.raises(InvalidParameterError, match="controller_period"):
        LoopTiming(dt=1e-3, controller_period=1.5e-3, camera_period=3e-3)
    with pytest.raises(InvalidParameterError, match="camera_period"):
        LoopTiming(dt=1e-3, controller_period=2e-3, camera_period=3e-3)
    assert LoopTiming.at_camera_rate(30.0).steps == 24000


def test_latency_and_saturation_options_keep_commands_finite_and_limited():
    from harvest_servo.control.gains import GainTable
    from harvest_servo.control.supervisor import SupervisorConfig
    from harvest_servo.experiments.mehta2016.reproduction import SEED_CAM_T, SEED_R, make_scene
    from harvest_servo.cameras.pinhole import MEHTA_CIH
    from harvest_servo.worlds.citrus_loop import run_citrus_loop
    from harvest_servo.worlds.free_camera import FreeCameraWorld

    cfg = SupervisorConfig(v_max=0.5, w_max=1.0)
    world = FreeCameraWorld(SEED_R[None], SEED_CAM_T[None])
    scene = make_scene(CFG, np.array([0.3]))
    timing = LoopTiming(dt=1e-3, controller_period=1e-3, camera_period=1e-2, latency_s=0.02, duration_s=3.0)
    tr = run_citrus_loop(world, scene, MEHTA_CIH, GainTable.stack([CFG.gains], [True]), cfg, timing,
                         np.random.default_rng(0))
    assert np.all(np.isfinite(tr.v_c)) and np.all(np.isfinite(tr.w_c))
    assert np.max(np.linalg.norm(tr.v_c, axis=-1)) <= 0.5 + 1e-9
    assert np.max(np.linalg.norm(tr.w_c, axis=-1)) <= 1.0 + 1e-9
    assert np.any(tr.status == 2)  # SATURATED was reported
