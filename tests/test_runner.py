"""The Runner owns time and runs any stages: swap the law, the camera and the world without touching it; timing
multiples are checked with typed errors naming the field; latency delays frames by exactly the latency; a triggered
camera captures only when the controller asks."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from harvest_servo.analysis.depth_from_size import CITRUS
from harvest_servo.analysis.rotation_error import rotation_error
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import InvalidParameterError
from harvest_servo.estimation.citrus_estimator import CitrusEstimator
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.twist import Twist
from harvest_servo.perception.ideal_projector import IdealProjector
from harvest_servo.robots.free_flyer import FreeFlyer
from harvest_servo.runner import Runner, Timing
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.safety.stage import SafetyStage
from harvest_servo.stages.records import Command, CommandKind, Detection, Frame, JointCommand, RobotState
from harvest_servo.worlds.citrus_cameras import FruitLocaliser, HandCamera
from harvest_servo.worlds.citrus_world import CitrusScene, CitrusWorld, FreeFlyingCamera
from harvest_servo.worlds.fruit_motion import PendulumSway

# --- toy stages: a world of points, an offset "camera", a proportional law ----------------------------------


class PointWorld:
    """B points moving with the commanded velocity (m/s) towards a fixed target (m)."""

    def __init__(self, x0: np.ndarray, target: np.ndarray) -> None:
        self.x0, self.target = np.asarray(x0, float), np.asarray(target, float)
        self.batch = self.x0.shape[0]
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        self.x, self.v, self._t, self.steps = self.x0.copy(), np.zeros_like(self.x0), 0.0, 0

    def apply(self, command: JointCommand) -> None:
        self.v = np.asarray(command.velocity, float).reshape(self.batch, 3)

    def step(self, dt: float) -> None:
        self.x = self.x + self.v * dt
        self.steps += 1
        self._t = self.steps * dt

    @property
    def time_s(self) -> float:
        return self._t

    def truth(self) -> SimpleNamespace:
        return SimpleNamespace(x=self.x, target=self.target)


class PointRobot:
    def state(self, world: PointWorld, t: float) -> RobotState:
        return RobotState(SE3.from_translation(world.x), time_s=t)

    def command(self, command: Command, state: RobotState, dt: float) -> JointCommand:
        if command.twist is None:
            return JointCommand(velocity=np.zeros((state.camera_pose.t.shape[0], 3)))
        return JointCommand(velocity=np.asarray(command.twist.v))


class OffsetCamera:
    """Sees the target's offset from each point (m), recording when it captured."""

    def __init__(self, name: str = "offset", period_s: float | None = 2e-3, latency_s: float = 0.0) -> None:
        self.name, self.period_s, self.latency_s = name, period_s, latency_s
        self.captures: list[float] = []

    def capture(self, world: PointWorld, t: float, rng: np.random.Generator) -> Frame:
        self.captures.append(t)
        det = Detection(world.target - world.x, 1.0, True, extra={"k": world.steps})
        return Frame(self.name, t, None, (det,), arrival_s=t + self.latency_s)


class PassThrough:
    def detect(self, frame: Frame, rng: np.random.Generator) -> tuple[Detection, ...]:
        return frame.projections


class HoldEstimator:
    """Newest offset per camera; logs (controller time, frame stamp, camera) of every frame that arrived."""

    def __init__(self, camera: str = "offset") -> None:
        self.camera = camera
        self.reset()

    def reset(self) -> None:
        self.offset: np.ndarray | None = None
        self.stamp = np.nan
        self.arrivals: list[tuple[float, float, str]] = []

    def update(self, detections: dict, robot: RobotState, t: float) -> SimpleNamespace:
        for name, (frame, dets) in detections.items():
            self.arrivals.append((t, frame.stamp_s, name))
            if name == self.camera:
                self.offset, self.stamp = dets[0].centroid_px, frame.stamp_s
        return SimpleNamespace(offset=self.offset, stamp_s=self.stamp)


class ProportionalLaw:
    """``v = k * offset`` (a law that is not Mehta's); asks a triggered camera for a frame at given ticks."""

    def __init__(self, k: float = 5.0, trigger: dict[int, tuple[str, ...]] | None = None, stop_after: int = 0):
        self.k, self.trigger, self.stop_after = k, trigger or {}, stop_after
        self.reset()

    def reset(self) -> None:
        self.ticks, self.done = 0, False

    def step(self, estimate: SimpleNamespace, robot: RobotState, t: float, dt: float) -> Command:
        B = robot.camera_pose.t.shape[0]
        v = np.zeros((B, 3)) if estimate.offset is None else self.k * np.asarray(estimate.offset)
        cap = self.trigger.get(self.ticks, ())
        self.ticks += 1
        self.done = bool(self.stop_after) and self.ticks >= self.stop_after
        return Command(CommandKind.TWIST, np.zeros(B, int), twist=Twist(v, np.zeros((B, 3)), "point"), capture=cap)


def toy_runner(cameras: list, timing: Timing, law: ProportionalLaw | None = None,
               estimator: HoldEstimator | None = None, limits: TwistLimits | None = None) -> Runner:
    world = PointWorld(np.array([[0.0, 0.0, 0.0], [1.0, -1.0, 0.5]]), np.array([0.3, 0.2, 0.1]))
    return Runner(world, PointRobot(), cameras, PassThrough(), estimator or HoldEstimator(), law or ProportionalLaw(),
                  SafetyStage(limits or TwistLimits(v_max=5.0, w_max=1.0)), timing)


# --- stage swaps ------------------------------------------------------------------------------------------


def test_other_world_camera_and_law_run_on_the_same_runner():
    r = toy_runner([OffsetCamera()], Timing(dt=1e-3, controller_period=2e-3, duration_s=2.0))
    s = r.run(np.random.default_rng(0))
    assert s.ticks == 1001 and not s.stopped_early
    np.testing.assert_allclose(r.world.x, np.repeat(r.world.target[None], 2, 0), atol=1e-3)  # e^-10 of the start


def test_other_law_and_camera_on_the_citrus_world():
    """The citrus world with a 640x480 hand camera at 50 Hz and a plain proportional pointing law (not (12))."""
    cam = PinholeCamera(500.0, 500.0, 320.0, 240.0, 640, 480)
    fruit = np.array([[0.5, 0.4, 2.5]])
    scene = CitrusScene(fruit, fruit, PendulumSway(0.0), CITRUS)
    R0 = SE3.exp(np.array([0, 0, 0, 0.0, 0.4, 0.0])).R

    class PointingLaw:
        def reset(self) -> None:
            pass

        def step(self, estimate, robot, t, dt) -> Command:  # w = -k e_w (9)
            e_w = rotation_error(estimate.position_m).e_w
            return Command(CommandKind.TWIST, np.zeros(1, int), twist=Twist(np.zeros((1, 3)), -2.0 * e_w, "cih"),
                           errors={"e_w": e_w})

    world = CitrusWorld(FreeFlyingCamera(SE3(R0[None], np.zeros((1, 3)))), scene)
    runner = Runner(world, FreeFlyer(1), [HandCamera(cam, 0.02, 0.0, 0.0), FruitLocaliser(0.02)], IdealProjector(),
                    CitrusEstimator(cam, CITRUS, 1, bias_b=np.zeros(3)), PointingLaw(), SafetyStage(),
                    Timing(dt=1e-3, controller_period=2e-3, duration_s=3.0))
    theta0 = float(rotation_error(world.truth().fruit_in_camera).theta[0])
    runner.run(np.random.default_rng(0))
    theta = float(rotation_error(world.truth().fruit_in_camera).theta[0])
    assert theta0 > 0.2 and theta < 1e-3


# --- timing -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("kw", "field"), [({"dt": 1e-3, "controller_period": 1.5e-3}, "controller_period"),
                                           ({"dt": 0.0}, "dt"), ({"dt": float("nan")}, "dt"),
                                           ({"duration_s": -1.0}, "duration_s"),
                                           ({"controller_period": 0.0}, "controller_period")])
def test_timing_is_checked_with_typed_errors_naming_the_field(kw, field):
    with pytest.raises(InvalidParameterError, match=field) as err:
        Timing(**kw)
    assert isinstance(err.value, ValueError)


@pytest.mark.parametrize(("camera", "field"), [(OffsetCamera("cam", period_s=3e-3), "cam.period_s"),
                                               (OffsetCamera("cam", period_s=0.0), "cam.period_s"),
                                               (OffsetCamera("cam", latency_s=1.5e-3), "cam.latency_s"),
                                               (OffsetCamera("cam", latency_s=-1e-3), "cam.latency_s")])
def test_camera_timing_is_checked_with_typed_errors_naming_the_field(camera, field):
    with pytest.raises(InvalidParameterError, match=field.replace(".", r"\.")):
        toy_runner([camera], Timing(dt=1e-3, controller_period=2e-3, duration_s=0.1))


def test_camera_names_and_perception_are_checked():
    with pytest.raises(InvalidParameterError, match="unique"):
        toy_runner([OffsetCamera("a"), OffsetCamera("a")], Timing(dt=1e-3, controller_period=2e-3))
    with pytest.raises(InvalidParameterError, match="perception"):
        Runner(PointWorld(np.zeros((1, 3)), np.zeros(3)), PointRobot(), [OffsetCamera("a")], {"b": PassThrough()},
               HoldEstimator(), ProportionalLaw(), SafetyStage(), Timing())


def test_ticks_end_at_the_last_multiple_of_the_controller_period_not_after_the_duration():
    r = toy_runner([OffsetCamera()], Timing(dt=1e-3, controller_period=2e-3, duration_s=0.0105))
    s = r.run(np.random.default_rng(0))
    assert s.ticks == 6 and s.time_s == pytest.approx(0.010)
    assert r.world.steps == 10  # the world is stepped up to the last tick, not past it


def test_latency_delays_frames_by_exactly_the_latency():
    dt = 1e-3
    cams = [OffsetCamera("slow", period_s=4e-3, latency_s=6e-3), OffsetCamera("now", period_s=2e-3, latency_s=0.0)]
    est = HoldEstimator("now")
    r = toy_runner(cams, Timing(dt=dt, controller_period=2e-3, duration_s=0.1), estimator=est)
    r.run(np.random.default_rng(0))
    slow = [(t, stamp) for t, stamp, name in est.arrivals if name == "slow"]
    now = [(t, stamp) for t, stamp, name in est.arrivals if name == "now"]
    assert len(slow) == len([c for c in cams[0].captures if c + 6e-3 <= 0.1 + 1e-12])
    assert all(round((t - stamp) / dt) == 6 for t, stamp in slow)
    assert all(t == stamp for t, stamp in now)
    assert [stamp for _, stamp in slow] == cams[0].captures[: len(slow)]


def test_latency_between_ticks_arrives_at_the_first_tick_after_it():
    est = HoldEstimator("cam")
    r = toy_runner([OffsetCamera("cam", period_s=4e-3, latency_s=3e-3)], Timing(1e-3, 2e-3, 0.05), estimator=est)
    r.run(np.random.default_rng(0))
    assert all(round((t - stamp) / 1e-3) == 4 for t, stamp, _ in est.arrivals)  # 3 ms latency, 2 ms ticks


def test_triggered_camera_captures_only_when_asked():
    trig = OffsetCamera("trig", period_s=None)
    law = ProportionalLaw(trigger={2: ("trig",), 5: ("trig",), 6: ("trig",)})
    est = HoldEstimator("offset")
    r = toy_runner([OffsetCamera(), trig], Timing(1e-3, 2e-3, 0.05), law=law, estimator=est)
    r.run(np.random.default_rng(0))
    ticks = [round(t / 2e-3) for t in trig.captures]
    assert ticks == [3, 6, 7]  # the tick after each request
    assert [round(t / 2e-3) for t, _, name in est.arrivals if name == "trig"] == [3, 6, 7]


def test_controller_done_stops_early():
    r = toy_runner([OffsetCamera()], Timing(1e-3, 2e-3, 1.0), law=ProportionalLaw(stop_after=7))
    s = r.run(np.random.default_rng(0))
    assert s.stopped_early and s.ticks == 7


def test_safety_stage_on_the_toy_world_limits_the_speed():
    r = toy_runner([OffsetCamera()], Timing(1e-3, 2e-3, 0.05), law=ProportionalLaw(k=1e6),
                   limits=TwistLimits(v_max=0.1, w_max=1.0))
    x0 = r.world.x0.copy()
    s = r.run(np.random.default_rng(0))
    travelled = np.linalg.norm(r.world.x - x0, axis=-1)
    assert np.all(travelled <= 0.1 * s.time_s + 1e-12)
