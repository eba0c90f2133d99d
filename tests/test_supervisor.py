import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.control.gains import MEHTA_SIMULATION
from harvest_servo.control.records import CihDetection, Phase, Status
from harvest_servo.control.supervisor import Supervisor, SupervisorConfig
from harvest_servo.errors import InvalidParameterError
from harvest_servo.cameras.pinhole import MEHTA_CIH
from harvest_servo.analysis.depth_from_size import CITRUS, area_for_depth

cam = MEHTA_CIH
AREA_1M = float(area_for_depth(1.0, cam.fx, cam.fy, CITRUS))


def make(**kw):
    return Supervisor(cam, MEHTA_SIMULATION, CITRUS, SupervisorConfig(**kw), dt=0.01)


def seen(p=(170.0, 120.0), area=AREA_1M):
    return CihDetection(np.array(p), area, True)


def test_rotate_then_translate():
    s = make()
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
    for bad in (CihDetection(np.array([np.nan, 1.0]), AREA_1M, True),
                CihDetection(np.array([-50.0, 100.0]), AREA_1M, True),
                CihDetection(np.array([170.0, 120.0]), -1.0, True)):
        cmd = s.step([0.0, 0.0, 1.0], bad)
        if s.phase is Phase.TRANSLATE:
            assert cmd.status is Status.TARGET_LOST
            assert np.all(cmd.v_c == 0) and np.all(cmd.w_c == 0)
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
    raw = make().step([0.3, 0.2, 1.0], seen())
    cmd = s.step([0.3, 0.2, 1.0], seen())
    assert cmd.status is Status.SATURATED
    assert np.isclose(np.linalg.norm(cmd.w_c), 0.1)
    np.testing.assert_allclose(cmd.w_c / 0.1, raw.w_c / np.linalg.norm(raw.w_c))


def test_config_validation():
    with pytest.raises(InvalidParameterError, match="z_d"):
        SupervisorConfig(z_d=0.0)
    with pytest.raises(ValueError, match="rotation_tolerance"):
        SupervisorConfig(rotation_tolerance=4.0)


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
