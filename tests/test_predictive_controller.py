"""Our controller (control/predictive_robust.py) on issue 10's field case, and its input guards.

The claim (a test that can fail): on ``sway140_cam30_lat100`` (30 Hz hand camera, 100 ms latency, 140 mm sway,
kinematic citrus world) ours reaches the fruit within 3 s with a steady image RMS <= 5 px, below the seed's robust
(printed gains) and non-robust controllers on the same runs."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.cameras.pinhole import MEHTA_CIH
from harvest_servo.config.load import ConfigKeyError, load_config
from harvest_servo.control.predictive_robust import (
    PredictiveRobustController,
    PredictiveRobustGains,
    loop_gains,
    robust_term,
)
from harvest_servo.control.rotate_then_translate import SwitchingConfig
from harvest_servo.errors import InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.runs.citrus import run_citrus_config
from harvest_servo.runs.field_case import field_config, steady_jerk
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.scenarios.field_case import FIELD_CASE, FIELD_CASES
from harvest_servo.stages.records import FruitEstimate, RobotState, Status

LIMITS = TwistLimits(v_max=2.0, w_max=3.0)


@pytest.fixture(scope="module")
def field_runs():
    out = {}
    for c in ("ours", "robust_paper", "nonrobust"):
        out[(c, 0)] = run_citrus_config(field_config(FIELD_CASE, c, 0), log=False).metrics
    out[("ours", 1)] = run_citrus_config(field_config(FIELD_CASE, "ours", 1), log=False).metrics
    return out


def test_field_case_is_the_issue_s_setting():
    cfg = field_config(FIELD_CASE, "ours", 0)
    assert FIELD_CASE.name == "sway140_cam30_lat100"
    assert cfg.cameras["hand"].rate_hz == 30.0 and cfg.cameras["hand"].latency_ms == 100.0
    assert cfg.controller.kind == "predictive_robust" and cfg.world.kind == "citrus_kinematic"
    assert abs(FIELD_CASE.sweep_mm - 138.9) < 0.1  # the seed's d_c = 140 mm case (r = 400 mm, 10 deg)


@pytest.mark.parametrize("seed", [0, 1])
def test_ours_reaches_the_swaying_fruit_within_3s_and_holds_it_within_5px(field_runs, seed):
    m = field_runs[("ours", seed)]
    assert m["reached"] and m["t_depth_s"] <= 3.0
    assert m["steady_rms_px"] <= 5.0
    assert m["lost_fraction"] == 0.0


def test_ours_beats_the_seed_controllers_on_the_same_run(field_runs):
    ours = field_runs[("ours", 0)]
    for c in ("robust_paper", "nonrobust"):
        seed_m = field_runs[(c, 0)]
        assert ours["steady_rms_px"] < seed_m["steady_rms_px"] / 5
        assert ours["steady_command_jump_m_s"] < seed_m["steady_command_jump_m_s"]
        if seed_m["reached"]:
            assert ours["t_depth_s"] <= seed_m["t_depth_s"]


def test_every_field_case_builds_a_valid_config():
    for case in FIELD_CASES.values():
        for c in ("ours", "robust_paper", "robust_bounding", "nonrobust"):
            cfg = field_config(case, c, 3)
            assert cfg.cameras["hand"].rate_hz == case.camera_hz


def test_config_section_errors_name_the_key():
    with pytest.raises(ConfigKeyError, match=r"controller\.predictive\.k_lateral"):
        load_config("mehta2016", ["controller.kind=predictive_robust", "controller.predictive.k_lateral=-1"])
    with pytest.raises(ConfigKeyError, match="omega0_rad_s"):
        load_config("mehta2016", ["controller.predictive.omega0_rad_s=100"])


# --- the laws' pieces ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("T", [1e-3, 1e-2, 1 / 30, 0.1])
def test_loop_gain_is_bounded_by_the_period(T):
    g = PredictiveRobustGains()
    k, eps = loop_gains(g.k_lateral, g.gamma_lateral, T, g.robust_fraction, g.max_loop_gain)
    assert (k + g.gamma_lateral**2 / eps) * T <= g.max_loop_gain + 1e-12
    # a small error: the robust term is linear with that local gain; a large one: its magnitude stays below gamma
    e = np.array([1e-9, 0.0])
    assert np.allclose(robust_term(e, g.gamma_lateral, eps) / e[0], [g.gamma_lateral**2 / eps, 0.0], rtol=1e-5)
    assert np.linalg.norm(robust_term(np.array([10.0, 5.0]), g.gamma_lateral, eps)) < g.gamma_lateral


def test_sampled_loop_does_not_chatter():
    """``e+ = e - T (k e + robust(e))`` with the period-chosen eps never changes sign (no chattering)."""
    g = PredictiveRobustGains()
    T = 1 / 30
    k, eps = loop_gains(g.k_lateral, g.gamma_lateral, T, g.robust_fraction, g.max_loop_gain)
    e = np.array([0.03, -0.02])
    for _ in range(200):
        e2 = e - T * (k * e + robust_term(e, g.gamma_lateral, eps))
        assert np.all(np.sign(e2) == np.sign(e)) or np.allclose(e2, 0, atol=1e-300)
        e = e2
    assert np.linalg.norm(e) < 1e-12


def test_bad_gains_name_the_field():
    with pytest.raises(InvalidParameterError, match="robust_fraction"):
        PredictiveRobustGains(robust_fraction=1.5)
    with pytest.raises(InvalidParameterError, match="k_lateral"):
        PredictiveRobustGains(k_lateral=0.0)


# --- input guards (hypothesis) ---------------------------------------------------------------------------------------
finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
pos = st.floats(-10.0, 10.0, allow_nan=False)
unit = st.floats(-1.0, 1.0, allow_nan=False)


def _rotation(q: tuple[float, float, float, float]) -> np.ndarray:
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n < 1e-6:
        return np.eye(3)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _estimate(m, p, z, valid, stamp):
    return FruitEstimate(np.array([m]), "cih", np.array([p]), np.array([z]), np.array([valid]), np.array([0]),
                         stamp)


def _state(R, c, prox=False, t=0.0):
    return RobotState(SE3(R[None], np.array([c])), proximity=np.array([prox]), time_s=t)


ticks = st.lists(st.tuples(st.tuples(finite, finite, finite), st.tuples(finite, finite),
                           st.floats(1e-3, 1e3), st.booleans(), st.tuples(pos, pos, pos), st.booleans()),
                 min_size=1, max_size=8)


@settings(max_examples=60, deadline=None)
@given(ticks, st.tuples(unit, unit, unit, unit), st.sampled_from([1 / 30, 1e-2, 1e-3]))
def test_any_finite_input_gives_a_finite_within_limit_command(seq, q, T):
    ctrl = PredictiveRobustController(MEHTA_CIH, PredictiveRobustGains(), SwitchingConfig(), limits=LIMITS)
    R = _rotation(q)
    for k, (m, p, z, valid, c, prox) in enumerate(seq):
        t = k * T
        cmd = ctrl.step(_estimate(m, p, z, valid, t - 3 * T), _state(R, c, prox, t), t, T)
        v, w = np.asarray(cmd.twist.v), np.asarray(cmd.twist.w)
        assert np.all(np.isfinite(v)) and np.all(np.isfinite(w))
        assert np.linalg.norm(v) <= LIMITS.v_max and np.linalg.norm(w) <= LIMITS.w_max
        assert isinstance(Status(int(cmd.status[0])), Status)


bad = st.sampled_from([math.nan, math.inf, -math.inf])


@settings(max_examples=60, deadline=None)
@given(ticks, bad, st.sampled_from(["pose", "fixed", "centroid", "depth"]))
def test_any_non_finite_input_gives_an_explicit_status_and_zero_command(seq, x, where):
    ctrl = PredictiveRobustController(MEHTA_CIH, PredictiveRobustGains(), SwitchingConfig(), limits=LIMITS)
    T = 1 / 30
    for k, (m, p, z, _, c, _) in enumerate(seq):  # some finite ticks first (state built up)
        ctrl.step(_estimate(m, p, z, True, k * T), _state(np.eye(3), c, False, k * T), k * T, T)
    t = len(seq) * T
    m, p, z, _, c, _ = seq[-1]
    R = np.eye(3)
    m, p, c = np.array(m, float), np.array(p, float), np.array(c, float)
    if where == "pose":
        c[1] = x
    elif where == "fixed":
        m[0] = x
    elif where == "centroid":
        p[1] = x
    else:
        z = x
    cmd = ctrl.step(_estimate(m, p, z, True, t), _state(R, c, False, t), t, T)
    assert int(cmd.status[0]) in (Status.INVALID_ESTIMATE, Status.NON_FINITE)
    assert np.all(np.asarray(cmd.twist.v) == 0.0) and np.all(np.asarray(cmd.twist.w) == 0.0)


def test_steady_jerk_of_a_constant_and_a_parabola():
    t = np.arange(100) * 0.01
    assert steady_jerk(t, np.ones((100, 3))) == 0.0
    v = np.stack([t**2, 0 * t, 0 * t], -1)
    assert abs(steady_jerk(t, v) - 2.0) < 1e-6


@pytest.mark.parametrize(("lateral_m", "used"), [(0.15, False), (0.03, True)])
def test_a_hand_detection_off_the_fixed_estimate_is_a_neighbour_not_the_target(lateral_m, used):
    """The estimator takes the hand detection nearest the fixed camera's projection even while the target is out of
    the hand image: a neighbour 0.15 m beside the fixed estimate must neither feed the predictor nor set the first
    (full) offset correction; a detection 3 cm off (a calibration offset) is the target."""
    ctrl = PredictiveRobustController(MEHTA_CIH, PredictiveRobustGains(), SwitchingConfig(), limits=LIMITS)
    T, m, cam = 1 / 30, np.array([0.0, 0.0, 0.5]), MEHTA_CIH
    ctrl.step(_estimate(m, (math.nan, math.nan), math.nan, False, math.nan), _state(np.eye(3), np.zeros(3)), 0.0, T)
    p = (cam.u0 + cam.fx * lateral_m / 0.5, cam.v0)
    ctrl.step(_estimate(m, p, 0.5, True, 0.0), _state(np.eye(3), np.zeros(3), t=T), T, T)
    tr = ctrl.trials[0]
    assert (tr.offset_events == 1) is used
    assert abs(tr.predictor.rest_m[0] - (lateral_m if used else 0.0)) < 0.02
