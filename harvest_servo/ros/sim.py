"""``harvest-servo ros sim CONFIG``: the simulator on the other end of the wire, the ROS-free
:class:`~harvest_servo.node.synthetic.SyntheticCitrusSim` (free-flying hand camera, fixed camera, one fruit) on ROS 1.

Publishes for each camera ``c`` in (hand, fixed): ``/camera_c/image_raw`` (rgb8), ``/camera_c/depth/image_raw``
(32FC1, m), ``/camera_c/camera_info``; ``/joint_states`` (the free flyer's six virtual joints: camera position (m)
and rotation vector (rad) in the base frame); tf ``base -> camera_hand`` (every frame), ``base -> camera_fixed``
(static), ``base -> fruit``; ``/sim/truth`` (``diagnostic_msgs/DiagnosticArray``: true depth, image error, reached).
Subscribes ``/harvest_servo/cmd_twist`` (``geometry_msgs/TwistStamped`` in frame ``camera_hand``; the camera twist
of Mehta 2016 (12), (20), (23)) and applies it, with the velocity interface's own timeout (``safety.timeout_s``).
Options: ``stop_cameras_after_s`` (the cameras stop publishing, for the halt test), ``duration_s``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harvest_servo.config.schema import RunConfig
from harvest_servo.geometry.so3 import log_so3
from harvest_servo.logs.runlog import camera_frame
from harvest_servo.node.synthetic import SyntheticCitrusSim
from harvest_servo.ros.common import BASE_FRAME, TRUTH_TOPIC, RosSimBase
from harvest_servo.ros.convert import pose_to_transform, require_ros, twist_from_msg
from harvest_servo.ros.node import TWIST_TOPIC

PHYSICS_HZ = 300.0
JOINTS = ("cam_x", "cam_y", "cam_z", "cam_rx", "cam_ry", "cam_rz")


class RosCitrusSim(RosSimBase):
    """The simulator node; :meth:`spin` runs until SIGINT, roscore goes away or ``duration_s``."""

    def __init__(self, cfg: RunConfig, *, stop_cameras_after_s: float | None = None,
                 duration_s: float | None = None, image_encoding: str = "rgb8", depth: bool = True) -> None:
        require_ros()
        from geometry_msgs.msg import TwistStamped
        from sensor_msgs.msg import JointState

        rospy = self._init_sim(stop_cameras_after_s, duration_s, image_encoding, depth)
        self.sim = SyntheticCitrusSim(cfg)
        self.camera_hz = cfg.cameras["hand"].rate_hz
        self._camera_publishers(self.sim.CAMERAS, self.sim.CAMERAS)
        self.pub_joints = rospy.Publisher("/joint_states", JointState, queue_size=2)
        self.sub = rospy.Subscriber(TWIST_TOPIC, TwistStamped, self._on_twist, queue_size=10)
        self.twists = 0

    def _on_twist(self, msg: Any) -> None:
        v, w, frame, _ = twist_from_msg(msg)
        if not self._check_twist_frame(TWIST_TOPIC, frame, camera_frame("hand")):
            return
        self.twists += 1
        self.sim.command(v, w, self.sim.t)

    def _publish_cameras(self, stamp: float) -> None:
        sim = self.sim
        self.tf.sendTransform([pose_to_transform(sim.pose, BASE_FRAME, camera_frame("hand"), stamp),
                               pose_to_transform(type(sim.pose)(np.eye(3), sim.fruit_b()), BASE_FRAME, "fruit",
                                                 stamp)])
        js = self.JointState()
        js.header.stamp = self.rospy.Time.from_sec(stamp)
        js.name = list(JOINTS)
        js.position = [float(x) for x in np.concatenate([np.asarray(sim.pose.t).reshape(3),
                                                         np.asarray(log_so3(np.asarray(sim.pose.R))).reshape(3)])]
        self.pub_joints.publish(js)
        if self.cameras_stopped:
            return
        for c in sim.CAMERAS:
            rgb, depth = sim.render(c)
            self._publish_camera(c, sim.models[c], camera_frame(c), stamp, rgb, depth)

    def _publish_truth(self, stamp: float) -> None:
        tr = self.sim.truth()
        self._publish_truth_values(stamp, "harvest_servo: sim truth",
                                   "reached" if self.sim.ever_reached else "approaching", {
            "t_s": f"{tr.t_s:.4f}", "depth_m": f"{tr.depth_m:.5f}", "image_error_px": f"{tr.image_error_px:.3f}",
            "depth_error_m": f"{tr.depth_error_m:.5f}", "reached": str(tr.reached),
            "ever_reached": str(self.sim.ever_reached), "cameras_stopped": str(self.cameras_stopped),
            "twists_received": str(self.twists)})

    def spin(self) -> int:
        sim = self.sim
        self.static_tf.sendTransform(pose_to_transform(sim.fixed_pose, BASE_FRAME, camera_frame("fixed"),
                                                       self.rospy.Time.now().to_sec()))
        dt = 1.0 / PHYSICS_HZ
        per_frame = max(1, round(PHYSICS_HZ / self.camera_hz))

        def step(k: int, stamp: float) -> None:
            if k % per_frame == 0:
                self._publish_cameras(stamp)
                self._publish_truth(stamp)
            sim.step(dt)

        return self._run_realtime(dt, lambda: sim.t, step)


WORLDS = ("synthetic", "mujoco")


def run_sim(cfg: RunConfig, *, stop_cameras_after_s: float | None = None, duration_s: float | None = None,
            image_encoding: str = "rgb8", depth: bool = True, world: str = "synthetic",
            depth_encoding: str = "16UC1", joint_speed_scale: float = 1.0) -> int:
    """``harvest-servo ros sim``: the synthetic citrus sim, the tomato sim (:mod:`harvest_servo.ros.tomato_sim`) for a
    tomato configuration, or the MuJoCo citrus world (``world="mujoco"``, :mod:`harvest_servo.ros.mujoco_sim`)."""
    require_ros()
    from harvest_servo.errors import ConfigurationError
    from harvest_servo.node.configs import is_tomato_config

    if world not in WORLDS:
        raise ConfigurationError(f"world = {world!r} is not one of {list(WORLDS)}")
    if is_tomato_config(cfg):
        if world != "synthetic":
            raise ConfigurationError(f"world = {world!r}: the tomato configuration has only the synthetic sim")
        from harvest_servo.ros.tomato_sim import RosTomatoSim

        return RosTomatoSim(cfg, stop_cameras_after_s=stop_cameras_after_s, duration_s=duration_s,
                            image_encoding=image_encoding, depth=depth, depth_encoding=depth_encoding,
                            joint_speed_scale=joint_speed_scale).spin()
    if world == "mujoco":
        from harvest_servo.ros.mujoco_sim import RosMujocoCitrusSim

        return RosMujocoCitrusSim(cfg, stop_cameras_after_s=stop_cameras_after_s, duration_s=duration_s,
                                  image_encoding=image_encoding, depth=depth).spin()
    return RosCitrusSim(cfg, stop_cameras_after_s=stop_cameras_after_s, duration_s=duration_s,
                        image_encoding=image_encoding, depth=depth).spin()


__all__ = ["PHYSICS_HZ", "TRUTH_TOPIC", "WORLDS", "RosCitrusSim", "run_sim"]
