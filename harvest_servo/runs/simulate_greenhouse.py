"""The dual-camera IBVS of Wang et al. driving the SCARA in the MuJoCo greenhouse: consecutive harvest events of one
vehicle placement on physics and rendered cameras, as a :class:`~harvest_servo.runs.simulation.SimulationResult`.

The stages are the kinematic system's, unchanged (:class:`~harvest_servo.scenarios.tomato.TomatoPlacement`: the
nominal-IK robot stage, the Sect. IV-A target estimator, the event state machine around (1)-(8) holding the
compensation memory (9)-(10), the safety stage), with two swaps: the world is
:class:`~harvest_servo.worlds.mj.greenhouse_world.MjGreenhouseWorld` (physics: servo targets ramped at the time
model's speeds, the arm settling, contacts, the jaws) and the cameras are its rendered, triggered ETH (RGB + depth)
and EIH cameras (:class:`~harvest_servo.worlds.mj.greenhouse_world.GreenhouseCamera`), whose frames carry the
kinematic detector's per-fruit views built from the rendered segmentation, so the kinematic system's
``EthTomatoDetector`` / ``EihTomatoDetector`` (the placement's) read them unchanged. The true arm (link errors,
joint offsets, dead band / backlash / lift steps, EIH mount yaw) and the true ETH pose come from
``DislocationSources`` as in the kinematic system.

One placement, ``n_events`` events on the same plants: picked fruit leave the scene, the compensation memory and
the arm's state carry over; between events the run sends the arm home through the robot stage when an event ended
before stage C (:meth:`GreenhouseAssembly.go_home`: the run's sequencing, not the event controller's; its physics
time is in ``settings["homing_physics_s"]`` and the total, not in any event); an event without a target ends the
run (nothing would change). Per event a
:class:`~harvest_servo.runs.simulation.FruitOutcome`: ``fruit_id`` the selected target's ground-truth id (-1 without
one), ``reached`` = harvested, ``cycle_s`` the event's physics time when harvested (None otherwise; always in
``extra["physics_time_s"]``), ``final_error_px`` the last EIH error |e(k)| (px, at the run's resolution),
``contacts`` by kind, ``stem_natural_frequency_hz`` the tomatoes' pedicel-joint frequency, and in ``extra``:
status, cause, end, iterations, ``time_eq11_s`` ((11) with the seed's averages, ``t_0 + n T_k``), ``time_sim_s`` /
``t0_sim_s`` (the simulated time of (11) over stage A, from the world's log as the kinematic world computes it),
``time_sim_event_s`` (the same accounting over the whole event), ``moves_physics_s`` vs ``moves_model_s`` (the
physics duration of the moves against what the time model charges for the same joint travel).

Video: one frame per camera capture and one per ``video_period_s`` of physics while the arm moves, the ETH and
EIH images side by side (scaled to ``video_height_px``) with overlays (the target's true image position, the
detector's boxes, event / phase / k / e(k)); key frames: the first and last capture of each camera. The run log
holds base -> gripper and base -> camera transforms, both calibrations, ``/control/errors`` (e(k) of (4) at each
EIH capture), ``/control/status`` (the event phase), the fruit spheres (NaN once picked) and the JPEG images of
every capture. Times in the log and the result are physics seconds (cumulative over the events); ``timings`` are
wall seconds: physics stepping, rendering (captures and video frames), the stages (``control``), and the rest.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from harvest_servo.control.dual_camera_ibvs import DualCameraIbvsConfig
from harvest_servo.control.scara_setpoint import ScaraCommand
from harvest_servo.control.tomato_event import EventConfig, EventPhase, EventStatus
from harvest_servo.errors import InvalidParameterError
from harvest_servo.experiments.wang.event import event_result
from harvest_servo.geometry.se3 import SE3
from harvest_servo.logs.runlog import (
    FruitSeries,
    ImageSeries,
    RunLog,
    ScalarSeries,
    StatusSeries,
    TransformSeries,
    camera_frame,
)
from harvest_servo.perception.tomato_pixels import TomatoPerception, pixel_tomato_stages
from harvest_servo.report.video import Overlay, draw_overlay, encode_jpeg, side_by_side
from harvest_servo.robots.scara import DislocationSources
from harvest_servo.runner import Runner
from harvest_servo.runs.simulation import FruitOutcome, SimulationResult
from harvest_servo.scenarios.tomato import EventDidNotFinishError, TomatoEventRun, TomatoPlacement
from harvest_servo.stages.records import Command, CommandKind, Detection, Frame, JointCommand, RobotState, Status
from harvest_servo.worlds.mj.greenhouse import TOMATO_RIPE_RGBA, TOMATO_UNRIPE_RGBA, GreenhouseParams
from harvest_servo.worlds.mj.greenhouse_world import (
    ExtraLeaf,
    GreenhouseCamera,
    MjGreenhouseSetup,
    MjGreenhouseWorld,
    move_entries,
    scaled_rig,
)
from harvest_servo.worlds.mj.render import CameraRenderer
from harvest_servo.worlds.tomato_log import entry_times
from harvest_servo.worlds.tomato_rig import CameraRig

WORLD = "greenhouse"
CONTROLLER = "dual_camera_ibvs"


@dataclass
class _Sample:
    t: float
    gripper: SE3
    eih: SE3
    fruit: np.ndarray


@dataclass
class _Trace:
    """Everything the run collects for the log, the video and the key frames."""

    samples: list[_Sample] = field(default_factory=list)
    status_t: list[float] = field(default_factory=list)
    phases: list[EventPhase] = field(default_factory=list)
    error_t: list[float] = field(default_factory=list)
    errors: list[np.ndarray] = field(default_factory=list)
    images: dict[str, tuple[list[float], list[bytes]]] = field(default_factory=dict)
    keyframes: dict[str, list[tuple[float, np.ndarray]]] = field(default_factory=dict)
    video: list[np.ndarray] = field(default_factory=list)
    overhead_s: float = 0.0  # wall time of the log and the video (composing, encoding)
    video_render_s: float = 0.0


class _Session:
    """The run's taps: cameras and detectors that remember what they delivered, the recorder of every tick and the
    world's physics hook (samples for the log, video frames)."""

    def __init__(self, world: MjGreenhouseWorld, placement: TomatoPlacement, cams: Sequence[GreenhouseCamera],
                 *, video: bool, video_height: int, n_events: int) -> None:
        self.world, self.placement, self.video = world, placement, video
        self.cams = {c.name: c for c in cams}
        self.video_height = int(video_height)
        self.n_events = n_events
        self.trace = _Trace()
        self.log_images = True  # JPEG images in the log and key frames of the captures
        self.event = 0
        self.last_rgb: dict[str, np.ndarray] = {}
        self.last_dets: dict[str, tuple[Detection, ...]] = {}
        self.last_e: np.ndarray | None = None
        self._eih_capture_t: float | None = None
        self._video_renderers: dict[str, CameraRenderer] = {}

    # --- taps ----------------------------------------------------------------------------------------------
    def camera(self, cam: GreenhouseCamera) -> _CameraTap:
        return _CameraTap(cam, self)

    def detector(self, name: str, det: Any) -> _DetectorTap:
        return _DetectorTap(name, det, self)

    def on_frame(self, name: str, frame: Frame) -> None:
        t0 = time.perf_counter()
        t = self.world.time_s
        if name == self.placement.controller.config.eih_camera:
            self._eih_capture_t = t
        if frame.image is not None and self.log_images:
            self.last_rgb[name] = frame.image
            ts, data = self.trace.images.setdefault(name, ([], []))
            ts.append(t)
            data.append(encode_jpeg(frame.image))
            keys = self.trace.keyframes.setdefault(name, [])
            keys[1:] = []  # keep the first; the last is appended below
            keys.append((t, frame.image))
        self.trace.overhead_s += time.perf_counter() - t0

    def on_detections(self, name: str, dets: tuple[Detection, ...]) -> None:
        self.last_dets[name] = dets
        if self.video:
            t0 = time.perf_counter()
            self.trace.video.append(self._compose(with_detections=True))
            self.trace.overhead_s += time.perf_counter() - t0

    # --- the recorder (every controller tick) --------------------------------------------------------------
    def record(self, t: float, world: Any, robot: RobotState, estimate: Any, command: Command,
               joint_command: JointCommand) -> None:
        t0 = time.perf_counter()
        eih = getattr(estimate, "eih", None)
        if eih is not None and eih.m_px is not None and self._eih_capture_t is not None:
            ref = np.asarray(self.placement.controller.law.config.reference_px, float)
            e = np.asarray(eih.m_px, float) - ref  # (4)
            self.trace.error_t.append(self._eih_capture_t)
            self.trace.errors.append(e)
            self.last_e = e
        self.trace.status_t.append(self.world.time_s)
        self.trace.phases.append(self.placement.controller.phase)
        self._sample()
        self.trace.overhead_s += time.perf_counter() - t0

    def result(self) -> None:
        return None

    # --- the physics hook ----------------------------------------------------------------------------------
    def hook(self, world: MjGreenhouseWorld) -> None:
        t0 = time.perf_counter()
        self._sample()
        if self.video:
            t1 = time.perf_counter()
            for name, cam in self.cams.items():
                r = self._video_renderers.get(name)
                if r is None:
                    groups = [g for g in range(6) if g not in cam.hidden_groups]
                    r = CameraRenderer(world.model, cam.mj_camera, cam.model.width, cam.model.height,
                                       geom_groups=groups)
                    self._video_renderers[name] = r
                self.last_rgb[name] = r.rgb(world.data)
            self.trace.video_render_s += time.perf_counter() - t1
            self.trace.video.append(self._compose(with_detections=False))
        self.trace.overhead_s += time.perf_counter() - t0

    def close(self) -> None:
        for r in self._video_renderers.values():
            r.close()
        self._video_renderers.clear()

    # --- helpers -------------------------------------------------------------------------------------------
    def _sample(self) -> None:
        w = self.world
        tcp = w.arm.tcp_pose(w.data)
        self.trace.samples.append(_Sample(w.time_s, tcp, w.eih_pose_true(), w.fruit_centres()))

    def _compose(self, *, with_detections: bool) -> np.ndarray:
        w, ctrl = self.world, self.placement.controller
        target = ctrl.target
        centre = None
        if target is not None and target.truth_id >= 0:
            c = w.fruit_centres()[w.fruit_ids.index(target.truth_id)]
            centre = c if np.all(np.isfinite(c)) else None
        poses = {ctrl.config.eth_camera: w.eth_pose, ctrl.config.eih_camera: w.eih_pose_true()}
        panels = []
        for name, cam in self.cams.items():
            rgb = self.last_rgb.get(name)
            if rgb is None:
                rgb = np.zeros((cam.model.height, cam.model.width, 3), np.uint8)
            target_px = None
            if centre is not None:
                uv, z = cam.model.project(poses[name].apply_inverse(centre))
                if float(z) > 0 and np.all(np.isfinite(uv)):
                    target_px = (float(uv[0]), float(uv[1]))
            dets: list[tuple[float, float, float, str]] = []
            if with_detections:
                for d in self.last_dets.get(name, ()):
                    m = np.asarray(d.centroid_px, float).reshape(-1)
                    if bool(np.asarray(d.valid).reshape(-1)[0]) and m.size == 2 and np.all(np.isfinite(m)):
                        r = 0.5 * float(getattr(d, "diameter_px", 20.0))
                        dets.append((float(m[0]), float(m[1]), r if math.isfinite(r) else 10.0,
                                     f"{float(np.asarray(d.confidence).reshape(-1)[0]):.2f}"))
            text = [f"{name.upper()}  event {self.event + 1}/{self.n_events}  {ctrl.phase.name}",
                    f"t = {w.time_s:.2f} s"]
            if name == ctrl.config.eih_camera and self.last_e is not None:
                text.append(f"k = {ctrl.law.k}  e = ({self.last_e[0]:.0f}, {self.last_e[1]:.0f}) px")
            panels.append(draw_overlay(rgb, Overlay(target_px, dets, text)))
        return side_by_side(panels, height=self.video_height)


class _CameraTap:
    """A camera stage that hands every frame to the session."""

    def __init__(self, cam: GreenhouseCamera, session: _Session) -> None:
        self.cam, self.session = cam, session
        self.name, self.period_s, self.latency_s = cam.name, cam.period_s, cam.latency_s

    def capture(self, world: Any, t: float, rng: np.random.Generator) -> Frame:
        frame = self.cam.capture(world, t, rng)
        self.session.on_frame(self.name, frame)
        return frame


class _DetectorTap:
    """A perception stage that hands every detection list to the session."""

    def __init__(self, name: str, det: Any, session: _Session) -> None:
        self.name, self.det, self.session = name, det, session

    def detect(self, frame: Frame, rng: np.random.Generator) -> tuple[Detection, ...]:
        dets = self.det.detect(frame, rng)
        self.session.on_detections(self.name, dets)
        return dets


def _runlog(trace: _Trace, world: MjGreenhouseWorld, rig: CameraRig, settings: dict[str, Any]) -> RunLog:
    s = trace.samples
    t = np.maximum.accumulate(np.array([x.t for x in s], float))
    Rg = np.array([x.gripper.R for x in s]).reshape(-1, 3, 3)
    tg = np.array([x.gripper.t for x in s]).reshape(-1, 3)
    Re = np.array([x.eih.R for x in s]).reshape(-1, 3, 3)
    te = np.array([x.eih.t for x in s]).reshape(-1, 3)
    eth = world.eth_pose
    tf = [TransformSeries("base", "gripper", t, SE3(Rg, tg)),
          TransformSeries("base", camera_frame("eih"), t, SE3(Re, te)),
          TransformSeries("base", camera_frame("eth"), t[:1], SE3(eth.R[None], eth.t[None]), static=True)]
    toms = world.greenhouse.tomatoes
    fruit = FruitSeries("base", t, np.array([x.fruit for x in s]).reshape(len(s), len(toms), 3),
                        np.array([[2 * tm.radius] * 3 for tm in toms]).reshape(-1, 3), [tm.id for tm in toms],
                        np.array([TOMATO_RIPE_RGBA if tm.ripe else TOMATO_UNRIPE_RGBA for tm in toms]).reshape(-1, 4))
    k = len(trace.errors)
    E = np.array(trace.errors, float).reshape(k, 2)
    scalars = [ScalarSeries("/control/errors", np.array(trace.error_t, float),
                            {"e_u": E[:, 0], "e_v": E[:, 1], "e_norm": np.linalg.norm(E, axis=-1)},
                            {"e_u": "px", "e_v": "px", "e_norm": "px"},
                            "EIH image error e(k) of (4) at each EIH capture (physics time)")]
    statuses = [StatusSeries("/control/status", np.array(trace.status_t, float),
                             {"phase": (EventPhase, trace.phases)}, "event phase after each controller tick")]
    images = [ImageSeries(name, np.array(ts, float), data) for name, (ts, data) in trace.images.items()]
    return RunLog("greenhouse_dual_camera_ibvs", tf, {"eth": rig.eth, "eih": rig.eih}, scalars, statuses, fruit, (),
                  {"world": WORLD, "controller": CONTROLLER, "robot": "wang_scara",
                   **{k_: str(v) for k_, v in settings.items()}}, images)


def _outcome(run: TomatoEventRun, world: MjGreenhouseWorld, placement: TomatoPlacement, event: int,
             physics_s: float) -> FruitOutcome:
    r = event_result(run)
    log = run.log
    mv = move_entries(log)
    final = float(np.linalg.norm(r.errors_px[-1])) if r.errors_px else None
    times = entry_times(log, placement.time_model)
    extra: dict[str, Any] = {
        "event": event, "status": r.status.value, "cause": r.cause.value, "end": r.end.value,
        "iterations": r.iterations, "converged": r.converged, "time_eq11_s": float(r.time_eq11_s),
        "time_sim_s": float(r.time_sim_s), "t0_sim_s": float(r.t0_sim_s),
        "time_sim_event_s": float(times[-1]) if times.size else 0.0, "physics_time_s": physics_s,
        "moves": len(mv), "moves_physics_s": float(sum(m.duration_s for m in mv)),
        "moves_model_s": float(sum(m.model_time_s for m in mv)), "moves_unsettled": sum(not m.settled for m in mv),
        "leaves_hit": r.leaves_hit, "swallowed_moves": r.swallowed_moves,
        "max_residual_deg": float(max((np.degrees(np.max(np.abs(m.residual[1:]))) for m in mv), default=0.0)),
    }
    return FruitOutcome(r.target_id, r.success, physics_s if r.success else None, final, dict(world.contacts),
                        world.stem_natural_frequency_hz, extra)


@dataclass(eq=False)
class GreenhouseAssembly:
    """The stages of one placement in the MuJoCo greenhouse: the kinematic system's stages (``placement``: robot,
    estimator, event controller with its compensation memory, safety), the MuJoCo world, its two rendered cameras
    and the rendered detectors (by camera name), and the (scaled) rig."""

    placement: TomatoPlacement
    world: MjGreenhouseWorld
    cameras: list[GreenhouseCamera]
    perception: dict[str, Any]
    rig: CameraRig

    def runner(self, cameras: Sequence[Any] | None = None, perception: Any = None, recorder: Any = None) -> Runner:
        """A runner of one event (the stages are the assembly's; cameras / perception may be wrapped)."""
        p = self.placement
        return Runner(self.world, p.robot, list(cameras if cameras is not None else self.cameras),
                      perception if perception is not None else self.perception, p.estimator, p.controller,
                      p.safety, p.timing, recorder)

    def run_event(self, rng: np.random.Generator, *, cameras: Sequence[Any] | None = None, perception: Any = None,
                  recorder: Any = None) -> TomatoEventRun:
        """Run one event; the controller's conclusion, the world's log, the time of (11) and the summary."""
        rs = self.runner(cameras, perception, recorder).run(rng)
        outcome = self.placement.controller.outcome
        if outcome is None:
            raise EventDidNotFinishError(f"the event did not finish (phase {self.placement.controller.phase})")
        return TomatoEventRun(outcome, self.world.truth().log, self.world.servo_time(), rs)

    def go_home(self) -> float:
        """Between events: move the arm back to the event's home pose through the robot stage (nominal IK, the
        true actuators, physics) when the robot believes it is more than 1 cm away (an event that failed before
        stage C leaves the arm in the plants); returns the physics time it took (s, 0 when already home). The move
        is not part of any event (it is logged after the finished event's entries)."""
        p, w = self.placement, self.world
        home = np.asarray(p.controller.config.home_m, float)
        if float(np.linalg.norm(p.robot.gripper_position() - home)) <= 0.01:
            return 0.0
        t0 = w.time_s
        state = p.robot.state(w, t0)
        cmd = ScaraCommand(CommandKind.SETPOINT, np.array([int(Status.OK)]), setpoint_m=home)
        w.apply(p.robot.command(cmd, state, p.timing.controller_period))
        return w.time_s - t0

    def close(self) -> None:
        for c in self.cameras:
            c.close()


def assemble_greenhouse(params: GreenhouseParams | None = None, *, gain: float = 0.2, max_iterations: int = 10,
                        resolution_scale: float = 1.0, dislocation: DislocationSources | None = None,
                        extra_leaves: Sequence[ExtraLeaf] = (), rgb: bool = True,
                        setup: MjGreenhouseSetup | None = None, hook_period_s: float = 0.25,
                        perception: TomatoPerception = TomatoPerception.MODEL) -> GreenhouseAssembly:
    """Build the stages of :func:`simulate_greenhouse` (arguments there); ``setup`` replaces the world's set-up
    built from ``params``, ``resolution_scale`` and ``extra_leaves`` (its rig must be the scaled one); with
    ``perception = COLOR`` the cameras always render RGB."""
    if not isinstance(perception, TomatoPerception):
        raise InvalidParameterError(f"perception = {perception!r} is not a TomatoPerception; choose one of "
                                    f"{[m.value for m in TomatoPerception]}")
    params = params or GreenhouseParams()
    rig = scaled_rig(CameraRig(), resolution_scale) if setup is None else setup.rig
    ibvs = DualCameraIbvsConfig(gain=gain, threshold_px=20.0 * rig.eih.width / 640.0,
                                reference_px=(float(rig.eih.u0), float(rig.eih.v0)),
                                eih_rotation_rad=rig.eih_rotation_rad)
    dz = dislocation or DislocationSources()
    placement = TomatoPlacement(geometry=params.robot, dislocation=dz, rig=rig, ibvs=ibvs,
                                event=EventConfig(max_iterations=max_iterations), cameras=[])
    setup = setup or MjGreenhouseSetup(greenhouse=params, rig=rig, extra_leaves=tuple(extra_leaves))
    world = MjGreenhouseWorld(setup, placement.arm, placement.eth_pose_true, gripper=placement.gripper,
                              time_model=placement.time_model, hook_period_s=hook_period_s)
    stages = dict(placement.perception)
    if perception is TomatoPerception.COLOR:
        ev = placement.controller.config
        stages = dict(pixel_tomato_stages(ev.eth_camera, ev.eih_camera,
                                          resolution_scale=rig.eih.width / CameraRig().eih.width))
        rgb = True
    return GreenhouseAssembly(placement, world, world.cameras(rgb=rgb), stages, rig)


def simulate_greenhouse(*, params: GreenhouseParams | None = None, n_events: int = 1, seed: int = 0,
                        gain: float = 0.2, max_iterations: int = 10, video: bool = True, progress: bool = False,
                        resolution_scale: float = 1.0, dislocation: DislocationSources | None = None,
                        extra_leaves: Sequence[ExtraLeaf] = (), video_period_s: float = 0.25,
                        video_height_px: int = 240, images: bool = True,
                        max_attempts_per_fruit: int | None = None,
                        perception: TomatoPerception = TomatoPerception.MODEL) -> SimulationResult:
    """``n_events`` harvest events of one placement in the MuJoCo greenhouse (module docstring).

    ``params`` the greenhouse (default ``GreenhouseParams(seed=seed)``); ``seed`` the detectors' noise
    (``default_rng(seed)``); ``gain`` / ``max_iterations`` the law's s of (6) and the limit on k;
    ``resolution_scale`` renders both cameras at that fraction of 640x480 with the intrinsics, the reference pixel
    and the threshold (8) scaled alike (the loop is the same, image quantities in px scale); ``dislocation`` the
    true arm's and ETH's errors (default ``DislocationSources()``, the kinematic system's); ``extra_leaves``
    hand-placed static leaves; ``video`` / ``video_period_s`` / ``video_height_px`` the video; ``images`` JPEG images
    in the log and key frames (RGB passes; False renders segmentation and depth only); ``max_attempts_per_fruit``
    (a mission's retry limit; None: the seed's behaviour, the controller may re-select a fruit it failed on) leaves a
    fruit out of later selections once that many events failed on it (by its ETH image position, not its identity:
    :meth:`~harvest_servo.estimation.tomato_target.TomatoTargetEstimator.exclude`); ``perception`` the detectors:
    ``MODEL`` the seed's confidence model on the rendered views (the kinematic system's ``EthTomatoDetector`` /
    ``EihTomatoDetector``), ``COLOR`` the colour detector on the rendered pixels
    (:mod:`~harvest_servo.perception.tomato_pixels`)."""
    wall0 = time.perf_counter()
    params = params or GreenhouseParams(seed=seed)
    if n_events < 1:
        raise InvalidParameterError(f"n_events = {n_events} is outside the valid range [1, inf)")
    asm = assemble_greenhouse(params, gain=gain, max_iterations=max_iterations, resolution_scale=resolution_scale,
                              dislocation=dislocation, extra_leaves=extra_leaves, rgb=images or video,
                              hook_period_s=video_period_s, perception=perception)
    placement, world, cams, rig = asm.placement, asm.world, asm.cameras, asm.rig
    setup = world.setup
    session = _Session(world, placement, cams, video=video, video_height=min(video_height_px, rig.eih.height),
                       n_events=n_events)
    session.log_images = images or video
    world.step_hook = session.hook
    taps = [session.camera(c) for c in cams]
    dets = {name: session.detector(name, d) for name, d in asm.perception.items()}
    rng = np.random.default_rng(seed)
    build_s = time.perf_counter() - wall0
    fruits: list[FruitOutcome] = []
    summary: list[str] = []
    control_s = 0.0
    homing_s = 0.0
    tries: dict[tuple[float, float], int] = {}
    bar = tqdm(range(n_events), disable=not progress, desc="events", unit="event", leave=False)
    try:
        for i in bar:
            session.event = i
            t0 = time.perf_counter()
            phys0, over0, cam0 = world.physics_wall_s, session.trace.overhead_s, sum(c.wall_s for c in cams)
            run = asm.run_event(rng, cameras=taps, perception=dets, recorder=session)
            control_s += (time.perf_counter() - t0 - (world.physics_wall_s - phys0)
                          - (session.trace.overhead_s - over0) - (sum(c.wall_s for c in cams) - cam0))
            outcome = run.outcome
            physics_s = world.event_time_s
            f = _outcome(run, world, placement, i, physics_s)
            fruits.append(f)
            ex = f.extra
            summary.append(f"Event {i + 1}: {ex['status']} ({ex['cause']}: {outcome.reason}), target {f.fruit_id}, "
                           f"{ex['iterations']} iterations; physics {physics_s:.2f} s (moves "
                           f"{ex['moves_physics_s']:.2f} s vs {ex['moves_model_s']:.2f} s of the time model), "
                           f"simulated (11) stage A {ex['time_sim_s']:.2f} s, (11) with the seed's averages "
                           f"{ex['time_eq11_s']:.2f} s.")
            if outcome.status is EventStatus.NO_TARGET:
                break
            if max_attempts_per_fruit is not None and not f.reached and outcome.target is not None:
                tgt = outcome.target
                key = next((k for k in tries if np.hypot(k[0] - tgt.u_px, k[1] - tgt.v_px) <= 15.0),
                           (tgt.u_px, tgt.v_px))
                tries[key] = tries.get(key, 0) + 1
                if tries[key] >= max_attempts_per_fruit:
                    placement.estimator.exclude(*key)
            if i + 1 < n_events:
                homing_s += asm.go_home()
    finally:
        session.close()
        asm.close()
    render_s = sum(c.wall_s for c in cams) + session.trace.video_render_s
    tr = session.trace
    settings: dict[str, Any] = {"greenhouse_seed": params.seed, "seed": seed, "n_events": n_events, "gain": gain,
                                "max_iterations": max_iterations, "resolution_scale": resolution_scale,
                                "eth_resolution": f"{rig.eth.width}x{rig.eth.height}",
                                "eih_resolution": f"{rig.eih.width}x{rig.eih.height}",
                                "physics_dt_s": setup.physics_dt, "leaves_per_plant": params.leaves_per_plant,
                                "plants_per_row": params.plants_per_row, "rows": params.rows,
                                "extra_leaves": len(extra_leaves), "captures": sum(c.n_captures for c in cams),
                                "homing_physics_s": homing_s, "perception": perception.value}
    t_log = time.perf_counter()
    log = _runlog(tr, world, rig, settings)
    log_s = time.perf_counter() - t_log
    wall = time.perf_counter() - wall0
    physics_wall = world.physics_wall_s
    timings = {"build": build_s, "physics": physics_wall, "render": render_s,
               "control": max(0.0, control_s),
               "video_and_log": tr.overhead_s - tr.video_render_s + log_s}
    n = max(1, settings["captures"])
    rtf = world.time_s / wall if wall > 0 else float("nan")
    summary.append(f"{sum(f.reached for f in fruits)} of {len(fruits)} events harvested; physics {world.time_s:.2f} s "
                   f"in {wall:.2f} s wall (real-time factor {rtf:.2f}); "
                   f"{sum(c.wall_s for c in cams) / n * 1e3:.1f} ms render per capture.")
    keyframes = {name: list(v) for name, v in tr.keyframes.items()} if images or video else {}
    return SimulationResult(WORLD, CONTROLLER, tuple(fruits), world.time_s, wall, settings,
                            tuple(tr.video) if video else (), 1.0 / video_period_s, keyframes, log, tuple(summary),
                            timings)


__all__ = ["CONTROLLER", "WORLD", "GreenhouseAssembly", "assemble_greenhouse", "simulate_greenhouse"]
