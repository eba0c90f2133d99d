"""The rospy node ``harvest-servo ros run CONFIG``: the ROS-free :class:`~harvest_servo.node.citrus_core.CitrusNodeCore`
(Mehta 2016, robust rotation (12) then translation (20) + (23); camera twist in the CIH frame) on ROS 1 topics.

Subscribes (``sensor_msgs``): ``/camera_hand/image_raw``, ``/camera_hand/camera_info``, ``/camera_fixed/image_raw``,
``/camera_fixed/camera_info`` (colour: rgb8 / bgr8 / mono8), ``/joint_states`` (optional, recorded in the status).
tf2: ``base -> camera_hand`` (the hand camera's pose at the image's stamp; the latest, counted as
``tf_latest_fallback``, only when the stamp is outside the tf buffer) and ``base -> camera_fixed`` (the fixed
camera; the config's extrinsics until tf has it). ``~use_camera_info`` (default false): the CameraInfo is the
calibration; otherwise the configuration is, and a camera whose CameraInfo differs from it is ignored.
Publishes: ``/harvest_servo/cmd_twist`` (``geometry_msgs/TwistStamped``, frame ``camera_hand``, one per hand image
while fresh, the smooth halt after a stream stops, then nothing), ``/harvest_servo/markers``
(``visualization_msgs/MarkerArray``: the target estimate, the detections' viewing rays), ``/diagnostics``
(``diagnostic_msgs/DiagnosticArray``: node status, command status, phase, latency median / p99 / last (ms),
counts, the stamp of the image that drove the step and its hand-camera detections ``u,v;...`` px), and the whole
configuration as the private parameter ``~config`` (a dict of the YAML).
Exit: 0 on SIGINT (rospy's handler) and 1 with one line when roscore goes away (checked every second).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from harvest_servo.config.schema import RunConfig
from harvest_servo.errors import ConfigurationError
from harvest_servo.node.citrus_core import FIXED, HAND, CitrusNodeCore
from harvest_servo.node.records import CameraInfoRecord, CameraPose, ImageRecord, NodeOutput, NodeStatus
from harvest_servo.ros.common import (
    BASE_FRAME,
    DIAGNOSTICS_TOPIC,
    MARKER_TOPIC,
    RosNodeBase,
    image_topic,
    info_topic,
    master_online,
    ms_text,
    param_value,
    stamp_text,
)
from harvest_servo.ros.convert import camera_info_to_model, require_ros, stamp_of, twist_to_msg

TWIST_TOPIC = "/harvest_servo/cmd_twist"
STATUS_NAME = "harvest_servo: citrus node"


def detections_text(dets: Any) -> str:
    """Detections as ``"u,v;u,v"`` (px, 3 decimals; the centroids of this step's image): the diagnostics' key
    ``detections_hand_px``, so that a recorded run shows what the node saw (rosbag replay compares it)."""
    out = []
    for d in dets:
        c = np.asarray(d.centroid_px, float).reshape(-1, 2)
        if c.size and np.all(np.isfinite(c[0])):
            out.append(f"{c[0, 0]:.3f},{c[0, 1]:.3f}")
    return ";".join(out)


def parse_detections_text(text: str) -> np.ndarray:
    """The inverse of :func:`detections_text`: an (N, 2) array (px)."""
    pts = [[float(x) for x in p.split(",")] for p in text.split(";") if p]
    return np.asarray(pts, float).reshape(-1, 2)


class RosCitrusNode(RosNodeBase):
    """The node; :meth:`spin` runs it until SIGINT or roscore goes away (returns the exit code). With the private
    parameter ``~use_camera_info`` true the received CameraInfo is the calibration (the stages are rebuilt from
    it); by default the configuration is, and a camera whose CameraInfo disagrees with it is ignored."""

    STATUS_NAME = STATUS_NAME

    def __init__(self, cfg: RunConfig, *, name: str = "harvest_servo_node") -> None:
        require_ros()
        import tf2_ros
        from geometry_msgs.msg import TwistStamped
        from sensor_msgs.msg import JointState

        rospy = self._init_node(cfg, name)
        self.core = CitrusNodeCore(cfg, clock=lambda: rospy.Time.now().to_sec())
        self.config_models = dict(self.core.models)
        self.tf_buffer = tf2_ros.Buffer()
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.pub_twist = rospy.Publisher(TWIST_TOPIC, TwistStamped, queue_size=10)
        self.joints: Any = None
        self._fixed_from_tf = False
        self.subs = self._subscribe_infos((HAND, FIXED))
        self.subs += self._subscribe_images((HAND, FIXED), queue_size=1)
        self.subs.append(rospy.Subscriber("/joint_states", JointState, self._on_joints, queue_size=1))
        self._start_timers(self.core.tick_period_s)

    # --- callbacks -------------------------------------------------------------------------------------------------
    def _on_info(self, msg: Any, camera: str) -> None:
        model = self._convert(camera_info_to_model, msg, info_topic(camera))
        if model is None:
            return
        with self.lock:
            if not self.use_camera_info:  # the configuration stays the calibration; the frame id is the wire's
                if not self._check_info(camera, model, self.config_models[camera], camera):
                    return
                model = self.config_models[camera]
            self.core.set_camera_info(CameraInfoRecord(camera, model, msg.header.frame_id))

    def _on_joints(self, msg: Any) -> None:
        self.joints = msg

    def _on_image(self, msg: Any, camera: str) -> None:
        rgb = self._image_rgb(msg, camera)
        if rgb is None:
            return
        stamp = stamp_of(msg)
        # tf outside the lock (the lookup may wait up to TF_TIMEOUT_S for the transform at the image stamp)
        fixed = self._lookup(self.tf_buffer, self.core.frame_ids[FIXED], None) \
            if camera == FIXED and not self._fixed_from_tf else None
        pose = self._lookup(self.tf_buffer, self.core.frame_ids[HAND], stamp) if camera == HAND else None
        with self.lock:
            if fixed is not None:
                self.core.set_fixed_pose(fixed)
                self._fixed_from_tf = True
            out = self.core.on_image(ImageRecord(camera, stamp, rgb, None, msg.header.frame_id),
                                     None if pose is None else CameraPose(stamp, pose))
            if out is not None:
                self._publish(out)

    def _on_tick(self, _event: Any) -> None:
        with self.lock:
            out = self.core.tick(None)
            if out.publish or out.node_status != (self.last.node_status if self.last else None):
                self._publish(out)

    # --- publishing ------------------------------------------------------------------------------------------------
    def _publish(self, out: NodeOutput) -> None:
        changed = self.last is None or out.node_status != self.last.node_status
        self.last = out
        if out.publish:
            self.pub_twist.publish(twist_to_msg(out.v, out.w, out.frame_id, out.stamp_s))
            if out.node_status is NodeStatus.RUNNING:
                self._publish_markers(out)
        if changed or out.publish:
            self._publish_diagnostics(out)

    def _publish_markers(self, out: NodeOutput) -> None:
        from geometry_msgs.msg import Point
        from visualization_msgs.msg import Marker, MarkerArray

        arr = MarkerArray()
        stamp = self.rospy.Time.from_sec(out.stamp_s)
        m = Marker()
        m.header.stamp, m.header.frame_id = stamp, out.frame_id
        m.ns, m.id, m.type = "target", 0, Marker.SPHERE
        if np.all(np.isfinite(out.target_m)):
            m.action = Marker.ADD
            m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in out.target_m)
        else:
            m.action = Marker.DELETE
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = 0.076
        m.color.r, m.color.g, m.color.b, m.color.a = 1.0, 0.55, 0.0, 0.8
        arr.markers.append(m)
        cam = self.core.models[HAND]
        r = Marker()
        r.header.stamp, r.header.frame_id = stamp, out.frame_id
        r.ns, r.id, r.type, r.action = "detections", 1, Marker.LINE_LIST, Marker.ADD
        r.pose.orientation.w = 1.0
        r.scale.x = 0.005
        r.color.g, r.color.a = 1.0, 1.0
        for d in out.detections.get(HAND, ()):
            u, v = (float(c) for c in np.asarray(d.centroid_px, float).reshape(-1, 2)[0])
            if not (math.isfinite(u) and math.isfinite(v)):
                continue
            x, y, z = cam.backproject_point(u, v, 1.0)
            r.points.append(Point(0.0, 0.0, 0.0))
            r.points.append(Point(x, y, z))
        arr.markers.append(r)
        self.pub_markers.publish(arr)

    def _publish_diagnostics(self, out: NodeOutput) -> None:
        lat = self.core.latency_stats()
        values = {"node_status": str(out.node_status), "status": str(out.status),
                  "phase": "" if out.phase is None else str(out.phase),
                  "latency_last_ms": ms_text(out.latency_s), "latency_median_ms": ms_text(lat["latency_median_s"]),
                  "latency_p99_ms": ms_text(lat["latency_p99_s"]), "latency_count": str(lat["latency_count"]),
                  "joint_states": "0" if self.joints is None else str(len(self.joints.name)),
                  "image_stamp_s": stamp_text(out.image_stamp_s),
                  "detections_hand_px": detections_text(out.detections.get(HAND, ())),
                  "use_camera_info": str(self.use_camera_info)}
        self._publish_status(out, {NodeStatus.RUNNING: "OK", NodeStatus.WAITING: "WARN", NodeStatus.HALTED: "WARN"},
                             values, out.stamp_s)


def run_node(cfg: RunConfig) -> int:
    """``harvest-servo ros run``: build and spin the node (the tomato node, :mod:`harvest_servo.ros.tomato_node`,
    for a tomato configuration); raises :class:`ConfigurationError` without roscore."""
    require_ros()
    if not master_online():
        import os

        raise ConfigurationError(f"no roscore at ROS_MASTER_URI = {os.environ.get('ROS_MASTER_URI', '(unset)')}; "
                                 "start one with: roscore")
    from harvest_servo.node.configs import is_tomato_config

    if is_tomato_config(cfg):
        from harvest_servo.ros.tomato_node import RosTomatoNode

        return RosTomatoNode(cfg).spin()
    return RosCitrusNode(cfg).spin()


__all__ = ["BASE_FRAME", "DIAGNOSTICS_TOPIC", "MARKER_TOPIC", "TWIST_TOPIC", "RosCitrusNode", "detections_text",
           "image_topic", "info_topic", "master_online", "param_value", "parse_detections_text", "run_node"]
