"""The citrus controller of Mehta 2016 driving the 7-DOF arm to swinging fruit in the MuJoCo grove.

One episode per target fruit, each from the same start pose of the arm (the camera about 0.3 m in front of the canopy,
looking at its centre): the operator names the fruit (its rest position projected into the fixed camera starts the
fixed camera's :class:`~harvest_servo.perception.target_tracker.TargetTracker`; from then on only images are used),
the fixed camera localises it by its size ((4)-(6)), the hand camera's detections give the fruit's image position and
area (the citrus estimator takes the detection nearest to the fixed-camera estimate), and the unchanged stages
follow: rotate-then-translate ((12), then (20)+(23)), the safety stage, the arm's resolved-rate robot (its own model
fed by the encoders) and the MuJoCo arm's velocity actuators. Both cameras' detector is ``perception``:
``"segmentation"`` (default; the rendered segmentation's visible silhouette,
:class:`~harvest_servo.perception.segmentation.SegmentationPerception`) or ``"color"`` (from the rendered RGB pixels:
:class:`~harvest_servo.perception.color_detector.ColorDetector` with the
:data:`~harvest_servo.perception.color_detector.CITRUS_RIPE` preset, the boundary fit's full-fruit centre and area;
the cameras then render RGB every tick). An episode ends when the IR switch fires (the approach is done: ``reached``;
:class:`StopWhenHalted`) or at ``duration_s``.

Rates: cameras and controller at ``camera_hz`` (default 30 Hz, the seeds' slowest camera), physics at
``physics_hz`` (600 Hz: a multiple of 30 Hz). Gains: the configuration's (default: the ``mehta2016-panda`` preset,
(55)-(57) with the gammas bounding a 0.4 m stem's sway); twist limits the library's safe defaults (0.5 m/s,
1 rad/s) unless the configuration says otherwise.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from harvest_servo.analysis.depth_from_size import CITRUS
from harvest_servo.cameras.pinhole import MEHTA_CIH, MEHTA_FIXED, PinholeCamera
from harvest_servo.config.load import load_config
from harvest_servo.config.presets import to_robust_gains, to_switching
from harvest_servo.config.schema import RunConfig
from harvest_servo.control.rotate_then_translate import RotateThenTranslate
from harvest_servo.errors import InvalidParameterError, require_option, require_range
from harvest_servo.estimation.citrus_estimator import CitrusEstimator
from harvest_servo.experiments.mehta2016.arm import ArmTwistRobot
from harvest_servo.geometry.se3 import SE3
from harvest_servo.logs.runlog import (
    DetectionSeries,
    FruitSeries,
    ImageSeries,
    RunLog,
    ScalarSeries,
    StatusSeries,
    TransformSeries,
    camera_frame,
)
from harvest_servo.perception.color_detector import CITRUS_RIPE, ColorDetector
from harvest_servo.perception.segmentation import SegmentationPerception
from harvest_servo.perception.target_tracker import TargetTracker
from harvest_servo.report.video import Overlay, draw_overlay, encode_jpeg, side_by_side
from harvest_servo.robots.panda import panda
from harvest_servo.runner import Runner, Timing
from harvest_servo.runs.simulation import FruitOutcome, SimulationResult
from harvest_servo.safety.collision import DistanceProvider
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.safety.servo_safety import build_safety_stage
from harvest_servo.safety.singularity import camera_jacobian
from harvest_servo.safety.stage import SafetyStage
from harvest_servo.stages.controller import Controller
from harvest_servo.stages.records import (
    Command,
    JointCommand,
    Phase,
    RobotState,
    Status,
)
from harvest_servo.worlds.arm_world import ArmCameraWorld, place_arm_for_camera
from harvest_servo.worlds.mj.arm import PANDA_CAM_IN_FLANGE
from harvest_servo.worlds.mj.camera_stage import MjCamera
from harvest_servo.worlds.mj.citrus_world import MjCitrusSetup, MjCitrusWorld, look_at
from harvest_servo.worlds.mj.distance import ROBOT_GROUP, SCENE_GROUPS_GROVE, MjDistance, geoms_in_groups
from harvest_servo.worlds.mj.grove import GroveParams

HAND, FIXED = "cih", "fixed"
CANOPY_CENTRE = np.array([0.61, 0.0, 0.375])
START_CAMERA = look_at(np.array([0.35, -0.1, 0.5]), CANOPY_CENTRE)
#: The approach's detectors: ``"segmentation"`` (the rendered segmentation) or ``"color"`` (RGB pixels).
PERCEPTIONS = ("segmentation", "color")


def approach_perception(perception: str, acquire_near_px: tuple[float, float]) -> dict[str, Any]:
    """The approach's per-camera perception stages: the hand camera's detector and the fixed camera's
    :class:`TargetTracker` around the same detector, acquiring near ``acquire_near_px`` (px). A frame in which the
    detector finds nothing is no hand measurement for the estimator (TARGET_LOST) and leaves the fixed camera's
    last estimate in place."""
    require_option("perception", perception, PERCEPTIONS)

    def detector() -> Any:
        if perception == "color":
            return ColorDetector(classes=(CITRUS_RIPE,))
        return SegmentationPerception(min_pixels=20.0)

    return {HAND: detector(), FIXED: TargetTracker(detector(), acquire_near_px=acquire_near_px)}


def approach_stages(setup: MjCitrusSetup, cfg: RunConfig, distance: DistanceProvider | None = None,
                    controller: Controller | None = None) -> tuple[CitrusEstimator, StopWhenHalted, SafetyStage]:
    """The approach's estimator (the fixed camera localising by size), controller (rotate-then-translate with the
    configuration's gains, halting at the IR switch, ending the episode there) and safety stage (the
    configuration's limits, at most the library's 0.5 m/s and 1 rad/s on a real arm, and the completed safety
    parts it configures: the Panda's camera Jacobian for the singularity rule, ``distance`` (e.g.
    :class:`~harvest_servo.worlds.mj.distance.MjDistance`) for the collision rule). ``controller``: another law in
    place of rotate-then-translate (it must halt at the IR switch itself; default ``None``: rotate-then-translate)."""
    cam = setup.hand_camera
    switching = replace(to_switching(cfg), halt_on_proximity=True)
    estimator = CitrusEstimator(cam, CITRUS, 1, fixed_camera=(setup.fixed_camera, setup.fixed_pose),
                                depth_range_m=tuple(cfg.estimator.depth_range_m))
    inner = RotateThenTranslate(cam, to_robust_gains(cfg), switching, 1) if controller is None else controller
    stop = StopWhenHalted(inner)  # type: ignore[arg-type]
    lim = cfg.safety
    safety = build_safety_stage(TwistLimits(v_max=min(lim.v_max_m_s, 0.5), w_max=min(lim.w_max_rad_s, 1.0),
                                            timeout_s=lim.timeout_s), lim,
                                jacobian=camera_jacobian(panda(), PANDA_CAM_IN_FLANGE), distance=distance)
    return estimator, stop, safety


def scene_distance(world: MjCitrusWorld, cfg: RunConfig) -> MjDistance | None:
    """The arm-to-grove distance provider (arm geoms against branches, twigs and stems) when the configuration
    asks for the collision rule, else ``None``."""
    if cfg.safety.collision_decelerate_m is None:
        return None
    m = world.model
    return MjDistance(m, world.data, geoms_in_groups(m, [ROBOT_GROUP]), geoms_in_groups(m, SCENE_GROUPS_GROVE),
                      cutoff_m=max(0.5, 2.0 * cfg.safety.collision_decelerate_m))


@dataclass(frozen=True)
class CitrusSimulation:
    """What to simulate: the grove, the episodes' targets (fruit indices; default every fruit), the duration of
    one episode (s), the camera / controller rate and the physics rate (Hz; a multiple of the camera rate), the
    run configuration supplying gains, switching and limits, whether to render RGB for the video and the log, and
    the two cameras (default the seed's (58), 320x240 px) and the approach's detector (``perception``: one of
    :data:`PERCEPTIONS`); ``controller``: a factory ``(setup, config) -> controller`` of another law for every
    episode (default ``None``: rotate-then-translate, :func:`approach_stages`)."""

    grove: GroveParams = GroveParams()
    targets: tuple[int, ...] | None = None
    duration_s: float = 6.0
    camera_hz: float = 30.0
    physics_hz: float = 600.0
    config: RunConfig | None = None
    video: bool = True
    wind: bool = True
    seed: int = 0
    hand_camera: PinholeCamera = MEHTA_CIH
    fixed_camera: PinholeCamera = MEHTA_FIXED
    perception: str = "segmentation"
    controller: Callable[[MjCitrusSetup, RunConfig], Controller] | None = None

    def __post_init__(self) -> None:
        require_option("perception", self.perception, PERCEPTIONS)
        require_range("duration_s", self.duration_s, 0.0, 3600.0, lo_open=True)
        require_range("camera_hz", self.camera_hz, 1.0, 1000.0)
        require_range("physics_hz", self.physics_hz, 10.0, 10_000.0)
        k = self.physics_hz / self.camera_hz
        if abs(k - round(k)) > 1e-9:
            raise InvalidParameterError(f"physics_hz = {self.physics_hz:g} must be a multiple of camera_hz = "
                                        f"{self.camera_hz:g}")


class StopWhenHalted:
    """A controller that ends the episode once the wrapped controller's command is ``HALTED`` (the IR switch fired):
    the runner stops after that tick (``done``)."""

    def __init__(self, inner: RotateThenTranslate) -> None:
        self.inner = inner
        self.done = False

    def reset(self) -> None:
        self.inner.reset()
        self.done = False

    def step(self, estimate: Any, robot: RobotState, t: float, dt: float) -> Command:
        cmd = self.inner.step(estimate, robot, t, dt)
        self.done = bool(np.all(np.asarray(cmd.status) == int(Status.HALTED)))
        return cmd


class _Recorder:
    """Per controller tick: the truth, the command, the hand measurement; the rendered frames for the video."""

    def __init__(self, cams: Sequence[MjCamera], video: bool) -> None:
        self.cams, self.video = list(cams), video
        self.rows: list[dict[str, Any]] = []
        self.frames: list[np.ndarray] = []
        self.images: dict[str, list[tuple[float, bytes]]] = {c.name: [] for c in self.cams}
        self.raw: dict[str, list[tuple[float, np.ndarray]]] = {c.name: [] for c in self.cams}
        self._seen: dict[str, int] = {}

    def record(self, t: float, world: MjCitrusWorld, robot: RobotState, estimate: Any, command: Command,
               joint_command: JointCommand) -> None:
        tr = world.truth()
        hand = self.cams[0].model
        x = tr.fruit_in_camera[0]
        p_true = (np.array([hand.u0 + hand.fx * x[0] / x[2], hand.v0 + hand.fy * x[1] / x[2]]) if x[2] > 0
                  else np.full(2, np.nan))
        tw = command.twist
        err = command.errors
        self.rows.append({
            "t": t, "cam_R": tr.camera_pose.R[0].copy(), "cam_t": tr.camera_pose.t[0].copy(),
            "fruits": tr.fruits_b.copy(), "fruit": tr.fruit_b[0].copy(), "x": x.copy(), "p_true": p_true,
            "p_meas": np.asarray(estimate.image_px, float).reshape(-1, 2)[0].copy(),
            "area": float(np.asarray(estimate.area_px2, float).reshape(-1)[0]),
            "valid": bool(np.asarray(estimate.image_valid).reshape(-1)[0]),
            "v": np.zeros(3) if tw is None else np.asarray(tw.v, float).reshape(3).copy(),
            "w": np.zeros(3) if tw is None else np.asarray(tw.w, float).reshape(3).copy(),
            "phase": Phase(int(np.asarray(command.phase).reshape(-1)[0])),
            "status": Status(int(np.asarray(command.status).reshape(-1)[0])),
            "e_w": np.asarray(err.get("e_w", np.full((1, 3), np.nan)), float).reshape(3).copy(),
            "e_v1": np.asarray(err.get("e_v1", np.full((1, 2), np.nan)), float).reshape(2).copy(),
            "e_v2": float(np.asarray(err.get("e_v2", np.nan), float).reshape(-1)[0]),
            "q": world.body.q.copy(), "contacts": dict(tr.contacts)})
        if not self.video:
            return
        tiles = []
        for cam in self.cams:
            fr = cam.last_render
            if fr is None or fr.rgb is None:
                continue
            key = id(fr)
            fresh = self._seen.get(cam.name) != key
            self._seen[cam.name] = key
            rgb = fr.rgb
            if fresh:
                self.images[cam.name].append((t, encode_jpeg(rgb)))
                self.raw[cam.name].append((t, rgb))
            ov = Overlay()
            if cam.name == HAND:
                dets = [] if not self.rows[-1]["valid"] else [
                    (*self.rows[-1]["p_meas"], float(np.sqrt(max(self.rows[-1]["area"], 0.0) / np.pi)), "target")]
                ov = Overlay(tuple(p_true), dets, (f"t = {t:5.2f} s  {self.rows[-1]['phase'].name}",
                                                   self.rows[-1]["status"].name))
            else:
                ov = Overlay(None, (), ("fixed camera",))
            tiles.append(draw_overlay(rgb, ov))
        if tiles:
            self.frames.append(side_by_side(tiles))

    def result(self) -> None:
        return None


def approach_cameras(sim: CitrusSimulation, setup: MjCitrusSetup) -> tuple[MjCamera, MjCamera]:
    """The hand and fixed cameras: segmentation (and RGB for the video or the colour detector); the visible
    fraction's extra pass is not needed by the controller. Their renderers live as long as the world's model."""
    period = 1.0 / sim.camera_hz
    rgb = sim.video or sim.perception == "color"
    hand = MjCamera(setup.hand_camera, "panda_hand_camera", period_s=period, name=HAND, rgb=rgb,
                    depth=False, visible_fraction=False)
    fixed = MjCamera(setup.fixed_camera, "fixed_camera", period_s=period, name=FIXED, rgb=rgb, depth=False,
                     visible_fraction=False)
    return hand, fixed


def run_episode(sim: CitrusSimulation, setup: MjCitrusSetup, world: MjCitrusWorld, cams: tuple[MjCamera, MjCamera],
                target: int, q0: np.ndarray, cfg: RunConfig) -> tuple[FruitOutcome, _Recorder, float, MjCitrusWorld]:
    """One approach of ``sim`` to grove fruit ``target`` on ``world`` with ``cams`` (:func:`approach_cameras`):
    the outcome, the per-tick recorder, the wall time and the world stepped."""
    world.set_target(target)
    period = 1.0 / sim.camera_hz
    hand, fixed = cams
    hand.last_render = fixed.last_render = None
    rest = np.asarray(world.grove.fruit[target].rest_position_m, float)
    u = setup.fixed_camera.project(setup.fixed_pose.apply_inverse(rest[None]))[0][0]
    perception = approach_perception(sim.perception, (float(u[0]), float(u[1])))
    cam = setup.hand_camera
    law = sim.controller(setup, cfg) if sim.controller is not None else None
    estimator, controller, safety = approach_stages(setup, cfg, scene_distance(world, cfg), law)
    robot = ArmTwistRobot(ArmCameraWorld(panda(), q0, PANDA_CAM_IN_FLANGE, period))
    rec = _Recorder([hand, fixed], sim.video)
    timing = Timing(1.0 / sim.physics_hz, period, sim.duration_s)
    runner = Runner(world, robot, [hand, fixed], perception, estimator, controller, safety, timing, rec)
    t0 = time.perf_counter()
    runner.run(np.random.default_rng([sim.seed, target]))
    wall = time.perf_counter() - t0
    rows = rec.rows
    reached_t = next((r["t"] for r in rows if r["status"] is Status.HALTED), None)
    last = rows[-1]
    err = float(np.linalg.norm(last["p_true"] - cam.principal_point))
    f = world.grove.fruit[target]
    outcome = FruitOutcome(
        fruit_id=target, reached=reached_t is not None, cycle_s=reached_t,
        final_error_px=err if np.isfinite(err) else None, contacts=last["contacts"],
        stem_natural_frequency_hz=float(f.natural_frequency_hz),
        extra={"stem_length_m": float(f.stem_length_m), "final_depth_m": float(last["x"][2]),
               "lost_fraction": float(np.mean([r["status"] is Status.TARGET_LOST for r in rows])),
               "fruit_swing_mm": float(np.max(np.linalg.norm(np.array([r["fruit"] for r in rows]) - rest, axis=1))
                                       * 1e3)})
    return outcome, rec, wall, world


def _log(sim: CitrusSimulation, setup: MjCitrusSetup, episodes: list[tuple[FruitOutcome, _Recorder, MjCitrusWorld]],
         offsets: list[float]) -> RunLog:
    """One timeline: episode k starts at ``offsets[k]`` s."""
    t_all, R, p, fruits, dets = [], [], [], [], []
    err_rows, cmd_rows, phases, statuses = [], [], [], []
    images: dict[str, tuple[list[float], list[bytes]]] = {}
    for (_, rec, _), off in zip(episodes, offsets, strict=True):
        for r in rec.rows:
            t_all.append(r["t"] + off)
            R.append(r["cam_R"])
            p.append(r["cam_t"])
            fruits.append(r["fruits"])
            dets.append([(*r["p_meas"], float(np.sqrt(max(r["area"], 0.0) / np.pi)), "target")] if r["valid"]
                        else [])
            err_rows.append([*r["e_w"], float(np.linalg.norm(r["e_w"])), *r["e_v1"], r["e_v2"]])
            cmd_rows.append([*r["v"], *r["w"], float(np.linalg.norm(r["v"])), float(np.linalg.norm(r["w"]))])
            phases.append(r["phase"])
            statuses.append(r["status"])
        for name, ims in rec.images.items():
            ts, data = images.setdefault(name, ([], []))
            ts += [t + off for t, _ in ims]
            data += [b for _, b in ims]
    t = np.array(t_all)
    E, C = np.array(err_rows), np.array(cmd_rows)
    world = episodes[0][2]
    grove = world.grove
    tf = [TransformSeries("base", camera_frame(HAND), t, SE3(np.array(R), np.array(p))),
          TransformSeries("base", camera_frame(FIXED), t[:1], SE3(setup.fixed_pose.R[None], setup.fixed_pose.t[None]),
                          static=True)]
    F = np.array(fruits)
    fr = FruitSeries("base", t, F, 2.0 * np.array([f.semi_axes_m for f in grove.fruit]), list(range(grove.n_fruit)),
                     np.array([[1.0, 0.55, 0.0, 1.0]] * grove.n_fruit))
    scalars = [
        ScalarSeries("/control/errors", t, {"e_w_x": E[:, 0], "e_w_y": E[:, 1], "e_w_z": E[:, 2], "e_w_norm": E[:, 3],
                                            "e_v1_u": E[:, 4], "e_v1_v": E[:, 5], "e_v2": E[:, 6]},
                     {"e_w_x": "rad", "e_w_y": "rad", "e_w_z": "rad", "e_w_norm": "rad", "e_v1_u": "px",
                      "e_v1_v": "px", "e_v2": "m"}, "rotation (12), image and depth errors (20)+(23)"),
        ScalarSeries("/control/command", t, {"v_x": C[:, 0], "v_y": C[:, 1], "v_z": C[:, 2], "w_x": C[:, 3],
                                             "w_y": C[:, 4], "w_z": C[:, 5], "v_norm": C[:, 6], "w_norm": C[:, 7]},
                     {"v_x": "m/s", "v_y": "m/s", "v_z": "m/s", "w_x": "rad/s", "w_y": "rad/s", "w_z": "rad/s",
                      "v_norm": "m/s", "w_norm": "rad/s"}, "camera twist after safety, hand-camera frame")]
    statuses_s = [StatusSeries("/control/status", t, {"phase": (Phase, phases), "status": (Status, statuses)})]
    ims = [ImageSeries(name, np.array(ts), data, "jpeg") for name, (ts, data) in images.items() if ts]
    return RunLog("simulate-citrus", tf, {HAND: setup.hand_camera, FIXED: setup.fixed_camera}, scalars, statuses_s,
                  fr, [DetectionSeries(HAND, t, dets)], {"world": "citrus", "controller": "robust_citrus"}, ims)


def simulate_citrus(sim: CitrusSimulation, *, progress: bool = False) -> SimulationResult:
    """Run every episode of ``sim`` (see the module docstring)."""
    cfg = sim.config or load_config("mehta2016-panda")
    setup = MjCitrusSetup(grove=sim.grove, hand_camera=sim.hand_camera, fixed_camera=sim.fixed_camera,
                          physics_dt=1.0 / sim.physics_hz, z_prox=cfg.controller.switching.z_d_mm / 1000.0)
    q0 = place_arm_for_camera(panda(), PANDA_CAM_IN_FLANGE, START_CAMERA)
    n = sim.grove.n_fruit
    targets = tuple(range(n)) if sim.targets is None else tuple(sim.targets)
    for i in targets:
        if not 0 <= i < n:
            raise InvalidParameterError(f"target fruit {i} is outside the valid range [0, {n - 1}]")
    episodes, walls, offsets = [], [], []
    sim_t = 0.0
    t_start = time.perf_counter()
    t_setup = time.perf_counter()
    world = MjCitrusWorld(setup, targets[0] if targets else 0, q0, wind=sim.wind)
    cams = approach_cameras(sim, setup)
    walls.append(time.perf_counter() - t_setup)
    for i in targets:
        if progress:
            print(f"fruit {i}: approaching", flush=True)
        outcome, rec, wall, world = run_episode(sim, setup, world, cams, i, q0, cfg)
        offsets.append(sim_t)
        sim_t += rec.rows[-1]["t"] + 1.0 / sim.camera_hz
        episodes.append((outcome, rec, world))
        walls.append(wall)
    for c in cams:
        c.close()
    t_log = time.perf_counter()
    log = _log(sim, setup, episodes, offsets) if sim.video else None
    wall_total = time.perf_counter() - t_start
    video = [f for _, rec, _ in episodes for f in rec.frames]
    keyframes: dict[str, list[tuple[float, np.ndarray]]] = {}
    for _, rec, _ in episodes:
        for name, frames in rec.raw.items():
            if frames:
                keyframes.setdefault(name, []).extend([frames[0], frames[-1]])
    outcomes = [o for o, _, _ in episodes]
    reached = sum(o.reached for o in outcomes)
    lines = (f"The robust citrus controller drove the 7-DOF arm to {reached} of {len(outcomes)} fruit swinging on "
             f"their stems (wind {'on' if sim.wind else 'off'}); cameras and controller at {sim.camera_hz:g} Hz, "
             f"physics at {sim.physics_hz:g} Hz.",)
    settings = {"grove": {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(sim.grove).items()
                          if isinstance(v, int | float | bool | str | tuple)},
                "duration_s": sim.duration_s, "camera_hz": sim.camera_hz, "physics_hz": sim.physics_hz,
                "config": cfg.name, "seed": sim.seed, "targets": list(targets),
                "perception": sim.perception}
    return SimulationResult("citrus grove", "robust_citrus", outcomes, sim_t, float(sum(walls)), settings, video,
                            sim.camera_hz, keyframes, log, lines,
                            {"episodes": float(sum(walls)), "log": time.perf_counter() - t_log,
                             "total": wall_total})


__all__ = [
    "CANOPY_CENTRE",
    "PERCEPTIONS",
    "START_CAMERA",
    "CitrusSimulation",
    "StopWhenHalted",
    "approach_cameras",
    "approach_perception",
    "approach_stages",
    "run_episode",
    "simulate_citrus",
]
