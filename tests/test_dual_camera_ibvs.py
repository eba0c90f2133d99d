"""Dual-camera IBVS (4)-(8), compensation (9)-(10), target selection and the simulated event."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.control.dual_camera_ibvs import (
    DualCameraIbvs,
    DualCameraIbvsConfig,
    IbvsStatus,
    eth_pixel_to_base,
)
from harvest_servo.control.error_compensation import CumulativeErrorCompensation
from harvest_servo.control.scara_setpoint import ScaraCommand
from harvest_servo.errors import InvalidGainError, InvalidMeasurementError, InvalidParameterError
from harvest_servo.experiments.wang.event import FailureCause, run_event
from harvest_servo.experiments.wang.reproduction import STUDY_TARGET_B, WangSetup, classify_damping, clean_scene
from harvest_servo.perception.target_selection import (
    EthDetection,
    ReachableImageRegion,
    SelectionStatus,
    VehicleDirection,
    select_target,
)
from harvest_servo.perception.tomato_detector import EihTomatoDetector
from harvest_servo.robots.scara import ScaraGeometry, is_reachable
from harvest_servo.stages.records import CommandKind, Status
from harvest_servo.worlds.tomato_cameras import EihCamera
from harvest_servo.worlds.tomato_rig import ETH_CAMERA, ETH_POSE_NOMINAL
from harvest_servo.worlds.tomato_scene import PlantScene, Stem, make_tomato


def _ctrl(gain=0.2):
    return DualCameraIbvs(DualCameraIbvsConfig(gain=gain), ETH_CAMERA, ETH_POSE_NOMINAL)


def test_start_event_applies_eq1_to_3():
    c = _ctrl()
    x = c.start_event(np.array([380.0, 320.0]), 0.6)
    p = eth_pixel_to_base((380.0, 320.0), 0.6, ETH_CAMERA, ETH_POSE_NOMINAL)
    np.testing.assert_allclose(x, p - [0, 0.04, 0])
    # ETH looks along +y_B: the back-projected point lies 0.6 m in front of the camera
    assert p[1] == pytest.approx(ETH_POSE_NOMINAL.t[1] + 0.6)


def test_step_sign_convention_and_threshold():
    c = _ctrl()
    x0 = c.start_event(np.array([320.0, 240.0]), 0.6)
    st = c.step(np.array([320.0 + 100.0, 240.0]))  # target right of the EIH centre (EIH x = up, Rz(-90))
    assert st.status is IbvsStatus.MOVE
    # EIH +u maps to ETH -v (R_z(-90 deg)), i.e. the gripper moves up
    assert st.u_px[1] == pytest.approx(-20.0) and st.u_px[0] == pytest.approx(0.0, abs=1e-12)
    assert st.command_B[2] > x0[2]
    np.testing.assert_allclose(c.dislocation_px, st.u_px)
    st = c.step(np.array([335.0, 225.0]))
    assert st.status is IbvsStatus.CONVERGED


def test_lost_measurement_holds_command_and_never_nan():
    c = _ctrl()
    x0 = c.start_event(np.array([320.0, 240.0]), 0.6)
    for m, status in ((None, IbvsStatus.TARGET_LOST), (np.array([np.nan, 3.0]), IbvsStatus.INVALID_MEASUREMENT),
                      (np.array([1.0, np.inf]), IbvsStatus.INVALID_MEASUREMENT),
                      (np.array([1.0, 2.0, 3.0]), IbvsStatus.INVALID_MEASUREMENT),
                      ("not a pixel", IbvsStatus.INVALID_MEASUREMENT)):
        st = c.step(m)
        assert st.status is status
        assert st.error_px is None
        np.testing.assert_allclose(st.command_B, x0)
        assert np.all(np.isfinite(st.command_B))
    np.testing.assert_allclose(c.desired_eth_px, [320.0, 240.0])  # m_d^F untouched


def test_unreachable_correction_holds():
    g = ScaraGeometry()
    c = DualCameraIbvs(DualCameraIbvsConfig(gain=5.0), ETH_CAMERA, ETH_POSE_NOMINAL,
                       reachable=lambda x: is_reachable(g, x))
    x0 = c.start_event(np.array([380.0, 320.0]), 0.6)
    st = c.step(np.array([639.0, 479.0]))
    assert st.status is IbvsStatus.UNREACHABLE
    np.testing.assert_allclose(st.command_B, x0)
    np.testing.assert_allclose(c.dislocation_px, 0.0)


def test_reachability_test_that_raises_is_unreachable_not_an_error():
    def boom(x):
        raise ValueError("workspace model failed")

    c = DualCameraIbvs(DualCameraIbvsConfig(), ETH_CAMERA, ETH_POSE_NOMINAL, reachable=boom)
    x0 = c.start_event(np.array([380.0, 320.0]), 0.6)
    st = c.step(np.array([500.0, 100.0]))
    assert st.status is IbvsStatus.UNREACHABLE
    np.testing.assert_allclose(st.command_B, x0)


def test_huge_error_does_not_overflow_the_clip():
    c = DualCameraIbvs(DualCameraIbvsConfig(gain=10.0), ETH_CAMERA, ETH_POSE_NOMINAL)
    c.start_event(np.array([320.0, 240.0]), 0.6)
    for m in ((2e306, 240.0), (1.7e308, -1.7e308), (-1e300, 5e299), (320.0, 1e308)):
        st = c.step(np.array(m))
        assert st.status is IbvsStatus.MOVE
        assert np.all(np.isfinite(st.u_px)) and np.all(np.isfinite(st.command_B))
        assert math.hypot(*st.u_px) == pytest.approx(640.0, rel=1e-12)
    # the direction is kept: EIH +u maps to ETH -v (R_z(-90 deg))
    c.start_event(np.array([320.0, 240.0]), 0.6)
    st = c.step(np.array([2e306, 240.0]))
    assert st.u_px[1] == pytest.approx(-640.0) and abs(st.u_px[0]) < 1e-9


_ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
_MEASUREMENTS = st.one_of(
    st.none(),
    st.tuples(_ANY_FLOAT, _ANY_FLOAT).map(np.array),
    st.lists(_ANY_FLOAT, min_size=0, max_size=4).map(np.array),
    st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4)).map(np.array),
)


@settings(max_examples=300, deadline=None)
@given(ms=st.lists(_MEASUREMENTS, min_size=1, max_size=6), gain=st.floats(1e-3, 10.0),
       reach=st.sampled_from(["none", "scara", "never"]))
def test_any_eih_measurement_gives_a_finite_command_and_an_explicit_status(ms, gain, reach):
    g = ScaraGeometry()
    reachable = {"none": None, "scara": lambda x: is_reachable(g, x), "never": lambda x: False}[reach]
    c = DualCameraIbvs(DualCameraIbvsConfig(gain=gain), ETH_CAMERA, ETH_POSE_NOMINAL, reachable=reachable)
    x0 = c.start_event(np.array([380.0, 320.0]), 0.6)
    assert np.all(np.isfinite(x0))
    for k, m in enumerate(ms, start=1):
        st_ = c.step(m)
        assert isinstance(st_.status, IbvsStatus) and st_.k == k
        assert st_.command_B.shape == (3,) and np.all(np.isfinite(st_.command_B))
        assert np.all(np.isfinite(st_.u_px)) and np.hypot(*st_.u_px) <= 640.0 * (1 + 1e-12)
        assert st_.error_px is None or np.all(np.isfinite(st_.error_px))
        if st_.status is not IbvsStatus.MOVE:
            np.testing.assert_array_equal(st_.command_B, c.command_B)
        assert np.all(np.isfinite(c.dislocation_px)) and np.all(np.isfinite(c.desired_eth_px))


def test_bad_inputs():
    with pytest.raises(InvalidGainError, match="gain"):
        DualCameraIbvsConfig(gain=-0.1)
    with pytest.raises(InvalidMeasurementError, match="depth_m"):
        _ctrl().start_event(np.array([1.0, 2.0]), -1.0)
    with pytest.raises(InvalidMeasurementError, match="m_F_px"):
        _ctrl().start_event(np.array([np.nan, 2.0]), 0.6)
    with pytest.raises(InvalidParameterError):
        _ctrl().step(np.array([1.0, 2.0]))


@pytest.mark.parametrize("ref", [(np.nan, 240.0), (320.0, np.inf), (-1.0, 240.0), (320.0, 2e5), (1e308, 0.0)])
def test_reference_px_is_validated_with_field_and_range(ref):
    with pytest.raises(InvalidParameterError, match=r"reference_px\[\d\].*\[0, 100000\]"):
        DualCameraIbvsConfig(reference_px=ref)


@pytest.mark.parametrize("ref", [(320.0,), (1.0, 2.0, 3.0), "ab", 5.0])
def test_reference_px_must_be_a_pixel_pair(ref):
    with pytest.raises(InvalidParameterError, match="reference_px"):
        DualCameraIbvsConfig(reference_px=ref)


def test_reference_px_defines_the_error():
    c = DualCameraIbvs(DualCameraIbvsConfig(reference_px=(300.0, 200.0)), ETH_CAMERA, ETH_POSE_NOMINAL)
    c.start_event(np.array([320.0, 240.0]), 0.6)
    st_ = c.step(np.array([310.0, 215.0]))
    np.testing.assert_allclose(st_.error_px, [10.0, 15.0])
    assert st_.status is IbvsStatus.CONVERGED


def test_compensation_sum_and_reset():
    comp = CumulativeErrorCompensation()
    comp.record_event(np.array([3.0, -2.0]))
    comp.record_event(np.array([1.0, 1.0]))
    np.testing.assert_allclose(comp.apply(np.array([100.0, 100.0])), [104.0, 99.0])
    comp.reset()
    np.testing.assert_allclose(comp.total_px, 0.0)
    off = CumulativeErrorCompensation(enabled=False)
    off.record_event(np.array([3.0, -2.0]))
    np.testing.assert_allclose(off.total_px, 0.0)


def test_target_selection_lowest_v_in_reachable_region_and_vehicle_request():
    region = ReachableImageRegion(ETH_CAMERA, ETH_POSE_NOMINAL, ScaraGeometry())
    a = EthDetection(380.0, 330.0, 0.6, 40, 0.9, True, 0)
    b = EthDetection(360.0, 300.0, 0.6, 40, 0.9, True, 1)
    unripe = EthDetection(370.0, 200.0, 0.6, 40, 0.95, False, 2)
    weak = EthDetection(370.0, 250.0, 0.6, 40, 0.79, True, 3)
    sel = select_target([a, b, unripe, weak], region)
    assert sel.status is SelectionStatus.TARGET_SELECTED and sel.target is b
    far_left = EthDetection(1.0, 330.0, 0.6, 40, 0.9, True, 4)  # x_B ~ -0.69 m: beyond the arm
    assert not region.contains(far_left)
    sel = select_target([far_left, a], region)
    assert sel.status is SelectionStatus.TARGET_SELECTED and sel.target is a
    sel = select_target([far_left], region)
    assert sel.status is SelectionStatus.MOVE_VEHICLE
    assert sel.direction is VehicleDirection.NEGATIVE_X and sel.vehicle_offset_m[0] < 0
    shifted = region.base_point(far_left) - np.array([sel.vehicle_offset_m[0], 0.0, 0.0])
    assert region._reachable_at(shifted)
    assert select_target([unripe], region).status is SelectionStatus.NO_TARGET


def test_damping_classes():
    e = lambda v: [np.array([x, 0.0]) for x in v]  # noqa: E731
    assert classify_damping(e([200, -120, 70, -40, 15]), True).value == "under"
    assert classify_damping(e([200, 15]), True).value == "critical"
    assert classify_damping(e([200, 120, 70, 40, 15]), True).value == "over"
    assert classify_damping(e([100, -150, 220]), False).value == "unstable"


def test_event_converges_in_stable_interval_and_fails_outside():
    setup = WangSetup()
    r = run_event(setup.placement(0.2), clean_scene(STUDY_TARGET_B), np.random.default_rng(0))
    assert r.converged and r.success and r.iterations <= 4
    e = r.errors_px
    assert np.all(np.abs(e[-1]) <= 20.0)
    r = run_event(setup.placement(0.6, max_iterations=15), clean_scene(STUDY_TARGET_B), np.random.default_rng(0))
    assert not r.converged
    assert np.linalg.norm(r.errors_px[-1]) > np.linalg.norm(r.errors_px[0])


def test_compensation_reduces_iterations_on_biased_robot():
    setup = WangSetup()
    totals = {}
    for enabled in (True, False):
        placement = setup.placement(compensation=enabled)
        its = []
        for tau in range(4):
            its.append(run_event(placement, clean_scene(STUDY_TARGET_B), np.random.default_rng([1, tau])).iterations)
        totals[enabled] = its
    assert sum(totals[True][1:]) < sum(totals[False][1:])
    assert totals[True][0] == totals[False][0]


def test_stem_between_jaws_is_a_foreign_object_failure():
    setup = WangSetup()
    c = STUDY_TARGET_B
    t = make_tomato(0, c, 0.03, True, 0.93, np.array([0.0, 0.5, 1.0]), 0.03)
    scene = PlantScene([t], [], Stem(float(c[0] + 0.039), float(c[1]), 0.006))  # 3 mm from the fruit's side
    r = run_event(setup.placement(), scene, np.random.default_rng(0))
    assert r.cause is FailureCause.FOREIGN_OBJECT and r.reason == "stem_gripped"
    far = PlantScene([t], [], Stem(float(c[0] + 0.15), float(c[1] + 0.05), 0.006))
    r = run_event(setup.placement(), far, np.random.default_rng(0))
    assert r.success


def test_pedicel_crossing_the_fruit_drops_confidence():
    setup = WangSetup()
    c = STUDY_TARGET_B
    benign = make_tomato(0, c, 0.03, True, 0.93, np.array([0.0, 0.5, 1.0]), 0.03)
    # pedicel hanging down in front of the fruit, right across its centre
    bad = make_tomato(0, c, 0.03, True, 0.93, np.array([0.0, -1.0, -0.9]), 0.05)
    confs = []
    for t in (benign, bad):
        placement = setup.placement()
        world = placement.world(PlantScene([t], [], Stem(0.3, 0.6, 0.006)))
        state = placement.robot.state(world, 0.0)
        cmd = ScaraCommand(CommandKind.SETPOINT, np.array([int(Status.OK)]), setpoint_m=c - np.array([0.0, 0.07, 0.0]))
        world.apply(placement.robot.command(cmd, state, 1.0))
        rng = np.random.default_rng(0)
        frame = EihCamera().capture(world, 0.0, rng)
        (det,) = [d for d in EihTomatoDetector().detect(frame, rng) if d.fruit_id == 0]
        confs.append(det.confidence)
    assert confs[0] > 0.8 > confs[1]
    assert math.isfinite(confs[1])
