import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.analysis.depth_from_size import CITRUS, area_for_depth
from harvest_servo.cameras.pinhole import MEHTA_CIH
from harvest_servo.control.gains import MEHTA_SIMULATION
from harvest_servo.control.citrus_servo import CitrusServo
from harvest_servo.control.rotate_then_translate import SwitchingConfig
from harvest_servo.errors import InvalidParameterError
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.stages.records import Detection, Phase, Status

cam = MEHTA_CIH
AREA_1M = float(area_for_depth(1.0, cam, CITRUS))


def make(v_max=0.5, w_max=1.0, **kw):
    return CitrusServo(cam, MEHTA_SIMULATION, CITRUS, SwitchingConfig(**kw), TwistLimits(v_max, w_max), dt=0.01)


def CihDetection(p, area, valid):  # noqa: N802 - a detection of the hand camera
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
