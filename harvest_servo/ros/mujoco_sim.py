"""``harvest-servo ros sim CONFIG --world mujoco``: the MuJoCo citrus world on ROS 1
(:class:`~harvest_servo.worlds.mj.citrus_world.MjCitrusWorld`: the grove with its wind, a Panda with the hand camera,
the fixed camera), the twist applied through the robot's own arm model
(:class:`~harvest_servo.experiments.mehta2016.arm.ArmTwistRobot`: resolved rate, DLS with the joint limits) as in
:mod:`harvest_servo.runs.simulate_citrus` (the arm placed by ``place_arm_for_camera`` at ``START_CAMERA``).

Publishes at :data:`CAMERA_HZ` (rendered by :class:`~harvest_servo.worlds.mj.camera_stage.MjCamera`; offscreen
OpenGL: EGL / OSMesa) for each camera ``c`` in (hand, fixed): ``/camera_c/image_raw`` (rgb8 / bgr8),
``/camera_c/depth/image_raw`` (32FC1, m), ``/camera_c/camera_info``; ``/joint_states`` (the Panda's seven joints,
rad); tf ``base -> camera_hand`` (the true optical pose), ``base -> fruit`` (the target fruit's centre, swaying),
``base -> camera_fixed`` (static); ``/sim/truth`` (the target's hand-image error (px) and depth (m), the camera's
position and optical axis (base frame), twists received).
Subscribes ``/harvest_servo/cmd_twist`` (``geometry_msgs/TwistStamped`` in frame
``camera_hand``; Mehta 2016 (12), (20), (23)): held for ``safety.timeout_s`` of sim time, then zero joint rates.
Physics at :data:`PHYSICS_HZ` (a multiple of the camera rate), real time when the machine keeps up.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harvest_servo.config.presets import to_camera
from harvest_servo.config.schema import RunConfig
from harvest_servo.errors import ConfigurationError
from harvest_servo.experiments.mehta2016.arm import ArmTwistRobot
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.twist import Twist
from harvest_servo.logs.runlog import camera_frame
from harvest_servo.robots.panda import panda
from harvest_servo.ros.common import BASE_FRAME, RosSimBase
from harvest_servo.ros.convert import pose_to_transform, require_ros, twist_from_msg
from harvest_servo.ros.node import TWIST_TOPIC
from harvest_servo.stages.records import Command, CommandKind, JointCommand, Status
from harvest_servo.worlds.arm_world import ArmCameraWorld, place_arm_for_camera

CAMERA_HZ = 30.0
PHYSICS_HZ = 600.0
CAMERAS = ("hand", "fixed")


def mujoco_missing() -> str | None:
    """Why the MuJoCo world cannot render here (``None`` when it can)."""
    try:
        from harvest_servo.worlds.mj.render import gl_backend

        gl_backend()
    except Exception as exc:  # ImportError (no mujoco), RenderingUnavailableError
        return f"{type(exc).__name__}: {exc}"
    return None


def pose_of(P: SE3) -> SE3:
    """A batch-1 pose as a single one."""
    return SE3(np.asarray(P.R, float).reshape(3, 3), np.asarray(P.t, float).reshape(3))


class RosMujocoCitrusSim(RosSimBase):
    """The MuJoCo citrus world node; :meth:`spin` runs until SIGINT, roscore goes away or ``duration_s``."""

    def __init__(self, cfg: RunConfig, *, stop_cameras_after_s: float | None = None,
                 duration_s: float | None = None, image_encoding: str = "rgb8", depth: bool = True,
                 wind: bool = True, target: int = 0) -> None:
        require_ros()
        why = mujoco_missing()
        if why is not None:
            raise ConfigurationError(f"--world mujoco needs MuJoCo offscreen rendering: {why}")
        from geometry_msgs.msg import TwistStamped
        from sensor_msgs.msg import JointState

        from harvest_servo.runs.simulate_citrus import START_CAMERA
        from harvest_servo.worlds.mj.arm import PANDA_CAM_IN_FLANGE
        from harvest_servo.worlds.mj.camera_stage import MjCamera
        from harvest_servo.worlds.mj.citrus_world import MjCitrusSetup, MjCitrusWorld

        rospy = self._init_sim(stop_cameras_after_s, duration_s, image_encoding, depth)
        self.setup = MjCitrusSetup(hand_camera=to_camera(cfg, "hand"), fixed_camera=to_camera(cfg, "fixed"),
                                   physics_dt=1.0 / PHYSICS_HZ, z_prox=cfg.controller.switching.z_d_mm / 1000.0)
        self.period = 1.0 / CAMERA_HZ
        q0 = place_arm_for_camera(panda(), PANDA_CAM_IN_FLANGE, START_CAMERA)
        self.world = MjCitrusWorld(self.setup, target, q0, wind=wind)
        self.robot = ArmTwistRobot(ArmCameraWorld(panda(), q0, PANDA_CAM_IN_FLANGE, self.period))
        self.cams = {
            "hand": MjCamera(self.setup.hand_camera, "panda_hand_camera", period_s=self.period, name="hand",
                             rgb=True, depth=depth, visible_fraction=False),
            "fixed": MjCamera(self.setup.fixed_camera, "fixed_camera", period_s=self.period, name="fixed",
                              rgb=True, depth=depth, visible_fraction=False)}
        self.rng = np.random.default_rng(cfg.seed)
        self.world.reset(self.rng)
        self.timeout_s = float(cfg.safety.timeout_s)
        self._camera_publishers(CAMERAS, CAMERAS)
        self.pub_joints = rospy.Publisher("/joint_states", JointState, queue_size=2)
        self.joint_names = list(self.world.arm_info.joint_names)
        self._twist: tuple[np.ndarray, np.ndarray] | None = None
        self._twist_t = float("-inf")
        self.twists = 0
        self.sub = rospy.Subscriber(TWIST_TOPIC, TwistStamped, self._on_twist, queue_size=10)

    def _on_twist(self, msg: Any) -> None:
        v, w, frame, _ = twist_from_msg(msg)
        if not self._check_twist_frame(TWIST_TOPIC, frame, camera_frame("hand")):
            return
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(w))):
            return
        self.twists += 1
        self._twist, self._twist_t = (np.asarray(v, float), np.asarray(w, float)), self.world.time_s

    def _apply(self) -> None:
        """The held twist through the arm model (zero joint rates once it is older than the timeout)."""
        t = self.world.time_s
        tw = self._twist
        if tw is None or t - self._twist_t > self.timeout_s:
            self.world.apply(JointCommand(velocity=np.zeros(len(self.joint_names))))
            return
        state = self.robot.state(self.world, t)  # type: ignore[arg-type]
        cmd = Command(CommandKind.TWIST, np.array([int(Status.OK)]),
                      twist=Twist(tw[0][None], tw[1][None], camera_frame("hand")))
        self.world.apply(self.robot.command(cmd, state, self.period))

    def _publish(self, stamp: float) -> None:
        w = self.world
        tr = w.truth()
        cam_pose = pose_of(tr.camera_pose)
        fruit = np.asarray(tr.fruit_b, float).reshape(-1, 3)[0]
        self.tf.sendTransform([pose_to_transform(cam_pose, BASE_FRAME, camera_frame("hand"), stamp),
                               pose_to_transform(SE3(np.eye(3), fruit), BASE_FRAME, "fruit", stamp)])
        js = self.JointState()
        js.header.stamp = self.rospy.Time.from_sec(stamp)
        js.name = self.joint_names
        js.position = [float(x) for x in np.asarray(w.body.q, float).reshape(-1)]
        self.pub_joints.publish(js)
        if not self.cameras_stopped:
            for c in CAMERAS:
                fr = self.cams[c].capture(w, w.time_s, self.rng)
                self._publish_camera(c, self.cams[c].model, camera_frame(c), stamp, np.asarray(fr.image),
                                     None if fr.depth is None else np.asarray(fr.depth))
        x = cam_pose.apply_inverse(fruit)
        hand = self.setup.hand_camera
        err = float(np.hypot(hand.fx * x[0] / x[2], hand.fy * x[1] / x[2])) if x[2] > 0 else float("inf")
        self._publish_truth(stamp, {"t_s": f"{w.time_s:.4f}", "depth_m": f"{float(x[2]):.5f}",
                                    "image_error_px": f"{err:.3f}",
                                    "camera_m": ",".join(f"{float(c):.5f}" for c in cam_pose.t),
                                    "camera_axis": ",".join(f"{float(c):.5f}" for c in cam_pose.R[:, 2]),
                                    "twists_received": str(self.twists),
                                    "cameras_stopped": str(self.cameras_stopped)})

    def _publish_truth(self, stamp: float, values: dict[str, str]) -> None:
        self._publish_truth_values(stamp, "harvest_servo: sim truth (mujoco)", "mujoco citrus", values)

    def spin(self) -> int:
        self.static_tf.sendTransform(pose_to_transform(self.setup.fixed_pose, BASE_FRAME, camera_frame("fixed"),
                                                       self.rospy.Time.now().to_sec()))

        def step(_k: int, stamp: float) -> None:
            self._publish(stamp)
            self._apply()
            self.world.step(self.period)

        try:
            return self._run_realtime(self.period, lambda: self.world.time_s, step)
        finally:
            for c in self.cams.values():
                c.close()


__all__ = ["CAMERAS", "CAMERA_HZ", "PHYSICS_HZ", "RosMujocoCitrusSim", "mujoco_missing"]
