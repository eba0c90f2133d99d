"""Fault models (issue 10): each changes what the stage it wraps sees as specified (rates within binomial tolerance
on a fixed seed, burst lengths, latencies, frozen stamps, dead band, saturation, noise std, calibration offset,
gust), the same seed gives identical results, and a fault does not change the other stages' draws."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import InvalidParameterError
from harvest_servo.faults import (
    ActuatorDeadband,
    ActuatorSaturation,
    CalibrationOffset,
    CameraLatency,
    DepthError,
    DetectionDropout,
    DropoutBursts,
    EncoderNoise,
    FaultNotApplicableError,
    FrozenFrames,
    FruitLeavesView,
    Gust,
    PixelOutliers,
    Stages,
    WrongTarget,
    apply_faults,
    fault_generators,
    with_faults,
)
from harvest_servo.faults.camera import ArrivalOrder
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3, log_so3
from harvest_servo.stages.records import Detection, Frame, JointCommand, RobotState
from harvest_servo.worlds.citrus_cameras import FixedCamera, FruitLocaliser
from harvest_servo.worlds.fruit_motion import GustSway, PendulumSway

B = 4000  # trials of a batched frame: rates are measured over B x frames draws
CAM = PinholeCamera(400.0, 400.0, 160.0, 120.0, 320, 240)


class Passthrough:
    """A perception stage returning the frame's projections (what the ideal projector does inside the image)."""

    def detect(self, frame, rng):
        return frame.projections


def batched_frame(stamp_s: float, b: int = B, name: str = "cih") -> Frame:
    det = Detection(np.tile([100.0, 80.0], (b, 1)), np.full(b, 900.0), np.ones(b, bool), depth_m=np.full(b, 0.5))
    return Frame(name, stamp_s, CAM, (det,), arrival_s=stamp_s)


def single_frame(stamp_s: float, name: str = "cih") -> Frame:
    return Frame(name, stamp_s, CAM, (Detection(np.array([100.0, 80.0]), 900.0, True, depth_m=0.5),),
                 arrival_s=stamp_s)


class StubCamera:
    def __init__(self, name: str = "cih", period_s: float | None = 1e-3, latency_s: float = 0.0) -> None:
        self.name, self.period_s, self.latency_s = name, period_s, latency_s
        self.captures = 0

    def capture(self, world, t, rng):
        self.captures += 1
        rng.random()  # the run's own draw (pixel noise): faults must not change it
        return dataclasses.replace(single_frame(t, self.name), arrival_s=t + self.latency_s)


def perception_stages(cam: str = "cih") -> Stages:
    return Stages(None, None, (StubCamera(cam),), {cam: Passthrough()}, None)


def wrapped(fault, seed: int = 0, cam: str = "cih"):
    return apply_faults(perception_stages(cam), [fault], seed).perception[cam]


def binomial_ok(k: float, n: int, p: float, z: float = 4.5) -> bool:
    return abs(k - n * p) <= z * np.sqrt(n * p * (1 - p)) + 1e-9


# --- detections ----------------------------------------------------------------------------------------------------
def test_dropout_rate_is_binomial_and_missing_detections_are_invalid_nan():
    p = wrapped(DetectionDropout(0.3))
    run = np.random.default_rng(0)
    lost = 0
    for k in range(20):
        (d,) = p.detect(batched_frame(k * 1e-3), run)
        miss = ~np.asarray(d.valid)
        assert np.all(np.isnan(d.centroid_px[miss])) and np.all(np.isnan(d.area_px2[miss]))
        assert np.all(np.isnan(d.depth_m[miss])) and np.all(np.isfinite(d.centroid_px[~miss]))
        lost += int(miss.sum())
    assert binomial_ok(lost, 20 * B, 0.3)


def test_dropout_keeps_scalars_for_a_single_robot_and_zero_probability_is_identity():
    p = wrapped(DetectionDropout(1.0))
    (d,) = p.detect(single_frame(0.0), np.random.default_rng(0))
    assert d.valid is False and np.isnan(d.area_px2) and d.centroid_px.shape == (2,)
    f = single_frame(0.0)
    assert wrapped(DetectionDropout(0.0)).detect(f, np.random.default_rng(0))[0] is f.projections[0]


def test_bursts_start_at_the_rate_and_last_the_mean_length():
    rate, mean_len, dt, n = 4.0, 10.0, 1e-3, 1500
    p = wrapped(DropoutBursts(rate, mean_len))
    run = np.random.default_rng(0)
    miss = np.array([~np.asarray(p.detect(batched_frame(k * dt), run)[0].valid) for k in range(n)])  # (n, B)
    padded = np.concatenate([np.zeros((1, B), bool), miss, np.zeros((1, B), bool)]).astype(np.int8)
    edges = np.diff(padded, axis=0)
    starts, ends = np.nonzero(edges.T == 1), np.nonzero(edges.T == -1)
    lengths = ends[1] - starts[1]
    n_bursts = lengths.size
    assert lengths.min() >= 1
    # a geometric length of mean 10 has std sqrt(90); truncation at the end of the run shortens a few
    assert abs(lengths.mean() - mean_len) < 4.5 * np.sqrt(mean_len * (mean_len - 1) / n_bursts) + 0.3
    # starts are Poisson at `rate` while no burst is on (the first frame has no gap: no start)
    free_time = ((n - 1) * B - miss[1:].sum() + n_bursts) * dt  # frames where a start could happen
    expected = rate * free_time
    assert abs(n_bursts - expected) < 4.5 * np.sqrt(expected)


def test_pixel_outliers_move_valid_detections_by_the_magnitude():
    p = wrapped(PixelOutliers(0.1, 75.0))
    run = np.random.default_rng(0)
    hits = 0
    for k in range(10):
        (d,) = p.detect(batched_frame(k * 1e-3), run)
        moved = np.linalg.norm(d.centroid_px - [100.0, 80.0], axis=-1)
        m = d.extra["pixel_outlier"]
        np.testing.assert_allclose(moved[m], 75.0)
        assert np.all(moved[~m] == 0.0)
        hits += int(m.sum())
    assert binomial_ok(hits, 10 * B, 0.1)


def test_wrong_target_is_another_fruit_at_the_offset_with_unknown_identity():
    p = wrapped(WrongTarget(1.0, 40.0))
    (d,) = p.detect(single_frame(0.0), np.random.default_rng(0))
    assert d.fruit_id == -1 and bool(d.extra["wrong_target"])
    assert np.hypot(*(d.centroid_px - [100.0, 80.0])) == pytest.approx(40.0)
    assert d.area_px2 == 900.0  # the same apparent size
    p = wrapped(WrongTarget(0.25, 40.0))
    run = np.random.default_rng(0)
    hits = sum(int(p.detect(batched_frame(k * 1e-3), run)[0].extra["wrong_target"].sum()) for k in range(10))
    assert binomial_ok(hits, 10 * B, 0.25)


def test_wrong_target_and_outliers_leave_invalid_detections_alone():
    det = Detection(np.array([[1.0, 2.0]]), np.array([5.0]), np.array([False]))
    frame = Frame("cih", 0.0, CAM, (det,))
    for f in (WrongTarget(1.0), PixelOutliers(1.0, 10.0)):
        (d,) = wrapped(f).detect(frame, np.random.default_rng(0))
        np.testing.assert_array_equal(d.centroid_px, [[1.0, 2.0]])


def test_depth_error_scales_depth_and_size_based_depth():
    p = wrapped(DepthError(0.2, 0.05))
    run = np.random.default_rng(0)
    (d,) = p.detect(batched_frame(0.0), run)
    f = d.depth_m / 0.5
    assert abs(f.mean() - 1.2) < 4.5 * 0.05 / np.sqrt(B)
    assert abs(f.std() - 0.05) < 0.05 * 0.1
    # size-based depth ~ 1 / sqrt(area): the factor is the same
    np.testing.assert_allclose(np.sqrt(900.0 / d.area_px2), f)
    (d,) = wrapped(DepthError(-0.9, 10.0)).detect(batched_frame(0.0), run)
    assert np.all(d.depth_m > 0)  # the factor stays >= MIN_DEPTH_FACTOR


def test_fruit_leaves_view_for_the_interval_only():
    p = wrapped(FruitLeavesView(0.5, 0.25))
    run = np.random.default_rng(0)
    seen = {t: bool(p.detect(single_frame(t), run)[0].valid) for t in (0.0, 0.499, 0.5, 0.6, 0.749, 0.75, 1.0)}
    assert seen == {0.0: True, 0.499: True, 0.5: False, 0.6: False, 0.749: False, 0.75: True, 1.0: True}


def test_detection_fault_on_an_unknown_camera_raises_naming_the_cameras():
    with pytest.raises(FaultNotApplicableError, match=r"detection_dropout.camera = 'eih'.*'cih'"):
        apply_faults(perception_stages(), [DetectionDropout(0.1, camera="eih")], 0)


@pytest.mark.parametrize("make", [
    lambda: DetectionDropout(1.5), lambda: DropoutBursts(-1.0, 5.0), lambda: DropoutBursts(1.0, 0.5),
    lambda: PixelOutliers(0.1, 0.0), lambda: WrongTarget(0.1, -3.0), lambda: DepthError(-1.0),
    lambda: DepthError(0.0, float("nan")), lambda: CameraLatency(-0.1), lambda: CameraLatency(0.1, 61.0),
    lambda: FrozenFrames(0.1, 0), lambda: FrozenFrames(0.1, 2.5), lambda: FruitLeavesView(0.0, 0.0),
    lambda: CalibrationOffset((4.0, 0.0, 0.0)), lambda: CalibrationOffset((0.0, 0.0)),
    lambda: ActuatorDeadband(-1.0), lambda: ActuatorSaturation(0.0), lambda: EncoderNoise(2.0),
    lambda: Gust(-1.0, (1.0, 0.0, 0.0)), lambda: Gust(1.0, (1.0, 0.0, float("inf"))),
    lambda: Gust(1.0, (1.0, 0.0, 0.0), damping_ratio=1.0),
])
def test_bad_parameters_raise_typed_errors(make):
    with pytest.raises(InvalidParameterError):
        make()


# --- cameras -------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("restamp", [False, True])
def test_frozen_frames_repeat_the_previous_frame_with_old_or_new_stamp(restamp):
    cam = StubCamera()
    s = apply_faults(Stages(None, None, (cam,), {}, None), [FrozenFrames(0.05, 4, restamp)], 0)
    run = np.random.default_rng(0)
    n = 4000
    frames = [s.cameras[0].capture(None, k * 1e-3, run) for k in range(n)]
    assert cam.captures == n  # the camera is still asked every time
    frozen = [k for k in range(1, n) if frames[k].projections is frames[k - 1].projections]
    assert frozen and s.cameras[0].frozen == len(frozen)
    for k in frozen:
        assert frames[k].stamp_s == (k * 1e-3 if restamp else frames[k - 1].stamp_s)
        assert frames[k].arrival_s == k * 1e-3  # delivered now
    # freezes last exactly 4 captures (one may follow another at once: a run of repeats is a multiple of 4)
    mask = np.concatenate([[0], np.isin(np.arange(n), frozen).astype(int), [0]])
    edges = np.flatnonzero(np.diff(mask))
    runs = edges[1::2] - edges[::2]
    assert np.all(runs % 4 == 0) or runs[-1] == n - edges[-2]  # the last may be cut by the end
    # a freeze starts with probability 0.05 at each capture outside one
    freezes = len(frozen) / 4
    assert binomial_ok(freezes, int(n - 1 - len(frozen) + freezes), 0.05)


def test_latency_delays_frames_by_latency_plus_uniform_jitter():
    cam = StubCamera(latency_s=0.002)
    est = RecordingEstimator()
    s = apply_faults(Stages(None, None, (cam,), {}, est), [CameraLatency(0.1, 0.05)], 0)
    run = np.random.default_rng(0)
    frames = [s.cameras[0].capture(None, k * 1e-3, run) for k in range(3000)]
    delay = np.array([f.arrival_s - f.stamp_s for f in frames]) - 0.002
    assert delay.min() >= 0.1 and delay.max() <= 0.15
    assert abs(delay.mean() - 0.125) < 4.5 * 0.05 / np.sqrt(12 * 3000)
    assert isinstance(s.estimator, ArrivalOrder)


class RecordingEstimator:
    def __init__(self) -> None:
        self.seen: list[tuple[float, float]] = []

    def reset(self) -> None:
        self.seen = []

    def update(self, detections, robot, t):
        if "cih" in detections:
            self.seen.append((t, detections["cih"][0].stamp_s))
        return None


@pytest.mark.parametrize("drop_older", [True, False])
def test_out_of_order_frames_wait_for_their_arrival_and_older_ones_are_dropped(drop_older):
    inner = RecordingEstimator()
    est = ArrivalOrder(inner, "cih", drop_older)
    est.reset()

    def frame(stamp, arrival):
        return dataclasses.replace(single_frame(stamp), arrival_s=arrival)

    # captured at 0, 1, 2 ms; arriving at 5, 3, 3 ms (the 1 ms and 2 ms frames overtake the 0 ms one)
    arrivals = {0: [frame(0.0, 0.005)], 1: [frame(0.001, 0.003)], 2: [frame(0.002, 0.003)]}
    for k in range(8):
        t = k * 1e-3
        dets = {"cih": (arrivals[k][0], ())} if k in arrivals else {}
        est.update(dets, RobotState(SE3.identity()), t)
    got = [(round(t, 6), s) for t, s in inner.seen]
    if drop_older:  # at 3 ms the newest capture (2 ms); at 5 ms the 0 ms frame is older: dropped
        assert got == [(0.003, 0.002)] and est.dropped == 2
    else:  # in arrival order: the last to arrive at 3 ms, then the late one at 5 ms (stamp goes back)
        assert got == [(0.003, 0.002), (0.005, 0.0)] and est.dropped == 1


def test_latency_in_the_citrus_loop_delays_what_the_estimator_sees():
    runner = _citrus_runner(duration_s=0.3)
    r = with_faults(runner, [CameraLatency(0.05, 0.0)], 3)
    r.run(np.random.default_rng(0))
    delivered = r.estimator.delivered
    assert len(delivered) > 200
    ages = np.array([t - s for t, s in delivered])
    np.testing.assert_allclose(ages, 0.05, atol=1e-9)


def test_calibration_offset_moves_the_fixed_cameras_true_pose():
    pose = SE3(exp_so3(np.array([0.1, -0.2, 0.3])), np.array([0.5, 0.2, 0.1]))
    cam = FixedCamera(CAM, pose)
    off = CalibrationOffset((0.01, 0.02, -0.03), (0.01, 0.0, -0.02))
    s = apply_faults(Stages(None, None, (cam,), {}, None), [off], 0)
    true = s.cameras[0].pose
    np.testing.assert_allclose(log_so3(true.R @ pose.R.T), [0.01, 0.02, -0.03], atol=1e-12)
    np.testing.assert_allclose(true.t - pose.t, [0.01, 0.0, -0.02], atol=1e-15)
    assert cam.pose is pose  # the robot's belief is untouched


def test_calibration_offset_on_a_localiser_reports_through_the_believed_pose():
    believed = SE3(exp_so3(np.array([0.0, 0.3, 0.0])), np.array([0.0, -1.0, 0.5]))
    off = CalibrationOffset((0.0, 0.0, 0.02), (0.0, 0.0, 0.03), believed_pose=believed)
    s = apply_faults(Stages(None, None, (FruitLocaliser(),), {}, None), [off], 0)

    class W:
        def truth(self):
            return type("T", (), {"fruit_b": np.array([[0.5, 0.4, 2.5]])})()

    m_hat = s.cameras[0].capture(W(), 0.0, np.random.default_rng(0)).projections[0].extra["position_b"]
    true = off.true_pose(believed)
    x_cam = true.apply_inverse(np.array([0.5, 0.4, 2.5]))  # what the camera measures, from its true pose
    np.testing.assert_allclose(m_hat[0], believed.apply(x_cam), atol=1e-12)
    assert np.linalg.norm(m_hat[0] - [0.5, 0.4, 2.5]) > 0.03


# --- robot ---------------------------------------------------------------------------------------------------------
class StubWorld:
    def __init__(self) -> None:
        self.applied: list[JointCommand] = []
        self.batch = 1

    def apply(self, command):
        self.applied.append(command)

    def set_time(self, t):
        self.t = t


def actuated(fault):
    w = StubWorld()
    return w, apply_faults(Stages(w, None, (), {}, None), [fault], 0).world


def test_deadband_zeroes_small_velocities_and_holds_small_moves():
    w, fw = actuated(ActuatorDeadband(0.05))
    assert fw.set_time is not None  # optional hooks still reach the world
    fw.apply(JointCommand(velocity=np.array([0.01, -0.04, 0.05, -0.2, 0.0, 1.0])))
    np.testing.assert_array_equal(w.applied[-1].velocity, [0.0, 0.0, 0.05, -0.2, 0.0, 1.0])
    fw.apply(JointCommand(position=np.array([1.0, 2.0])))
    fw.apply(JointCommand(position=np.array([1.03, 2.2])))
    np.testing.assert_array_equal(w.applied[-1].position, [1.0, 2.2])


def test_saturation_bounds_every_joint_velocity():
    w, fw = actuated(ActuatorSaturation(0.3))
    v = np.random.default_rng(1).normal(0.0, 1.0, (50, 6))
    fw.apply(JointCommand(velocity=v))
    out = w.applied[-1].velocity
    assert np.all(np.abs(out) <= 0.3) and np.all(out[np.abs(v) <= 0.3] == v[np.abs(v) <= 0.3])
    assert np.all(np.abs(out[np.abs(v) > 0.3]) == 0.3)


class PoseRobot:
    def state(self, world, t):
        return RobotState(SE3(np.repeat(np.eye(3)[None], B, 0), np.zeros((B, 3))), time_s=t)

    def command(self, command, state, dt):
        return JointCommand(velocity=np.zeros((B, 6)))


class JointRobot:
    def state(self, world, t):
        return RobotState(SE3.identity(), q=np.array(world.body.q, float), time_s=t)

    def command(self, command, state, dt):
        return JointCommand(velocity=np.zeros(3))


def test_encoder_noise_on_the_camera_pose_has_the_given_std():
    s = apply_faults(Stages(None, PoseRobot(), (), {}, None), [EncoderNoise(0.01, 0.002)], 0)
    st = s.robot.state(None, 0.0)
    w = log_so3(st.camera_pose.R)
    assert abs(w.std() - 0.01) < 0.01 * 0.05 and abs(st.camera_pose.t.std() - 0.002) < 0.002 * 0.05


def test_encoder_noise_on_joints_reads_noisy_encoders_through_the_robot():
    body = type("Body", (), {"q": np.zeros(3)})()
    world = type("World", (), {"body": body})()
    s = apply_faults(Stages(None, JointRobot(), (), {}, None), [EncoderNoise(0.005)], 0)
    q = np.array([s.robot.state(world, 0.0).q for _ in range(3000)])
    assert abs(q.std() - 0.005) < 0.005 * 0.05 and np.all(body.q == 0.0)  # the true encoders are untouched


# --- world ---------------------------------------------------------------------------------------------------------
def test_gust_sway_is_zero_before_and_an_impulse_after():
    base = PendulumSway(0.4)
    g = GustSway(base, 1.0, np.array([2.0, 0.0, 0.0]), omega=5.0, zeta=0.1)
    np.testing.assert_array_equal(g.offset(0.7), base.offset(0.7))
    np.testing.assert_allclose(g.gust_velocity(1.0 + 1e-12), [2.0, 0.0, 0.0], atol=1e-9)
    h = 1e-6
    for t in (1.2, 1.5, 2.3):
        np.testing.assert_allclose((g.offset(t + h) - g.offset(t - h)) / (2 * h), g.velocity(t), atol=1e-5)
    peak = np.max(np.abs(g.gust_offset(np.linspace(1.0, 3.0, 4001))[:, 0]))
    assert 0.25 < peak < 2.0 / 5.0  # a swing of ~0.3 m: far out of the 10 mm depth ball


def test_gust_in_the_citrus_world_moves_the_fruit_after_its_time():
    runner = _citrus_runner(duration_s=0.1)
    s = apply_faults(Stages(runner.world, runner.robot, tuple(runner.cameras), runner.perception, runner.estimator),
                     [Gust(0.05, (1.0, 0.0, 0.0))], 0)
    before, after = runner.world.scene.fruit_position(0.2), s.world.scene.fruit_position(0.2)
    np.testing.assert_array_equal(runner.world.scene.fruit_position(0.04), s.world.scene.fruit_position(0.04))
    assert 0.05 < np.linalg.norm(after - before) < 0.2
    with pytest.raises(FaultNotApplicableError, match="gust"):
        apply_faults(Stages(StubWorld(), None, (), {}, None), [Gust(0.05, (1.0, 0.0, 0.0))], 0)


# --- seeds, composition --------------------------------------------------------------------------------------------
def _outputs(faults, seed):
    p = apply_faults(perception_stages(), faults, seed).perception["cih"]
    run = np.random.default_rng(0)
    return np.array([p.detect(batched_frame(k * 1e-3, 64), run)[0].centroid_px for k in range(50)])


def test_same_seed_identical_other_seed_different():
    faults = [DetectionDropout(0.2), PixelOutliers(0.3, 20.0)]
    np.testing.assert_array_equal(_outputs(faults, 7), _outputs(faults, 7))
    assert not np.array_equal(_outputs(faults, 7), _outputs(faults, 8), equal_nan=True)
    a, b = fault_generators(7, 2)
    assert a.random() != b.random()


def test_a_later_fault_does_not_change_an_earlier_faults_draws():
    a = _outputs([DetectionDropout(0.2)], 7)
    b = _outputs([DetectionDropout(0.2), FrozenFrames(0.5, 3)], 7)  # acts on the camera, not these detections
    np.testing.assert_array_equal(a, b)


def _citrus_runner(duration_s: float):
    """The mehta2016 preset's citrus runner (free flyer), recording the trace."""
    from harvest_servo.config.load import load_config
    from harvest_servo.config.presets import (
        to_camera,
        to_citrus_scene,
        to_citrus_timing,
        to_pose,
        to_robust_gains,
        to_switching,
    )
    from harvest_servo.scenarios.citrus import citrus_runner
    from harvest_servo.worlds.citrus_recorder import CitrusTraceRecorder

    cfg = load_config("mehta2016", [f"duration_s={duration_s}"])
    cam = to_camera(cfg, "hand")
    P = to_pose(cfg, "hand")
    timing = to_citrus_timing(cfg)
    tm = timing.runner_timing()
    return citrus_runner(to_citrus_scene(cfg), cam, to_robust_gains(cfg), to_switching(cfg), timing,
                         camera_pose0=SE3(P.R[None], P.t[None]),
                         recorder=CitrusTraceRecorder(cam, 1, tm.steps // tm.steps_per_tick + 1))


def test_no_op_faults_leave_the_closed_loop_bit_identical():
    base = _citrus_runner(0.3).run(np.random.default_rng(5)).record
    r = with_faults(_citrus_runner(0.3), [DetectionDropout(0.0), ActuatorDeadband(0.0), PixelOutliers(0.0, 1.0),
                                          CameraLatency(0.0)], 5)
    faulty = r.run(np.random.default_rng(5)).record
    np.testing.assert_array_equal(base.v_c, faulty.v_c)
    np.testing.assert_array_equal(base.cam_t, faulty.cam_t)
    assert with_faults(base_runner := _citrus_runner(0.1), [], 5) is base_runner
