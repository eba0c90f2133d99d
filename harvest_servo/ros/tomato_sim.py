"""``harvest-servo ros sim CONFIG`` for a tomato configuration: the ROS-free
:class:`~harvest_servo.node.tomato_sim.SyntheticTomatoSim` (the kinematic tomato world of Wang et al.: the true SCARA
with its dislocation sources, one ripe tomato and an unripe one) on ROS 1.

Publishes at the cameras' rate: ``/camera_eth/image_raw`` (rgb8 / bgr8), ``/camera_eth/depth/image_raw`` (aligned to
it, same stamp; ``16UC1`` mm by default, or ``32FC1`` m), ``/camera_eth/camera_info``,
``/camera_eth/depth/camera_info``, ``/camera_eih/image_raw``, ``/camera_eih/camera_info``; at
:data:`JOINT_STATE_HZ`: ``/joint_states`` (``scara_lift`` m, ``scara_q1..q3`` rad: the true joint outputs, the ramp's
joints during a move), tf ``base -> camera_eih`` (the true EIH pose), ``base -> gripper``; tf static
``base -> camera_eth`` (the true ETH pose), ``base -> tomato``; ``/sim/truth`` (``diagnostic_msgs``: the target's EIH
image error (px), the law's threshold (px), setpoints applied, moving, cameras stopped).
Subscribes ``/harvest_servo/joint_command`` (``sensor_msgs/JointState``; positions by name, or in that order when
unnamed) and applies each as a joint-space ramp towards the setpoint that the true drives realise at its end.
Options: ``stop_cameras_after_s`` (the cameras stop, for the halt test), ``duration_s``, ``joint_speed_scale``
(a slower arm: a move that outlasts the staleness timeout).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harvest_servo.config.schema import RunConfig
from harvest_servo.errors import InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.logs.runlog import camera_frame
from harvest_servo.node.configs import tomato_sim_placement
from harvest_servo.node.tomato_sim import JOINT_NAMES, SyntheticTomatoSim
from harvest_servo.ros.common import BASE_FRAME, RosSimBase
from harvest_servo.ros.convert import pose_to_transform, require_ros
from harvest_servo.ros.tomato_node import JOINT_COMMAND_TOPIC, JOINT_STATES_TOPIC

PHYSICS_HZ = 300.0
JOINT_STATE_HZ = 60.0
DEPTH_ENCODINGS = ("16UC1", "32FC1")
SIM_JOINT_SPEED = (0.2, 1.5, 1.5, 1.5)  # m/s, rad/s (SyntheticTomatoSim's default)


def command_positions(names: Any, position: Any) -> np.ndarray | None:
    """``[d, q1, q2, q3]`` of a JointState command (by name, or the first four when unnamed); None if unusable."""
    pos = np.asarray(position, float).reshape(-1)
    names = list(names)
    if names:
        if not set(JOINT_NAMES) <= set(names) or len(names) != pos.size:
            return None
        pos = np.array([pos[names.index(n)] for n in JOINT_NAMES], float)
    if pos.shape != (4,) or not np.all(np.isfinite(pos)):
        return None
    return pos


class RosTomatoSim(RosSimBase):
    """The tomato simulator node; :meth:`spin` runs until SIGINT, roscore goes away or ``duration_s``."""

    def __init__(self, cfg: RunConfig, *, stop_cameras_after_s: float | None = None,
                 duration_s: float | None = None, image_encoding: str = "rgb8", depth: bool = True,
                 depth_encoding: str = "16UC1", joint_speed_scale: float = 1.0) -> None:
        require_ros()
        if depth_encoding not in DEPTH_ENCODINGS:
            raise InvalidParameterError(f"depth_encoding = {depth_encoding!r} is not one of {list(DEPTH_ENCODINGS)}")
        if not 0.0 < joint_speed_scale <= 100.0:
            raise InvalidParameterError(f"joint_speed_scale = {joint_speed_scale} is outside the valid range (0, 100]")
        from sensor_msgs.msg import JointState

        rospy = self._init_sim(stop_cameras_after_s, duration_s, image_encoding, depth)
        speed = tuple(float(s) * joint_speed_scale for s in SIM_JOINT_SPEED)
        self.sim = SyntheticTomatoSim(tomato_sim_placement(cfg), joint_speed=speed)  # type: ignore[arg-type]
        self.threshold_px = float(self.sim.placement.controller.law.config.threshold_px) \
            if hasattr(self.sim.placement.controller, "law") else float("nan")
        self.depth_encoding = depth_encoding
        self.camera_hz = float(min(cfg.cameras["eth"].rate_hz, cfg.cameras["eih"].rate_hz))
        self._camera_publishers(self.sim.CAMERAS, ("eth",), depth_info=True)
        self.pub_joints = rospy.Publisher(JOINT_STATES_TOPIC, JointState, queue_size=10)
        self.sub = rospy.Subscriber(JOINT_COMMAND_TOPIC, JointState, self._on_command, queue_size=10)
        self.commands = 0
        self.rejected = 0

    def _on_command(self, msg: Any) -> None:
        q = command_positions(msg.name, msg.position)
        if q is None:
            self.rejected += 1
            self.rospy.logwarn_throttle(5.0, f"{JOINT_COMMAND_TOPIC}: names {list(msg.name)} / positions "
                                             f"{list(msg.position)} are not a finite {list(JOINT_NAMES)}; ignored")
            return
        self.commands += 1
        self.sim.command(q)

    def _publish_joints(self, stamp: float) -> None:
        sim = self.sim
        js = self.JointState()
        js.header.stamp = self.rospy.Time.from_sec(stamp)
        js.name = list(JOINT_NAMES)
        js.position = [float(x) for x in sim.joint_state()]
        self.pub_joints.publish(js)
        g = np.asarray(sim.world.arm.pose().position, float).reshape(3)
        self.tf.sendTransform([pose_to_transform(sim.camera_pose("eih"), BASE_FRAME, camera_frame("eih"), stamp),
                               pose_to_transform(SE3(np.eye(3), g), BASE_FRAME, "gripper", stamp)])

    def _publish_cameras(self, stamp: float) -> None:
        if self.cameras_stopped:
            return
        sim = self.sim
        for c in sim.CAMERAS:
            rgb, depth = sim.render(c)
            self._publish_camera(c, sim.models[c], camera_frame(c), stamp, rgb, depth, self.depth_encoding)

    def _publish_truth(self, stamp: float) -> None:
        tr = self.sim.truth()
        self._publish_truth_values(stamp, "harvest_servo: sim truth", "tomato", {
            "t_s": f"{tr.t_s:.4f}", "eih_error_px": f"{tr.eih_error_px:.3f}", "threshold_px": f"{self.threshold_px:g}",
            "gripper_m": ",".join(f"{x:.5f}" for x in tr.gripper_m), "setpoints_applied": str(tr.setpoints),
            "commands_received": str(self.commands), "commands_rejected": str(self.rejected),
            "moving": str(self.sim.moving), "cameras_stopped": str(self.cameras_stopped)})

    def spin(self) -> int:
        sim = self.sim
        tgt = sim.scene.by_id(sim.scene.intended_target)
        now = self.rospy.Time.now().to_sec()
        self.static_tf.sendTransform([
            pose_to_transform(sim.camera_pose("eth"), BASE_FRAME, camera_frame("eth"), now),
            pose_to_transform(SE3(np.eye(3), np.asarray(tgt.centre, float)), BASE_FRAME, "tomato", now)])
        dt = 1.0 / PHYSICS_HZ
        per_frame = max(1, round(PHYSICS_HZ / self.camera_hz))
        per_joint = max(1, round(PHYSICS_HZ / JOINT_STATE_HZ))

        def step(k: int, stamp: float) -> None:
            if k % per_joint == 0:
                self._publish_joints(stamp)
            if k % per_frame == 0:
                self._publish_cameras(stamp)
                self._publish_truth(stamp)
            sim.step(dt)

        return self._run_realtime(dt, lambda: sim.t, step)


__all__ = ["DEPTH_ENCODINGS", "JOINT_STATE_HZ", "PHYSICS_HZ", "RosTomatoSim", "command_positions"]
