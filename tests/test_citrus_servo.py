import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.analysis.depth_from_size import CITRUS, area_for_depth
from harvest_servo.cameras.pinhole import MEHTA_CIH
from harvest_servo.control.citrus_servo import CitrusServo
from harvest_servo.control.gains import MEHTA_SIMULATION
from harvest_servo.control.rotate_then_translate import SwitchingConfig
from harvest_servo.errors import InvalidParameterError
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.stages.records import Detection, Phase, Status

cam = MEHTA_CIH
AREA_1M = float(area_for_depth(1.0, cam, CITRUS))


def make(v_max=0.5, w_max=1.0, **kw):
    return CitrusServo(cam, MEHTA_SIMULATION, CITRUS, SwitchingConfig(**kw), TwistLimits(v_max, w_max), dt=0.01)


def CihDetection(p, area, valid):
    return Detection(p, area, valid)


def seen(p=(170.0, 120.0), area=AREA_1M):
    return CihDetection(np.array(p), area, True)


def test_rotate_then_translate():
    s = make(v_max=5.0, w_max=5.0)
    cmd = s.step([0.5, 0.3, 1.0], CihDetection(np.array([np.nan, np.nan]), np.nan, False))
    assert cmd.phase is Phase.ROTATE and cmd.status is Status.OK
    assert np.allclose(cmd.v_c, 0) and np.linalg.norm(cmd.w_c) > 0
    cmd = s.step([0.01, 0.0, 1.0], seen())
    assert cmd.phase is Phase.TRANSLATE
    assert np.allclose(cmd.w_c, 0) and cmd.v_c[2] > 0


def test_stays_rotating_while_error_large_even_if_visible():
    s = make(rotation_tolerance=0.05)
    cmd = s.step([0.2, 0.0, 1.0], seen())
    assert cmd.phase is Phase.ROTATE


def test_lost_target_zero_command_then_fallback():
    s = make(lost_timeout_s=0.025)
    s.step([0.0, 0.0, 1.0], seen())
    assert s.phase is Phase.TRANSLATE
    statuses = []
    for bad in (CihDetection(np.array([-50.0, 100.0]), AREA_1M, True),  # outside the image: lost
                CihDetection(np.array([np.nan, 1.0]), AREA_1M, True),  # a NaN centroid: unusable
                CihDetection(np.array([170.0, 120.0]), -1.0, True)):  # a negative area: unusable
        cmd = s.step([0.0, 0.0, 1.0], bad)
        statuses.append(cmd.status)
        assert np.all(cmd.v_c == 0) and np.all(cmd.w_c == 0)
    assert statuses == [Status.TARGET_LOST, Status.INVALID_ESTIMATE, Status.INVALID_ESTIMATE]
    assert s.phase is Phase.ROTATE  # 3 ticks x 10 ms > 25 ms


def test_proximity_halts_and_is_absorbing():
    s = make()
    s.step([0.0, 0.0, 1.0], seen())
    cmd = s.step([0.0, 0.0, 0.1], seen(), proximity=True)
    assert cmd.status is Status.HALTED and cmd.phase is Phase.REACHED
    cmd = s.step([0.5, 0.0, 1.0], seen((10.0, 10.0)))
    assert cmd.status is Status.HALTED and np.all(cmd.v_c == 0) and np.all(cmd.w_c == 0)
    s.reset()
    assert s.phase is Phase.ROTATE


def test_invalid_estimate():
    s = make()
    cmd = s.step([np.nan, 0.0, 1.0], CihDetection(np.array([np.nan, np.nan]), np.nan, False))
    assert cmd.status is Status.INVALID_ESTIMATE and np.all(cmd.w_c == 0)
    with pytest.raises(InvalidParameterError):
        s.step([0, 0, 1.0], CihDetection(np.array([1.0, 2.0, 3.0]), 1.0, True))


def test_saturation_preserves_direction():
    s = make(v_max=0.05, w_max=0.1)
    raw = make(v_max=100.0, w_max=100.0).step([0.3, 0.2, 1.0], seen())
    cmd = s.step([0.3, 0.2, 1.0], seen())
    assert cmd.status is Status.SATURATED
    assert np.isclose(np.linalg.norm(cmd.w_c), 0.1)
    np.testing.assert_allclose(cmd.w_c / 0.1, raw.w_c / np.linalg.norm(raw.w_c))


def test_config_validation():
    with pytest.raises(InvalidParameterError, match="z_d"):
        SwitchingConfig(z_d=0.0)
    with pytest.raises(ValueError, match="rotation_tolerance"):
        SwitchingConfig(rotation_tolerance=4.0)


finite_or_not = st.one_of(st.floats(-1e3, 1e3), st.just(float("nan")), st.just(float("inf")))


@given(st.lists(finite_or_not, min_size=3, max_size=3), st.lists(finite_or_not, min_size=2, max_size=2),
       finite_or_not, st.booleans(), st.booleans())
@settings(max_examples=150, deadline=None)
def test_never_nan(m, p, area, valid, prox):
    s = make(v_max=2.0, w_max=2.0)
    for _ in range(2):
        cmd = s.step(np.array(m), CihDetection(np.array(p), area, valid), prox)
        assert np.all(np.isfinite(cmd.v_c)) and np.all(np.isfinite(cmd.w_c))
        assert np.linalg.norm(cmd.v_c) <= 2.0 + 1e-9 and np.linalg.norm(cmd.w_c) <= 2.0 + 1e-9
        assert isinstance(cmd.status, Status)


def test_tiny_blob_is_an_invalid_estimate_not_a_command():
    """A "valid" 1 px^2 blob means a fruit ~30 m away: outside the working range, so no command (issue 6)."""
    s = make()
    s.step([0.0, 0.0, 1.0], seen())
    assert s.phase is Phase.TRANSLATE
    cmd = s.step([0.0, 0.0, 1.0], CihDetection(np.array([170.0, 120.0]), 1.0, True))
    assert cmd.status is Status.INVALID_ESTIMATE
    assert np.all(cmd.v_c == 0) and np.all(cmd.w_c == 0)


def test_z_d_outside_the_working_range_is_rejected():
    with pytest.raises(InvalidParameterError, match="z_d"):
        make(z_d=1e9)


def test_default_limits_are_finite_and_hold():
    s = CitrusServo(cam, MEHTA_SIMULATION, CITRUS, dt=0.01)
    assert np.isfinite(s.limits.v_max) and np.isfinite(s.limits.w_max)
    cmd = s.step([2.0, 1.0, 0.5], seen())
    assert np.linalg.norm(cmd.w_c) <= s.limits.w_max + 1e-12


def test_status_prints_by_name():
    assert str(Status.TARGET_LOST) == "TARGET_LOST" and str(Phase.ROTATE) == "ROTATE"


# --- the scalar fast path agrees with the batched stages ------------------------------------------------------

_nonfinite = st.sampled_from([float("nan"), float("inf"), float("-inf")])
_m = st.one_of(
    st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-3, 3)),  # anywhere, also behind the camera
    st.tuples(st.floats(-1e-13, 1e-13), st.floats(-1e-13, 1e-13), st.floats(0.1, 3)),  # theta ~ 0
    st.tuples(st.just(0.0), st.just(0.0), st.floats(-3, 3)),  # on the axis / straight behind
    st.tuples(st.floats(-1e-13, 1e-13), st.floats(-1e-13, 1e-13), st.floats(-3, -0.1)),  # nearly behind
    st.tuples(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(0.5, 2)),  # small error: translation starts
    st.tuples(_nonfinite, st.floats(-1, 1), st.floats(-1, 1)),  # unusable estimate
    st.tuples(st.floats(-1e300, 1e300), st.floats(-1e300, 1e300), st.floats(-1e300, 1e300)),
)
_p = st.one_of(st.tuples(st.floats(-30, 350), st.floats(-30, 270)),  # in view, near and over the border
               st.tuples(st.floats(150, 175), st.floats(105, 125)),  # near the centre
               st.tuples(_nonfinite, st.floats(0, 240)))
_area = st.one_of(st.floats(0.005, 20).map(lambda z: float(area_for_depth(z, cam, CITRUS))),  # depths in/out of range
                  st.sampled_from([0.0, -1.0, float("nan"), float("inf"), 5e-324, 1e308]))
_tick = st.tuples(_m, _p, _area, st.booleans(), st.integers(0, 40).map(lambda k: k == 0),
                  st.one_of(st.none(), st.floats(0.0, 0.3)))


@given(st.lists(_tick, min_size=1, max_size=25), st.floats(0.01, 3.0), st.floats(0.01, 3.0), st.booleans(),
       st.sampled_from([1e-3, 0.01, 0.05]))
@settings(max_examples=300, deadline=None)
def test_fast_path_agrees_with_the_batched_stages(ticks, v_max, w_max, halt, dt):
    sw = SwitchingConfig(halt_on_proximity=halt, lost_timeout_s=0.04)
    lim = TwistLimits(v_max, w_max, v_decel=2.0, w_decel=4.0, timeout_s=0.1)
    fast = CitrusServo(cam, MEHTA_SIMULATION, CITRUS, sw, lim, dt=dt)
    ref = CitrusServo(cam, MEHTA_SIMULATION, CITRUS, sw, lim, dt=dt, batched=True)
    for m, p, area, valid, prox, age in ticks:
        stamp = None if age is None else fast.t - age  # age > timeout: stale
        a = fast.step(np.array(m), CihDetection(np.array(p), area, valid), prox, stamp)
        b = ref.step(np.array(m), CihDetection(np.array(p), area, valid), prox, stamp)
        assert (a.phase, a.status) == (b.phase, b.status)
        for x, y in ((a.v_c, b.v_c), (a.w_c, b.w_c), (a.e_w, b.e_w), (a.e_v1, b.e_v1), ([a.e_v2], [b.e_v2])):
            np.testing.assert_allclose(np.asarray(x, float), np.asarray(y, float), rtol=1e-9, atol=1e-9)


def test_fast_path_edge_cases_agree():
    """The named edge cases, deterministically: theta ~ 0, fruit behind, lost target, saturation, halt, stale."""
    det = seen()
    lost = CihDetection(np.array([-50.0, 100.0]), AREA_1M, True)
    for m, d, prox, stamp, lim in (([1e-14, 0.0, 1.0], det, False, None, TwistLimits()),  # theta ~ 0
                                   ([0.0, 0.0, -1.0], det, False, None, TwistLimits()),  # straight behind
                                   ([0.1, 0.05, -1.0], det, False, None, TwistLimits()),  # behind
                                   ([0.01, 0.0, 1.0], lost, False, None, TwistLimits()),  # lost target
                                   ([0.4, 0.3, 1.0], det, False, None, TwistLimits(0.01, 0.01)),  # saturation
                                   ([0.0, 0.0, 1.0], det, True, None, TwistLimits()),  # halt
                                   ([0.4, 0.3, 1.0], det, False, -1.0, TwistLimits())):  # stale
        fast = make() if lim is None else CitrusServo(cam, MEHTA_SIMULATION, CITRUS, SwitchingConfig(), lim, dt=0.01)
        ref = CitrusServo(cam, MEHTA_SIMULATION, CITRUS, SwitchingConfig(), lim, dt=0.01, batched=True)
        for _ in range(4):
            a, b = fast.step(m, d, prox, stamp), ref.step(m, d, prox, stamp)
            assert (a.phase, a.status) == (b.phase, b.status)
            np.testing.assert_allclose(np.r_[a.v_c, a.w_c, a.e_w], np.r_[b.v_c, b.w_c, b.e_w], rtol=1e-9, atol=1e-12)


def test_batched_composition_is_bit_identical_to_the_law_functions():
    """RotateThenTranslate evaluates (9), (12), (20)+(23) column-wise: the same numbers as the law modules."""
    from harvest_servo.analysis.rotation_error import rotation_error
    from harvest_servo.control.gains import GainTable
    from harvest_servo.control.robust_rotation import rotation_law
    from harvest_servo.control.robust_translation import translation_law
    from harvest_servo.control.rotate_then_translate import RotateThenTranslate
    from harvest_servo.geometry.se3 import SE3
    from harvest_servo.stages.records import FruitEstimate, RobotState

    rng = np.random.default_rng(0)
    B = 4000
    m = rng.normal(size=(B, 3)) * rng.choice([1e-14, 1e-3, 1.0, 1e3], size=(B, 1))
    m[:50, :2] = 0.0
    m[50:60, 0] = np.nan
    p = np.c_[rng.uniform(10, 310, B), rng.uniform(10, 230, B)]  # inside the image by the margin
    z = rng.uniform(0.05, 3.0, B)
    g = GainTable.stack([MEHTA_SIMULATION.with_gammas(*rng.uniform(0, 5, 3)) for _ in range(B)], rng.random(B) < 0.7)
    for phase in (0, 1):  # all rotating, all translating
        ctrl = RotateThenTranslate(cam, g, SwitchingConfig(rotation_tolerance=1e-9), B)
        ctrl.state = ctrl.state._replace(phase=np.full(B, phase))
        est = FruitEstimate(m, "cih", p, z, np.ones(B, bool), np.zeros(B, int), 0.0, np.ones(B))
        cmd = ctrl.step(est, RobotState(SE3.identity(B), proximity=np.zeros(B, bool)), 0.0, 1e-3)
        ok = np.all(np.isfinite(m), -1) & (np.linalg.norm(m, axis=-1) > 0)
        e_w = rotation_error(np.where(ok[:, None], m, [0.0, 0.0, 1.0])).e_w
        np.testing.assert_array_equal(cmd.errors["e_w"], e_w)
        if phase == 0:
            w = rotation_law(e_w, g.k_w, g.gamma_w, g.eps_w)
            np.testing.assert_array_equal(cmd.twist.w[ok], w[ok])
        else:
            tr = translation_law(p, z, cam, 0.15, g)
            np.testing.assert_array_equal(cmd.twist.v, tr.v_c)
            np.testing.assert_array_equal(cmd.errors["e_v1"], tr.e_v1)
            np.testing.assert_array_equal(cmd.errors["e_v2"], tr.e_v2)


def test_stamp_s_is_optional_and_a_fresh_stamp_is_never_stale():
    s = make(v_max=5.0, w_max=5.0)
    a = s.step([0.3, 0.2, 1.0], seen(), stamp_s=s.t)
    assert a.status is Status.OK
    for _ in range(100):  # a stamp within the timeout is fresh
        assert s.step([0.3, 0.2, 1.0], seen(), stamp_s=s.t - 0.4).status is not Status.STALE


def test_a_gain_table_is_not_a_single_robot_gain_set():
    from harvest_servo.control.gains import GainTable
    from harvest_servo.errors import InvalidGainError

    with pytest.raises(InvalidGainError, match="gains"):
        CitrusServo(cam, GainTable.stack([MEHTA_SIMULATION], [True]), CITRUS, dt=0.01)
