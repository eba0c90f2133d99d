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

import time
from typing import Any

import numpy as np

from harvest_servo.config.schema import RunConfig
from harvest_servo.geometry.so3 import log_so3
from harvest_servo.logs.runlog import camera_frame
from harvest_servo.node.synthetic import SyntheticCitrusSim
from harvest_servo.ros.convert import (
    depth_to_image,
    model_to_camera_info,
    pose_to_transform,
    require_ros,
    rgb_to_image,
    twist_from_msg,
)
from harvest_servo.ros.node import BASE_FRAME, TWIST_TOPIC, image_topic, info_topic, master_online

PHYSICS_HZ = 300.0
TRUTH_TOPIC = "/sim/truth"
JOINTS = ("cam_x", "cam_y", "cam_z", "cam_rx", "cam_ry", "cam_rz")


class RosCitrusSim:
    """The simulator node; :meth:`spin` runs until SIGINT, roscore goes away or ``duration_s``."""

    def __init__(self, cfg: RunConfig, *, stop_cameras_after_s: float | None = None,
                 duration_s: float | None = None, image_encoding: str = "rgb8", depth: bool = True) -> None:
        require_ros()
        import rospy
        import tf2_ros
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import TwistStamped
        from sensor_msgs.msg import CameraInfo, Image, JointState

        self.rospy = rospy
        rospy.init_node("harvest_servo_sim", anonymous=False)
        self.sim = SyntheticCitrusSim(cfg)
        self.stop_after, self.duration = stop_cameras_after_s, duration_s
        self.encoding, self.depth = image_encoding, depth
        self.camera_hz = cfg.cameras["hand"].rate_hz
        self.pub_img = {c: rospy.Publisher(image_topic(c), Image, queue_size=2) for c in self.sim.CAMERAS}
        self.pub_depth = {c: rospy.Publisher(f"/camera_{c}/depth/image_raw", Image, queue_size=2)
                          for c in self.sim.CAMERAS}
        self.pub_info = {c: rospy.Publisher(info_topic(c), CameraInfo, queue_size=2) for c in self.sim.CAMERAS}
        self.pub_joints = rospy.Publisher("/joint_states", JointState, queue_size=2)
        self.pub_truth = rospy.Publisher(TRUTH_TOPIC, DiagnosticArray, queue_size=10)
        self.tf = tf2_ros.TransformBroadcaster()
        self.static_tf = tf2_ros.StaticTransformBroadcaster()
        self.JointState, self.DiagnosticArray = JointState, DiagnosticArray
        self.sub = rospy.Subscriber(TWIST_TOPIC, TwistStamped, self._on_twist, queue_size=10)
        self.cameras_stopped = False
        self.twists = 0

    def _on_twist(self, msg: Any) -> None:
        v, w, frame, _ = twist_from_msg(msg)
        if frame != camera_frame("hand"):
            self.rospy.logwarn_throttle(5.0, f"{TWIST_TOPIC}: frame_id {frame!r} is not {camera_frame('hand')!r}; "
                                             "ignored")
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
            frame = camera_frame(c)
            rgb, depth = sim.render(c)
            self.pub_info[c].publish(model_to_camera_info(sim.models[c], frame, stamp))
            self.pub_img[c].publish(rgb_to_image(rgb, stamp, frame, self.encoding))
            if self.depth:
                self.pub_depth[c].publish(depth_to_image(depth, stamp, frame))

    def _publish_truth(self, stamp: float) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        tr = self.sim.truth()
        st = DiagnosticStatus()
        st.name = "harvest_servo: sim truth"
        st.level = DiagnosticStatus.OK
        st.message = "reached" if self.sim.ever_reached else "approaching"
        st.values = [KeyValue(k, str(v)) for k, v in {
            "t_s": f"{tr.t_s:.4f}", "depth_m": f"{tr.depth_m:.5f}", "image_error_px": f"{tr.image_error_px:.3f}",
            "depth_error_m": f"{tr.depth_error_m:.5f}", "reached": str(tr.reached),
            "ever_reached": str(self.sim.ever_reached), "cameras_stopped": str(self.cameras_stopped),
            "twists_received": str(self.twists)}.items()]
        arr = self.DiagnosticArray()
        arr.header.stamp = self.rospy.Time.from_sec(stamp)
        arr.status = [st]
        self.pub_truth.publish(arr)

    def spin(self) -> int:
        rospy = self.rospy
        sim = self.sim
        self.static_tf.sendTransform(pose_to_transform(sim.fixed_pose, BASE_FRAME, camera_frame("fixed"),
                                                       rospy.Time.now().to_sec()))
        dt = 1.0 / PHYSICS_HZ
        per_frame = max(1, round(PHYSICS_HZ / self.camera_hz))
        k = 0
        t0 = time.monotonic()
        last_master = t0
        while not rospy.is_shutdown():
            stamp = rospy.Time.now().to_sec()
            if self.stop_after is not None and sim.t >= self.stop_after and not self.cameras_stopped:
                self.cameras_stopped = True
                rospy.loginfo("sim: cameras stopped")
            if k % per_frame == 0:
                self._publish_cameras(stamp)
                self._publish_truth(stamp)
            sim.step(dt)
            k += 1
            if self.duration is not None and sim.t >= self.duration:
                break
            now = time.monotonic()
            if now - last_master > 1.0:
                last_master = now
                if not master_online():
                    return 1
            delay = t0 + k * dt - time.monotonic()  # real time: sim time follows the wall clock
            if delay > 0:
                time.sleep(delay)
        return 0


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
