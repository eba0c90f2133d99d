"""The rospy tomato node (``harvest-servo ros run CONFIG`` with a tomato configuration: ``wang``, ``ros_tomato`` or a
YAML with ``world.kind: tomato_kinematic``): the ROS-free :class:`~harvest_servo.node.tomato_core.TomatoNodeCore`
(Wang et al., dual-camera IBVS (1)-(8) with the compensation (9)-(10); SCARA joint setpoints) on ROS 1 topics.

Subscribes (``sensor_msgs``): ``/camera_eth/image_raw`` (rgb8 / bgr8 / mono8) + ``/camera_eth/depth/image_raw``
(16UC1 mm or 32FC1 m, aligned to the colour image; paired by equal stamps, within :data:`PAIR_TOLERANCE_S`),
``/camera_eth/camera_info``, ``/camera_eth/depth/camera_info``, ``/camera_eih/image_raw``, ``/camera_eih/camera_info``
and ``/joint_states`` (the SCARA's measured joints by name: ``scara_lift`` m, ``scara_q1..q3`` rad; they decide
when the arm has settled). A camera_info whose intrinsics or size differ from the configuration's (the controller's
calibration) by more than :data:`INFO_TOLERANCE_PX` makes that camera's images ignored (a warning, the count
``camera_info_mismatch``): the law would run on a wrong model; with ``~use_camera_info`` true the CameraInfo is the
calibration instead (the core is rebuilt from it, ``camera_info_rebuilds``).
Publishes: ``/harvest_servo/joint_command`` (``sensor_msgs/JointState``, frame ``base``: names ``scara_lift``,
``scara_q1..q3``, ``position`` m / rad; one per setpoint of the event, one hold at the measured joints when the
awaited camera stops during a move, never one from a stale image), the same as ``/harvest_servo/joint_trajectory``
(``trajectory_msgs/JointTrajectory``, one point, ``time_from_start`` from the nominal joint speeds) when
``trajectory_msgs`` imports, ``/harvest_servo/markers`` (the gripper's setpoint, base frame) and ``/diagnostics``
(node status, command status, event phase, iterations, outcome, latency median / p99 / last (ms), counts).
Exit codes as the citrus node (:mod:`harvest_servo.ros.node`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harvest_servo.config.presets import to_camera_rig
from harvest_servo.config.schema import RunConfig
from harvest_servo.node.configs import tomato_placement
from harvest_servo.node.records import ImageRecord, JointStateRecord, NodeOutput, NodeStatus
from harvest_servo.node.tomato_core import EIH, ETH, TomatoNodeCore
from harvest_servo.node.tomato_sim import JOINT_NAMES
from harvest_servo.node.watchdog import WatchdogLimits
from harvest_servo.ros.common import (
    INFO_TOLERANCE_PX,
    RosNodeBase,
    config_with_camera,
    depth_info_topic,
    depth_topic,
    ms_text,
    same_model,
    stamp_text,
)
from harvest_servo.ros.convert import camera_info_to_model, image_to_depth_m, require_ros, stamp_of

JOINT_COMMAND_TOPIC = "/harvest_servo/joint_command"
JOINT_TRAJECTORY_TOPIC = "/harvest_servo/joint_trajectory"
JOINT_STATES_TOPIC = "/joint_states"
STATUS_NAME = "harvest_servo: tomato node"
PAIR_TOLERANCE_S = 1e-3
#: nominal joint speeds (m/s, rad/s) for a trajectory point's ``time_from_start``
NOMINAL_JOINT_SPEED = (0.2, 1.5, 1.5, 1.5)
MIN_TRAJECTORY_TIME_S = 0.1


def trajectory_msgs_available() -> bool:
    try:
        import trajectory_msgs.msg  # noqa: F401
    except ImportError:
        return False
    return True


def trajectory_time_s(q: np.ndarray, measured: np.ndarray | None) -> float:
    """The move's duration at :data:`NOMINAL_JOINT_SPEED` (at least :data:`MIN_TRAJECTORY_TIME_S`)."""
    if measured is None:
        return MIN_TRAJECTORY_TIME_S
    dt = np.abs(np.asarray(q, float) - np.asarray(measured, float)) / np.asarray(NOMINAL_JOINT_SPEED)
    return max(MIN_TRAJECTORY_TIME_S, float(np.max(dt)))


def tomato_core(cfg: RunConfig, clock: Any) -> TomatoNodeCore:
    """The node core of a tomato configuration (its rig, law, camera rate and staleness timeout)."""
    placement = tomato_placement(cfg)
    r = to_camera_rig(cfg)
    rate = float(min(cfg.cameras["eth"].rate_hz, cfg.cameras["eih"].rate_hz))
    return TomatoNodeCore(placement, clock=clock, rng=np.random.default_rng(cfg.seed),
                          limits=WatchdogLimits(timeout_s=float(cfg.safety.timeout_s)), camera_rate_hz=rate,
                          models={ETH: r.eth, EIH: r.eih})


class RosTomatoNode(RosNodeBase):
    """The tomato node; :meth:`spin` runs it until SIGINT or roscore goes away (returns the exit code). With the
    private parameter ``~use_camera_info`` true the received CameraInfo of ETH / EIH is the calibration (the core is
    rebuilt from the configuration with that camera's intrinsics and distortion replaced, a new event); by default
    the configuration is, and a camera whose CameraInfo differs from it by more than :data:`INFO_TOLERANCE_PX` is
    ignored."""

    STATUS_NAME = STATUS_NAME

    def __init__(self, cfg: RunConfig, *, name: str = "harvest_servo_node") -> None:
        require_ros()
        from sensor_msgs.msg import CameraInfo, Image, JointState

        rospy = self._init_node(cfg, name)
        self.cfg = cfg
        self.core = tomato_core(cfg, lambda: rospy.Time.now().to_sec())
        self.JointState = JointState
        self.pub_cmd = rospy.Publisher(JOINT_COMMAND_TOPIC, JointState, queue_size=10)
        self.pub_traj = None
        if trajectory_msgs_available():
            from trajectory_msgs.msg import JointTrajectory

            self.pub_traj = rospy.Publisher(JOINT_TRAJECTORY_TOPIC, JointTrajectory, queue_size=10)
        self.joint_msgs = 0
        self.counts = {"camera_info_mismatch": 0, "unpaired_eth": 0, "camera_info_rebuilds": 0}
        self._colour: tuple[float, np.ndarray, str] | None = None
        self._depth: tuple[float, np.ndarray] | None = None
        self.subs = self._subscribe_infos((ETH, EIH))
        self.subs.append(rospy.Subscriber(depth_info_topic(ETH), CameraInfo, self._on_info, "eth_depth",
                                          queue_size=1))
        self.subs += self._subscribe_images((ETH, EIH), queue_size=2)
        self.subs.append(rospy.Subscriber(depth_topic(ETH), Image, self._on_depth, queue_size=2, buff_size=2**24))
        self.subs.append(rospy.Subscriber(JOINT_STATES_TOPIC, JointState, self._on_joints, queue_size=10))
        self._start_timers(self.core.tick_period_s)

    # --- callbacks -------------------------------------------------------------------------------------------------
    def _on_info(self, msg: Any, camera: str) -> None:
        got = self._convert(camera_info_to_model, msg, f"camera_info of {camera}")
        if got is None:
            return
        with self.lock:
            if self.use_camera_info and camera in (ETH, EIH):
                self._adopt_info(camera, got)
                return
            want = self.core.models[ETH if camera == "eth_depth" else camera]  # the depth is aligned to ETH colour
            self._check_info(camera, got, want, camera.split("_")[0])

    def _adopt_info(self, camera: str, got: Any) -> None:
        """``~use_camera_info``: the core rebuilt from the configuration with ``camera``'s CameraInfo (lock held)."""
        self.info_ok[camera] = True
        if same_model(got, self.core.models[camera]):
            return
        try:
            cfg = config_with_camera(self.cfg, camera, got)
            core = tomato_core(cfg, self.core.clock)
        except Exception as exc:
            self.info_ok[camera] = False
            self.rospy.logwarn_throttle(5.0, f"camera_info of {camera} cannot be the calibration: {exc}; "
                                             "its images are ignored")
            return
        if self.core.joints is not None:
            core.joints = self.core.joints.copy()
        self.cfg, self.core = cfg, core
        self.counts["camera_info_rebuilds"] += 1
        self.rospy.loginfo(f"camera_info of {camera}: the camera model is the CameraInfo's (~use_camera_info)")

    def _on_joints(self, msg: Any) -> None:
        stamp = stamp_of(msg)
        if stamp <= 0.0:
            stamp = self.rospy.Time.now().to_sec()
        rec = JointStateRecord(stamp, tuple(msg.name), np.asarray(msg.position, float))
        with self.lock:
            self.joint_msgs += 1
            self.core.on_joint_state(rec)

    def _on_image(self, msg: Any, camera: str) -> None:
        rgb = self._image_rgb(msg, camera)
        if rgb is None:
            return
        stamp = stamp_of(msg)
        with self.lock:
            if camera == EIH:
                self._step(ImageRecord(EIH, stamp, rgb, None, msg.header.frame_id))
                return
            if self._colour is not None:
                self.counts["unpaired_eth"] += 1
            self._colour = (stamp, rgb, msg.header.frame_id)
            self._pair()

    def _on_depth(self, msg: Any) -> None:
        if not self.info_ok.get("eth_depth", True):
            return
        depth = self._convert(image_to_depth_m, msg, depth_topic(ETH))
        if depth is None:
            return
        with self.lock:
            self._depth = (stamp_of(msg), depth)
            self._pair()

    def _pair(self) -> None:
        """An ETH colour image and the depth image of the same stamp: one ETH frame (lock held)."""
        if self._colour is None or self._depth is None:
            return
        (tc, rgb, frame), (td, depth) = self._colour, self._depth
        if abs(tc - td) > PAIR_TOLERANCE_S:
            if td > tc:  # the colour image's depth will not come
                self._colour = None
                self.counts["unpaired_eth"] += 1
            return
        if depth.shape != rgb.shape[:2]:
            self.rospy.logwarn_throttle(5.0, f"{depth_topic(ETH)}: depth {depth.shape} is not aligned to the colour "
                                             f"image {rgb.shape[:2]}; ignored")
            self._colour = self._depth = None
            return
        self._colour = self._depth = None
        self._step(ImageRecord(ETH, tc, rgb, depth, frame))

    def _step(self, rec: ImageRecord) -> None:
        out = self.core.on_image(rec)
        if out.publish or self.last is None or out.node_status != self.last.node_status:
            self._publish(out)

    def _on_tick(self, _event: Any) -> None:
        with self.lock:
            out = self.core.tick()
            if out.publish or self.last is None or out.node_status != self.last.node_status:
                self._publish(out)

    # --- publishing ------------------------------------------------------------------------------------------------
    def _publish(self, out: NodeOutput) -> None:
        changed = self.last is None or out.node_status != self.last.node_status
        self.last = out
        if out.publish and out.joint_positions is not None:
            q = [float(x) for x in np.asarray(out.joint_positions, float).reshape(-1)]
            stamp = self.rospy.Time.from_sec(max(0.0, out.stamp_s))
            js = self.JointState()
            js.header.stamp, js.header.frame_id = stamp, out.frame_id
            js.name, js.position = list(out.joint_names), q
            self.pub_cmd.publish(js)
            if self.pub_traj is not None:
                from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

                tr = JointTrajectory()
                tr.header.stamp, tr.header.frame_id = stamp, out.frame_id
                tr.joint_names = list(out.joint_names)
                pt = JointTrajectoryPoint()
                pt.positions = q
                pt.velocities = [0.0] * len(q)
                pt.time_from_start = self.rospy.Duration.from_sec(trajectory_time_s(np.array(q), self.core.joints))
                tr.points = [pt]
                self.pub_traj.publish(tr)
            if out.setpoint_m is not None:
                self._publish_marker(out)
        if changed or out.publish:
            self._publish_diagnostics(out)

    def _publish_marker(self, out: NodeOutput) -> None:
        from visualization_msgs.msg import Marker, MarkerArray

        m = Marker()
        m.header.stamp, m.header.frame_id = self.rospy.Time.from_sec(max(0.0, out.stamp_s)), out.frame_id
        m.ns, m.id, m.type, m.action = "setpoint", 0, Marker.SPHERE, Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in
                                                                   np.asarray(out.setpoint_m).reshape(-1)[:3])
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = 0.02
        m.color.b, m.color.a = 1.0, 0.8
        arr = MarkerArray()
        arr.markers = [m]
        self.pub_markers.publish(arr)

    def _publish_diagnostics(self, out: NodeOutput) -> None:
        lat = np.asarray(self.core.latencies, float)
        ms = ms_text
        ctrl = self.core.placement.controller
        outcome = self.core.outcome
        values = {"node_status": str(out.node_status), "status": str(out.status),
                  "phase": str(getattr(ctrl, "phase", "")),
                  "outcome": "" if outcome is None else str(outcome.end),
                  "iterations": "" if outcome is None else str(outcome.iterations),
                  "final_eih_error_px": "nan" if outcome is None or not outcome.errors_px else
                  f"{float(np.linalg.norm(outcome.errors_px[-1])):.3f}",
                  "wanted_camera": self.core.wanted_camera or "",
                  "latency_last_ms": ms(out.latency_s),
                  "latency_median_ms": ms(float(np.median(lat))) if lat.size else "nan",
                  "latency_p99_ms": ms(float(np.quantile(lat, 0.99))) if lat.size else "nan",
                  "latency_count": str(int(lat.size)), "joint_states": str(self.joint_msgs),
                  "image_stamp_s": stamp_text(out.image_stamp_s),
                  "trajectory_msgs": str(self.pub_traj is not None), "use_camera_info": str(self.use_camera_info)}
        self._publish_status(out, {NodeStatus.RUNNING: "OK", NodeStatus.DONE: "OK", NodeStatus.WAITING: "WARN",
                                   NodeStatus.HALTED: "WARN"}, values, max(0.0, out.stamp_s))


__all__ = ["INFO_TOLERANCE_PX", "JOINT_COMMAND_TOPIC", "JOINT_NAMES", "JOINT_STATES_TOPIC", "JOINT_TRAJECTORY_TOPIC",
           "RosTomatoNode", "depth_info_topic", "depth_topic", "tomato_core", "trajectory_msgs_available",
           "trajectory_time_s"]
