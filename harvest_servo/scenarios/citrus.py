"""The citrus system of Mehta 2016 assembled from stages on the kinematic world (batched over trials):

``HandCamera`` + fixed-camera source -> ``IdealProjector`` -> ``CitrusEstimator`` -> ``RotateThenTranslate``
(robust rotation (12), then robust translation (20)+(23)) -> ``SafetyStage`` -> ``FreeFlyer`` (or an arm) ->
``CitrusWorld``, all on one ``Runner``.

Memory is flat in the number of trials by default: :func:`run_citrus` records the full trace only when it fits in
``trace_budget_bytes`` (256 MiB by default) and otherwise decimates it to fit (or records nothing when not even one
tick fits). A caller that needs every tick (the reproduction's metrics) passes ``record=True``; a batch study that
needs none passes ``record=False``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.citrus_servo import check_z_d_in_range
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
from harvest_servo.stages.controller import Controller
from harvest_servo.stages.recorder import Recorder
from harvest_servo.stages.robot import Robot
from harvest_servo.stages.safety import Safety
from harvest_servo.worlds.citrus_cameras import FixedCamera, FruitLocaliser, HandCamera
from harvest_servo.worlds.citrus_recorder import CitrusTraceRecorder, Trace, every_for_budget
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
                  depth_range_m: tuple[float, float] = (0.02, 10.0), controller: Controller | None = None,
                  safety: Safety | None = None) -> Runner:
    """A runner of the citrus system. Give ``body`` (an arm world's camera body) or ``camera_pose0`` (free flyer).
    ``controller`` (default: the seed's rotate-then-translate with ``gains``) and ``safety`` (default:
    ``SafetyStage(limits)``) swap in another law or a completed safety stage.

    ``fixed_camera=None`` uses the seed's fixed-camera estimate (the true fruit plus the constant bias
    ``scene.estimate_b0 - scene.fruit_b0``); otherwise the fixed camera observes the fruit and (4)-(6) localise it.
    """
    B = scene.batch
    check_z_d_in_range(switching.z_d, float(np.max(gains.alpha)), depth_range_m)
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
                  controller or RotateThenTranslate(cam, gains, switching, B), safety or SafetyStage(limits),
                  timing.runner_timing(), recorder)


TRACE_BUDGET_BYTES = 256 * 2**20  # the default (automatic) trace of run_citrus stays below this


def record_every(record: bool | int | None, batch: int, ticks: int,
                 trace_budget_bytes: float = TRACE_BUDGET_BYTES) -> int:
    """Decimation of the trace (record one tick in ``every``; 0 = no trace) for ``run_citrus``'s ``record``:
    ``True`` every tick, an integer n >= 1 every n-th tick, ``False`` nothing, ``None`` (the default) every tick if
    the trace of ``batch`` trials over ``ticks`` controller ticks fits in ``trace_budget_bytes``, else decimated to
    fit (0 when not even one tick fits)."""
    if record is None:
        return every_for_budget(batch, ticks, trace_budget_bytes)
    if record is False:
        return 0
    if record is True:
        return 1
    return int(require_range("record", record, 1, 1e9))


def run_citrus(scene: CitrusScene, cam: PinholeCamera, gains: RobustGains | GainTable, switching: SwitchingConfig,
               timing: CitrusTiming, rng: np.random.Generator, *, record: bool | int | None = None,
               trace_budget_bytes: float = TRACE_BUDGET_BYTES, progress: bool = False,
               **kw: object) -> tuple[Trace | None, RunSummary]:
    """Build and run. ``record``: ``True`` (every tick), an integer (every n-th tick), ``False`` (nothing) or
    ``None`` (the default: every tick while the trace fits in ``trace_budget_bytes``, else decimated to fit; see
    :func:`record_every`). Returns the trace (``None`` without one) and the run summary."""
    tm = timing.runner_timing()
    ticks = tm.steps // tm.steps_per_tick + 1
    every = record_every(record, scene.batch, ticks, trace_budget_bytes)
    recorder = CitrusTraceRecorder(cam, every, capacity=ticks) if every else None
    runner = citrus_runner(scene, cam, gains, switching, timing, recorder=recorder, **kw)  # type: ignore[arg-type]
    summary = runner.run(rng, progress=progress)
    return (summary.record if every else None), summary
