"""One configured run of the citrus system (Mehta 2016) on the kinematic world: the free-flying hand camera or the
Panda, the robust (or non-robust) rotate-then-translate controller, one trial.

Built from a validated :class:`~harvest_servo.config.schema.RunConfig` by the conversions of
:mod:`harvest_servo.config.presets` (seed units -> SI at load time) onto
:func:`~harvest_servo.scenarios.citrus.citrus_runner`. Cameras: ``cameras.hand`` (the camera in hand; for the free
flyer its extrinsics, in the base frame, are the start pose; for the Panda they are the hand-eye transform in the
end-effector frame and ``robot.start_camera`` is the start pose reached by inverse kinematics) and ``cameras.fixed``
(used when ``estimator.fixed_camera_source`` is ``fixed_camera``). Metrics:
:func:`~harvest_servo.worlds.citrus_metrics.citrus_trace_metrics` (steady window 2 s, depth ball 10 mm, as the
reproduction) plus the initial errors.

The log (:class:`~harvest_servo.logs.runlog.RunLog`) holds every controller tick: ``/tf`` (base -> camera_hand,
base -> fruit_0, base -> link_i for the arm, base -> camera_fixed static), ``/scene/fruit``, the calibrations,
``/camera_hand/detections`` (the measured centroid and the equal-area radius), ``/control/errors`` (e_w (rad), e_v1
(px), e_v2 (m)), ``/control/command`` (the camera twist after safety, m/s and rad/s, camera frame),
``/control/status`` (phase and status) and ``/truth/fruit_in_camera``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.config.load import ConfigKeyError, fault_problems
from harvest_servo.config.presets import (
    camera_section,
    pose_of,
    to_camera,
    to_citrus_scene,
    to_citrus_timing,
    to_limits,
    to_pose,
    to_predictive_gains,
    to_robust_gains,
    to_sway_model,
    to_switching,
)
from harvest_servo.config.schema import RunConfig, fault_models
from harvest_servo.control.predictive_robust import PredictiveRobustController
from harvest_servo.control.rotate_then_translate import RotateThenTranslate, SwitchingConfig
from harvest_servo.experiments.mehta2016.arm import ArmCameraBody, ArmTwistRobot
from harvest_servo.faults.compose import with_faults
from harvest_servo.geometry.se3 import SE3
from harvest_servo.logs.runlog import (
    DetectionSeries,
    FruitSeries,
    RunLog,
    ScalarSeries,
    StatusSeries,
    TransformSeries,
    camera_frame,
)
from harvest_servo.robots.chain import KinematicChain
from harvest_servo.robots.panda import panda
from harvest_servo.runs.result import RunResult
from harvest_servo.safety.acceleration import JointAccelerationLimits
from harvest_servo.safety.collision import ChainCapsules
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.safety.servo_safety import build_safety_stage
from harvest_servo.safety.singularity import camera_jacobian
from harvest_servo.scenarios.citrus import citrus_runner
from harvest_servo.stages.controller import Controller
from harvest_servo.stages.recorder import Recorder, with_tap
from harvest_servo.stages.records import Command, JointCommand, Phase, RobotState, Status
from harvest_servo.worlds.arm_world import ArmCameraWorld, place_arm_for_camera
from harvest_servo.worlds.citrus_collision import CitrusSceneDistance, camera_sphere, obstacle_capsules
from harvest_servo.worlds.citrus_metrics import citrus_trace_metrics
from harvest_servo.worlds.citrus_recorder import CitrusTraceRecorder, Trace
from harvest_servo.worlds.citrus_world import CitrusWorld

#: config camera name -> the citrus runner's camera stage name
CITRUS_CAMERA_STAGES = {"hand": "cih", "fixed": "fixed"}
STEADY_WINDOW_S = 2.0
DEPTH_BALL_M = 0.01
CITRUS_COLOR = (1.0, 0.55, 0.0, 1.0)


class CitrusLogRecorder(CitrusTraceRecorder):
    """The citrus trace plus what the log needs beyond it: the full camera rotation, the measured centroid and
    area, and the arm's joints (every tick)."""

    def __init__(self, cam: Any, capacity: int) -> None:
        super().__init__(cam, 1, capacity)
        self.R: list[np.ndarray] = []
        self.image_px: list[np.ndarray] = []
        self.image_valid: list[bool] = []
        self.q: list[np.ndarray] = []

    def record(self, t: float, world: CitrusWorld, robot: RobotState, estimate: Any, command: Command,
               joint_command: JointCommand) -> None:
        super().record(t, world, robot, estimate, command, joint_command)
        self.R.append(np.array(world.truth().camera_pose.R[0]))
        self.image_px.append(np.array(np.reshape(estimate.image_px, (-1, 2))[0]))
        self.image_valid.append(bool(np.reshape(estimate.image_valid, -1)[0]))
        body = world.body
        if isinstance(body, ArmCameraBody):
            self.q.append(np.array(body.q))


def _arm_chain(cfg: RunConfig) -> KinematicChain:
    """The Panda model the robot uses: position limits narrowed by ``robot.joint_margin_rad``, speed limits scaled
    by ``robot.joint_speed_scale``."""
    chain = panda()
    m, s = cfg.robot.joint_margin_rad, cfg.robot.joint_speed_scale
    if m == 0.0 and s == 1.0:
        return chain
    if np.any(chain.q_max - chain.q_min <= 2 * m):
        raise ConfigKeyError([("robot.joint_margin_rad", f"= {m:g} leaves no joint range; must be < "
                                                         f"{float(np.min(chain.q_max - chain.q_min)) / 2:.3f}")])
    return dataclasses.replace(chain, q_min=chain.q_min + m, q_max=chain.q_max - m, qdot_max=chain.qdot_max * s)


def citrus_log(cfg: RunConfig, trace: Trace, rec: CitrusLogRecorder, chain: KinematicChain | None,
               cam_in_flange: SE3 | None) -> RunLog:
    """The run log of one citrus trial (see the module docstring for the topics)."""
    t = trace.t
    R = np.array(rec.R)
    tf = [TransformSeries("base", camera_frame("hand"), t, SE3(R, trace.cam_t[:, 0])),
          TransformSeries("base", "fruit_0", t, SE3(np.broadcast_to(np.eye(3), (t.size, 3, 3)).copy(),
                                                    trace.fruit_b[:, 0]))]
    cams = {"hand": to_camera(cfg, "hand")}
    if "fixed" in cfg.cameras:
        cams["fixed"] = to_camera(cfg, "fixed")
        if cfg.estimator.fixed_camera_source == "fixed_camera":
            P = to_pose(cfg, "fixed")
            tf.append(TransformSeries("base", camera_frame("fixed"), t[:1], SE3(P.R[None], P.t[None]), static=True))
    if chain is not None and rec.q:
        Q = np.array(rec.q)
        poses = [chain.link_poses(q) for q in Q]
        for i in range(len(poses[0])):
            Rl = np.array([p[i].R for p in poses])
            tl = np.array([p[i].t for p in poses])
            tf.append(TransformSeries("base", f"link_{i + 1}", t, SE3(Rl, tl)))
        if cam_in_flange is not None:
            tf.append(TransformSeries(f"link_{len(poses[0])}", "flange_camera_mount", t[:1],
                                      SE3(cam_in_flange.R[None], cam_in_flange.t[None]), static=True))
    f = cfg.world.fruit
    fruit = FruitSeries("base", t, trace.fruit_b[:, :1], np.array([[f.d_ox_mm, f.d_ox_mm, f.d_oy_mm]]) / 1000.0,
                        [0], np.array([CITRUS_COLOR]))
    px = np.array(rec.image_px)
    valid = np.array(rec.image_valid)
    area = np.asarray(trace.area_px2[:, 0], float)
    with np.errstate(invalid="ignore"):
        radius = np.sqrt(area / np.pi)
    dets = [[(float(px[k, 0]), float(px[k, 1]), float(radius[k]) if np.isfinite(radius[k]) else 0.0, "citrus")]
            if valid[k] else [] for k in range(t.size)]
    e_w = trace.e_w[:, 0]
    e_v1 = trace.e_v1[:, 0]
    v, w = trace.v_c[:, 0], trace.w_c[:, 0]
    X_true_z = trace.z_true[:, 0]
    scalars = [
        ScalarSeries("/control/errors", t, {
            "e_w_x": e_w[:, 0], "e_w_y": e_w[:, 1], "e_w_z": e_w[:, 2], "e_w_norm": np.linalg.norm(e_w, axis=-1),
            "e_v1_u": e_v1[:, 0], "e_v1_v": e_v1[:, 1], "e_v2": trace.e_v2[:, 0]},
            {"e_w_x": "rad", "e_w_y": "rad", "e_w_z": "rad", "e_w_norm": "rad", "e_v1_u": "px", "e_v1_v": "px",
             "e_v2": "m"}, "rotation error (12), image error e_v1 and depth error e_v2 of (20)+(23)"),
        ScalarSeries("/control/command", t, {
            "v_x": v[:, 0], "v_y": v[:, 1], "v_z": v[:, 2], "w_x": w[:, 0], "w_y": w[:, 1], "w_z": w[:, 2],
            "v_norm": np.linalg.norm(v, axis=-1), "w_norm": np.linalg.norm(w, axis=-1)},
            {"v_x": "m/s", "v_y": "m/s", "v_z": "m/s", "w_x": "rad/s", "w_y": "rad/s", "w_z": "rad/s",
             "v_norm": "m/s", "w_norm": "rad/s"}, "camera twist after the safety stage, hand-camera frame"),
        ScalarSeries("/truth/fruit_in_camera", t, {
            "u": trace.p_true[:, 0, 0], "v": trace.p_true[:, 0, 1], "z": X_true_z,
            "lateral": trace.lateral_true[:, 0], "area": area},
            {"u": "px", "v": "px", "z": "m", "lateral": "m", "area": "px^2"},
            "noise-free image of the true fruit centre, its depth and distance from the optical axis; the "
            "measured silhouette area"),
    ]
    statuses = [StatusSeries("/control/status", t, {
        "phase": (Phase, [Phase(int(x)) for x in trace.phase[:, 0]]),
        "status": (Status, [Status(int(x)) for x in trace.status[:, 0]])},
        "rotate-then-translate phase and the command's status")]
    return RunLog(cfg.name, tf, cams, scalars, statuses, fruit, [DetectionSeries("hand", t, dets)],
                  {"world": cfg.world.kind, "controller": cfg.controller.kind, "robot": cfg.robot.kind,
                   "seed": str(cfg.seed)})


def citrus_controller(cfg: RunConfig, cam: PinholeCamera, switching: SwitchingConfig, batch: int,
                      limits: TwistLimits, *, eth_camera: PinholeCamera | None = None) -> Controller:
    """The law ``cfg.controller.kind`` names on a citrus hand camera ``cam``, for the kinematic runs and the MuJoCo
    grove alike: the seed's rotate-then-translate with ``controller.gains`` (robust / non-robust); ours
    (``predictive_robust``: ``controller.predictive``, the sway model of ``world.motion``); the classic baselines on
    the fruit (``fruit_ibvs`` / ``fruit_pbvs``: ``controller.ibvs``'s gain — ``adaptive`` if set, else ``lambda_`` —
    and interaction matrix, ``alpha`` of ``controller.gains``); Wang's discrete dual-camera IBVS on the free flyer
    (``dual_camera_citrus``: ``controller.ibvs``'s gain and iteration cap, ``eth_camera`` as the virtual ETH camera,
    moving at ours' approach bound ``controller.predictive.v_approach_max_m_s`` within ``limits.v_max``, so that the
    benchmark compares the strategies on the same robot)."""
    kind = cfg.controller.kind
    if kind in ("robust_citrus", "nonrobust_citrus"):
        return RotateThenTranslate(cam, to_robust_gains(cfg), switching, batch)
    if kind == "predictive_robust":  # ours: the same stages, our controller in place of (12)+(20)+(23)
        return PredictiveRobustController(cam, to_predictive_gains(cfg), switching, batch, model=to_sway_model(cfg),
                                          limits=limits)
    ib = cfg.controller.ibvs
    alpha = cfg.controller.gains.alpha
    if kind in ("fruit_ibvs", "fruit_pbvs"):
        from harvest_servo.control.fruit_ibvs import FruitIbvs, FruitIbvsGains
        from harvest_servo.control.fruit_pbvs import FruitPbvs, FruitPbvsGains

        gain = tuple(ib.adaptive) if ib.adaptive is not None else ib.lambda_
        if kind == "fruit_ibvs":
            return FruitIbvs(cam, FruitIbvsGains(gain, ib.interaction, alpha), switching, batch, limits=limits)
        return FruitPbvs(cam, FruitPbvsGains(gain, alpha), switching, batch, limits=limits)
    if kind == "dual_camera_citrus":
        from harvest_servo.control.dual_camera_citrus import DualCameraCitrus, DualCameraCitrusConfig
        from harvest_servo.control.dual_camera_ibvs import DualCameraIbvsConfig

        speed = min(cfg.controller.predictive.v_approach_max_m_s, limits.v_max)
        dc = DualCameraCitrusConfig(DualCameraIbvsConfig(gain=ib.dual_camera_gain),
                                    max_iterations=ib.dual_camera_max_iterations, speed_m_s=speed)
        return DualCameraCitrus(cam, dc, switching, batch, eth_camera=eth_camera, alpha=alpha, limits=limits)
    raise ConfigKeyError([("controller.kind", f"{kind!r} is not a citrus controller")])


def _scene_distance(cfg: RunConfig, arm_body: Any) -> CitrusSceneDistance | None:
    """The collision rule's distance provider when ``safety.collision_decelerate_m`` is set: the fruit's stem and
    ``world.obstacles`` against the camera sphere (free flyer) or the Panda's link capsules plus the camera sphere,
    radii of ``world.collision_geometry`` (mm -> m); bound to the world the runner steps once it exists."""
    if cfg.safety.collision_decelerate_m is None:
        return None
    g = cfg.world.collision_geometry
    sphere = camera_sphere(g.camera_radius_mm / 1000.0)
    robot: Any = sphere if arm_body is None else ChainCapsules(arm_body.arm.chain, g.link_radius_mm / 1000.0, sphere)
    return CitrusSceneDistance(None, robot, obstacle_capsules(cfg.world.obstacles), g.stem_radius_mm / 1000.0,
                               g.cutoff_mm / 1000.0)


def citrus_faults(cfg: RunConfig) -> tuple[Any, ...]:
    """The fault models of ``cfg.faults`` for the citrus runner (:mod:`harvest_servo.faults`); a fault that cannot
    act in this world raises :class:`ConfigKeyError` naming ``faults[i].kind`` (or ``faults[i].camera``)."""
    problems = fault_problems(cfg)
    if problems:
        raise ConfigKeyError(problems)
    return fault_models(cfg, CITRUS_CAMERA_STAGES)


def run_citrus_config(cfg: RunConfig, *, log: bool = True, progress: bool = False,
                      tap: Recorder | None = None) -> RunResult:
    """One closed-loop run of ``cfg`` (world ``citrus_kinematic``); the noise draws from ``default_rng(cfg.seed)``.

    ``log=False`` keeps no time series beyond what the metrics need (a sweep's trial); ``tap`` sees every tick too."""
    cam = to_camera(cfg, "hand")
    gains = to_robust_gains(cfg)
    switching = to_switching(cfg)
    timing = to_citrus_timing(cfg, "hand")
    scene = to_citrus_scene(cfg, "hand")
    limits = to_limits(cfg)
    fixed = None
    if cfg.estimator.fixed_camera_source == "fixed_camera":
        camera_section(cfg, "fixed")
        fixed = (to_camera(cfg, "fixed"), to_pose(cfg, "fixed"))
    tm = timing.runner_timing()
    ticks = tm.steps // tm.steps_per_tick + 1
    rec = CitrusLogRecorder(cam, ticks) if log else CitrusTraceRecorder(cam, 1, ticks)
    chain = cam_in_flange = None
    kw: dict[str, Any] = {}
    if cfg.robot.kind == "panda":
        ext = camera_section(cfg, "hand").extrinsics
        if ext.frame != "end_effector":
            raise ConfigKeyError([("cameras.hand.extrinsics.frame", "must be 'end_effector' on the panda (the "
                                                                    "hand-eye transform); the start pose is "
                                                                    "robot.start_camera")])
        cam_in_flange = to_pose(cfg, "hand")
        true_chain = panda()
        chain = _arm_chain(cfg)
        q0 = place_arm_for_camera(true_chain, cam_in_flange, pose_of(cfg.robot.start_camera))
        kw["body"] = ArmCameraBody(ArmCameraWorld(true_chain, q0, cam_in_flange, timing.dt))
        robot = ArmTwistRobot(ArmCameraWorld(chain, q0, cam_in_flange, timing.dt))
        kw["robot"] = robot
    else:
        ext = camera_section(cfg, "hand").extrinsics
        if ext.frame != "base":
            raise ConfigKeyError([("cameras.hand.extrinsics.frame", "must be 'base' on the free flyer (the start "
                                                                    "pose of the camera)")])
        P = to_pose(cfg, "hand")
        kw["camera_pose0"] = SE3(P.R[None], P.t[None])
    controller = citrus_controller(cfg, cam, switching, scene.batch, limits,
                                   eth_camera=to_camera(cfg, "fixed") if "fixed" in cfg.cameras else None)
    distance = _scene_distance(cfg, kw.get("body"))
    joint_accel = None
    if cfg.safety.joint_accel_max_rad_s2 is not None:
        if chain is None:
            raise ConfigKeyError([("safety.joint_accel_max_rad_s2", "is set but the free flyer has no joints; "
                                                                    "unset it or use robot.kind = panda")])
        joint_accel = JointAccelerationLimits(np.full(chain.n, float(cfg.safety.joint_accel_max_rad_s2)))
    safety = build_safety_stage(limits, cfg.safety, jacobian=None if chain is None
                                else camera_jacobian(chain, cam_in_flange), distance=distance,
                                joint_acceleration=joint_accel)
    runner = citrus_runner(scene, cam, gains, switching, timing, limits=limits, fixed_camera=fixed,
                           recorder=with_tap(rec, tap),
                           depth_range_m=tuple(cfg.estimator.depth_range_m), controller=controller, safety=safety,
                           **kw)
    runner = with_faults(runner, citrus_faults(cfg), cfg.seed)
    if distance is not None:  # the world the runner steps (a fault, a gust, may have replaced the scenario's)
        distance.bind(runner.world)
    summary = runner.run(np.random.default_rng(cfg.seed), progress=progress)
    trace = summary.record
    m: dict[str, Any] = {"world": cfg.world.kind, "robot": cfg.robot.kind, "controller": cfg.controller.kind,
                         "seed": cfg.seed, "duration_s": float(trace.t[-1])}
    if cfg.faults:
        m["faults"] = ",".join(f.kind for f in cfg.faults)
    m.update(citrus_trace_metrics(trace, 0, cam, switching.z_d, float(np.max(gains.alpha)), scene.fruit.radius,
                                  STEADY_WINDOW_S, DEPTH_BALL_M))
    m["initial_image_error_px"] = float(np.linalg.norm(trace.p_true[0, 0] - cam.principal_point))
    m["initial_depth_m"] = float(trace.z_true[0, 0])
    if isinstance(kw.get("robot"), ArmTwistRobot):
        infos = kw["robot"].infos[:-1]
        if infos:
            m["velocity_limited_fraction"] = float(np.mean([i.velocity_limited for i in infos]))
            m["position_limit_fraction"] = float(np.mean([i.at_position_limit for i in infos]))
            m["near_singular_fraction"] = float(np.mean([i.near_singular for i in infos]))
    runlog = citrus_log(cfg, trace, rec, chain, cam_in_flange) if isinstance(rec, CitrusLogRecorder) else None
    figures = {"errors.png": lambda path: _errors_figure(path, trace, cam, switching.z_d)} if log else {}
    if m["reached"]:
        what = f"The camera reached the fruit (IR proximity condition) at t = {m['t_depth_s']:.3f} s"
    else:
        what = f"The camera did not reach the fruit in {m['duration_s']:g} s"
    lines = (f"{what}; steady image RMS {m['steady_rms_px']:.2f} px over the last {STEADY_WINDOW_S:g} s, final "
             f"depth error {m['final_depth_error_mm']:.1f} mm.",)
    return RunResult(cfg, m, runlog, figures, lines)


def _errors_figure(path: Path, trace: Trace, cam: Any, z_d: float) -> None:
    from harvest_servo.report.plotting import plt, save

    t = trace.t
    fig, ax = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    ax[0].plot(t, np.linalg.norm(trace.e_w[:, 0], axis=-1), lw=0.9)
    ax[0].set_ylabel("|e_w| (rad)")
    n = np.linalg.norm(trace.p_true[:, 0] - cam.principal_point, axis=-1)
    ax[1].plot(t, n, lw=0.9)
    ax[1].set_ylabel("|p - p_d| true (px)")
    ax[2].plot(t, trace.z_true[:, 0] * 1e3, lw=0.9, label="z true")
    ax[2].axhline(z_d * 1e3, color="k", ls="--", lw=0.8, label="z_d")
    ax[2].set_ylabel("depth (mm)")
    ax[2].set_xlabel("t (s)")
    ax[2].legend(fontsize=7)
    fig.suptitle("citrus run: rotation error, true image error, depth")
    save(fig, path)


__all__ = ["CITRUS_CAMERA_STAGES", "CitrusLogRecorder", "citrus_faults", "citrus_log", "run_citrus_config"]
