"""The citrus loop on a 7-DOF redundant arm (Panda-like DH model) versus the free-flying camera.

The seed's Section 7 scene (fruit 1.94 m from the camera) is outside a Panda's 0.855 m reach, so this
comparison uses a scene scaled into the Panda workspace with the same structure: the fruit starts 45 deg off the
optical axis, sways on a 0.4 m stem (``d_c`` = 139 mm, the seed's 140 mm case), the fixed-camera estimate is
biased by the seed's (10, -8, 150) mm scaled by the distance ratio. Both worlds run the same scene, gains and
noise seed, so any difference is the arm's doing: joint velocity limits (Franka datasheet), joint position
limits, damping near singularities and the null-space posture task of
:class:`~harvest_servo.robots.resolved_rate.ResolvedRateSolver`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harvest_servo.analysis.disturbance_bounds import bounding_gammas
from harvest_servo.control.gains import GainTable
from harvest_servo.experiments.mehta2016.cases import RunCase, run_metrics
from harvest_servo.experiments.mehta2016.config import Mehta2016Config
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3
from harvest_servo.robots.panda import panda
from harvest_servo.scenarios.citrus import CitrusTiming, run_citrus
from harvest_servo.stages.records import Command, CommandKind, JointCommand, RobotState
from harvest_servo.worlds.arm_world import ArmCameraWorld, ArmStepInfo, place_arm_for_camera
from harvest_servo.worlds.citrus_world import CitrusScene, CitrusWorld
from harvest_servo.worlds.fruit_motion import PendulumSway

ARM_FRUIT = np.array([0.60, 0.15, 0.50])
ARM_CAM_T0 = np.array([0.30, -0.15, 0.45])
CAM_IN_FLANGE = SE3(np.eye(3), np.array([0.0, 0.0, 0.05]))


def arm_scene_start() -> tuple[np.ndarray, np.ndarray]:
    """Initial CIH pose: optical axis 45 deg (about base z) away from the fruit direction."""
    d = ARM_FRUIT - ARM_CAM_T0
    d = d / np.linalg.norm(d)
    z_axis = exp_so3(np.array([0.0, 0.0, -np.pi / 4])) @ d
    x_axis = np.cross([0.0, 0.0, 1.0], z_axis)
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(z_axis, x_axis)
    return np.stack([x_axis, y_axis, z_axis], 1), ARM_CAM_T0.copy()


class ArmCameraBody:
    """What is true: the arm as the citrus world's camera body (B = 1). It holds the joint rates it is sent and
    integrates them at every physics step; its camera pose is the true one."""

    def __init__(self, arm: ArmCameraWorld) -> None:
        self.arm = arm
        self._qdot = np.zeros(arm.chain.n)

    @property
    def q(self) -> np.ndarray:
        """The joint encoders (exact in this kinematic world)."""
        return self.arm.q

    def camera_pose(self) -> SE3:
        P = self.arm.camera_pose()
        return SE3(P.R[None], P.t[None])

    def apply(self, command: JointCommand) -> None:
        self._qdot = np.asarray(command.velocity, float).reshape(self.arm.chain.n)

    def step(self, dt: float) -> None:
        self.arm.integrate(self._qdot, dt)


class ArmTwistRobot:
    """What the robot believes: its own arm model (chain, hand-eye calibration, resolved-rate solver) fed with the
    encoder readings; a camera twist in, joint rates out (the inverse of (8), DLS with limits). Each tick's solver
    result is kept in ``infos``."""

    def __init__(self, model: ArmCameraWorld) -> None:
        self.model = model
        self.infos: list[ArmStepInfo] = []

    def state(self, world: CitrusWorld, t: float) -> RobotState:
        """The encoders of ``world.body`` (any body with joint positions ``q``: the kinematic arm, a MuJoCo arm)
        through the robot's own model; the IR switch from ``world.proximity()``. A reading beyond a joint's position
        limit (encoder noise, an arm resting on its limit) is clipped into the model's range: the model cannot pose
        the arm outside it, and the solver then treats the joint as at its limit."""
        chain = self.model.chain
        q = np.asarray(world.body.q, float)  # type: ignore[attr-defined]
        self.model.set_q(np.clip(q, chain.q_min, chain.q_max))
        P = self.model.camera_pose()
        return RobotState(SE3(P.R[None], P.t[None]), q=self.model.q, proximity=world.proximity(), time_s=t)

    def command(self, command: Command, state: RobotState, dt: float) -> JointCommand:
        tw = command.twist
        if command.kind is not CommandKind.TWIST or tw is None:
            return JointCommand(velocity=np.zeros(self.model.chain.n))
        res, xi_c, ach_c = self.model.resolve_camera_twist(np.reshape(tw.v, 3), np.reshape(tw.w, 3), dt)
        self.infos.append(ArmStepInfo._make(self.model.q, res.qdot, xi_c, ach_c, xi_c - ach_c,
                                            res.velocity_limited, res.at_position_limit, res.near_singular, False,
                                            res.manipulability, res))
        return JointCommand(velocity=res.qdot)


def arm_comparison(cfg: Mehta2016Config, rng: np.random.Generator, quick: bool = False) -> dict[str, Any]:
    """Robust (bounding gammas) and non-robust runs, free-flying vs Panda, 1 kHz camera."""

    R0, t0 = arm_scene_start()
    stem = 0.4
    motion = PendulumSway(stem)
    bias = (np.array([10.0, -8.0, 150.0]) * 1e-3) * (np.linalg.norm(ARM_FRUIT - t0) / 1.94)
    scene = CitrusScene(ARM_FRUIT[None], (ARM_FRUIT + bias)[None], motion, cfg.fruit, 1.0, cfg.z_d,
                        cfg.pixel_noise_px)
    cam = cfg.cam
    image_radius = float(np.hypot(cam.width, cam.height) / 2)
    r_min = float(np.linalg.norm(ARM_FRUIT - t0) - motion.sweep())
    gb = bounding_gammas(float(motion.max_speed()), cam, cfg.z_d / cfg.gains.alpha, image_radius, r_min,
                         cfg.gains.alpha, 1.0, np.pi / 4)
    chain = panda()
    q0 = place_arm_for_camera(chain, CAM_IN_FLANGE, SE3(R0, t0))
    duration = 3.0 if quick else 6.0
    timing = CitrusTiming(dt=1e-3, controller_period=1e-3, camera_period=1e-3, duration_s=duration)
    out: dict[str, Any] = {"scene": {"fruit_m": ARM_FRUIT.tolist(), "camera_start_m": t0.tolist(),
                                     "stem_m": stem, "d_c_mm": round(float(motion.sweep()) * 1e3, 1),
                                     "q0_rad": q0.tolist(), "gammas": gb._asdict()}, "runs": []}
    traces = {}
    for controller in ("robust", "nonrobust"):
        case = RunCase(controller, "bounding", stem, 1000.0, gb)
        gains = GainTable.stack([cfg.gains.with_gammas(*gb)], [controller == "robust"])
        seed = int(rng.integers(1 << 31))  # the same noise draws for both worlds
        for world_name in ("free", "arm"):
            arm = robot = None
            if world_name == "arm":  # the true arm and the robot's own model of it (identical here)
                arm = ArmCameraBody(ArmCameraWorld(chain, q0, CAM_IN_FLANGE, timing.dt))
                robot = ArmTwistRobot(ArmCameraWorld(chain, q0, CAM_IN_FLANGE, timing.dt))
            tr, _ = run_citrus(scene, cam, gains, cfg.switching, timing, np.random.default_rng(seed),
                               camera_pose0=SE3(R0[None], t0[None]) if arm is None else None, body=arm,
                               robot=robot, limits=cfg.limits, record=True)
            assert tr is not None
            traces[(controller, world_name)] = tr
            m = run_metrics(tr, 0, cfg, case)
            m["world"] = world_name
            if robot is not None:
                infos = robot.infos[:-1]  # the commands the arm executed (the last tick's is never held)
                qd = np.array([i.qdot for i in infos])
                m["velocity_limited_fraction"] = float(np.mean([i.velocity_limited for i in infos]))
                m["position_limit_fraction"] = float(np.mean([i.at_position_limit for i in infos]))
                m["near_singular_fraction"] = float(np.mean([i.near_singular for i in infos]))
                m["mean_twist_error"] = float(np.mean([i.tracking_error for i in infos]))
                m["peak_joint_speed_ratio"] = float(np.max(np.abs(qd) / chain.qdot_max))
            out["runs"].append(m)
    out["_traces"] = traces
    return out
