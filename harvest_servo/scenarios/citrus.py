"""The citrus system of Mehta 2016 assembled from stages on the kinematic world (batched over trials):

``HandCamera`` + fixed-camera source -> ``IdealProjector`` -> ``CitrusEstimator`` -> ``RotateThenTranslate``
(robust rotation (12), then robust translation (20)+(23)) -> ``SafetyStage`` -> ``FreeFlyer`` (or an arm) ->
``CitrusWorld``, all on one ``Runner``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.gains import GainTable, RobustGains
from harvest_servo.control.rotate_then_translate import RotateThenTranslate, SwitchingConfig
from harvest_servo.errors import require_range
from harvest_servo.estimation.citrus_estimator import CitrusEstimator
from harvest_servo.geometry.se3 import SE3
from harvest_servo.perception.ideal_projector import IdealProjector
from harvest_servo.robots.free_flyer import FreeFlyer
from harvest_servo.runner import Runner, RunSummary, Timing
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.safety.stage import SafetyStage
from harvest_servo.stages.recorder import Recorder
from harvest_servo.stages.robot import Robot
from harvest_servo.worlds.citrus_cameras import FixedCamera, FruitLocaliser, HandCamera
from harvest_servo.worlds.citrus_recorder import CitrusTraceRecorder, Trace
from harvest_servo.worlds.citrus_world import CameraBody, CitrusScene, CitrusWorld, FreeFlyingCamera


@dataclass(frozen=True)
class CitrusTiming:
    """Physics step, controller period, hand-camera period and latency, duration (s). Defaults: 1 kHz camera and
    controller, 1/3 ms physics step, 8 s."""

    dt: float = 1.0 / 3000.0
    controller_period: float = 1e-3
    camera_period: float = 1e-3
    latency_s: float = 0.0
    duration_s: float = 8.0

    def __post_init__(self) -> None:
        require_range("latency_s", self.latency_s, 0.0, 10.0)

    @staticmethod
    def at_camera_rate(camera_hz: float, duration_s: float = 8.0, dt: float = 1.0 / 3000.0,
                       latency_s: float = 0.0) -> CitrusTiming:
        """Controller running at the camera rate (one command per image)."""
        return CitrusTiming(dt, 1.0 / camera_hz, 1.0 / camera_hz, latency_s, duration_s)

    def runner_timing(self) -> Timing:
        return Timing(self.dt, self.controller_period, self.duration_s)


def citrus_runner(scene: CitrusScene, cam: PinholeCamera, gains: RobustGains | GainTable, switching: SwitchingConfig,
                  timing: CitrusTiming, *, body: CameraBody | None = None, camera_pose0: SE3 | None = None,
                  robot: Robot | None = None, limits: TwistLimits | None = None,
                  fixed_camera: tuple[PinholeCamera, SE3] | None = None, recorder: Recorder | None = None,
                  depth_range_m: tuple[float, float] = (0.02, 10.0)) -> Runner:
    """A runner of the citrus system. Give ``body`` (an arm world's camera body) or ``camera_pose0`` (free flyer).

    ``fixed_camera=None`` uses the seed's fixed-camera estimate (the true fruit plus the constant bias
    ``scene.estimate_b0 - scene.fruit_b0``); otherwise the fixed camera observes the fruit and (4)-(6) localise it.
    """
    B = scene.batch
    if body is None:
        assert camera_pose0 is not None, "give body or camera_pose0"
        body = FreeFlyingCamera(camera_pose0)
    world = CitrusWorld(body, scene)
    hand = HandCamera(cam, timing.camera_period, timing.latency_s, scene.pixel_noise_px, scene.xi)
    if fixed_camera is None:
        fixed = FruitLocaliser(timing.controller_period)
        estimator = CitrusEstimator(cam, scene.fruit, B, bias_b=scene.estimate_b0 - scene.fruit_b0,
                                    depth_range_m=depth_range_m)
    else:
        fixed = FixedCamera(fixed_camera[0], fixed_camera[1], timing.controller_period, 0.0, scene.pixel_noise_px)
        estimator = CitrusEstimator(cam, scene.fruit, B, fixed_camera=fixed_camera, depth_range_m=depth_range_m)
    return Runner(world, robot or FreeFlyer(B), [hand, fixed], IdealProjector(), estimator,
                  RotateThenTranslate(cam, gains, switching, B), SafetyStage(limits), timing.runner_timing(),
                  recorder)


def run_citrus(scene: CitrusScene, cam: PinholeCamera, gains: RobustGains | GainTable, switching: SwitchingConfig,
               timing: CitrusTiming, rng: np.random.Generator, *, record: bool | int = True,
               progress: bool = False, **kw: object) -> tuple[Trace | None, RunSummary]:
    """Build and run; ``record`` = True (every tick), an integer (every n-th tick) or False (nothing)."""
    every = 0 if record is False else (1 if record is True else int(record))
    recorder = CitrusTraceRecorder(cam, every) if every else None
    runner = citrus_runner(scene, cam, gains, switching, timing, recorder=recorder, **kw)  # type: ignore[arg-type]
    summary = runner.run(rng, progress=progress)
    return (summary.record if every else None), summary
