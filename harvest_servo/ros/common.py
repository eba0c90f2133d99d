"""What the ROS 1 nodes (:mod:`~harvest_servo.ros.node`, :mod:`~harvest_servo.ros.tomato_node`) and the simulators
(:mod:`~harvest_servo.ros.sim`, :mod:`~harvest_servo.ros.tomato_sim`, :mod:`~harvest_servo.ros.mujoco_sim`) share:
topic names, the set-up (node, ``~config`` parameter, publishers, timers), the ``/diagnostics`` status, the
roscore check and shutdown, the hand-camera tf lookup at the image stamp, the CameraInfo policy
(``~use_camera_info``), and the sims' camera publishing and real-time loop.

tf: :func:`lookup_pose_at` looks ``parent_T_child`` up at the image's stamp (interpolated; waiting at most
:data:`TF_TIMEOUT_S` in the live node); only when that stamp is outside the buffer (older than its cache, or newer
than its newest transform after the wait) is the latest transform used, and the caller counts it
(``tf_latest_fallback``) with a throttled warning.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.config.load import load_config, to_dict
from harvest_servo.config.schema import RunConfig
from harvest_servo.geometry.se3 import SE3
from harvest_servo.ros.convert import depth_to_image, model_to_camera_info, rgb_to_image, transform_to_pose

BASE_FRAME = "base"
MARKER_TOPIC = "/harvest_servo/markers"
DIAGNOSTICS_TOPIC = "/diagnostics"
TRUTH_TOPIC = "/sim/truth"
#: the longest the live node waits for the hand camera's tf at an image's stamp (s)
TF_TIMEOUT_S = 0.05
#: a CameraInfo whose intrinsics or size differ from the model in use by more than this is a mismatch (px)
INFO_TOLERANCE_PX = 0.5
#: the private parameter that makes the received CameraInfo the calibration (default: the configuration is)
USE_CAMERA_INFO_PARAM = "~use_camera_info"


def image_topic(camera: str) -> str:
    return f"/camera_{camera}/image_raw"


def info_topic(camera: str) -> str:
    return f"/camera_{camera}/camera_info"


def depth_topic(camera: str) -> str:
    return f"/camera_{camera}/depth/image_raw"


def depth_info_topic(camera: str) -> str:
    return f"/camera_{camera}/depth/camera_info"


def param_value(x: Any) -> Any:
    """The configuration as parameter-server data: XML-RPC has no None, so unset keys are left out."""
    if isinstance(x, dict):
        return {str(k): param_value(v) for k, v in x.items() if v is not None}
    if isinstance(x, (list, tuple)):
        return [param_value(v) for v in x if v is not None]
    return x


def master_online() -> bool:
    import rosgraph

    try:
        return bool(rosgraph.Master("/harvest_servo_check").is_online())
    except Exception:
        return False


# --- tf ----------------------------------------------------------------------------------------------------------
def lookup_pose_at(buffer: Any, parent: str, child: str, stamp_s: float | None,
                   timeout_s: float = 0.0) -> tuple[SE3 | None, bool]:
    """``(parent_T_child, fell_back)``: the transform at ``stamp_s`` (interpolated; ``timeout_s`` the longest wait
    for it); the latest one (``fell_back`` True) only when ``stamp_s`` is outside the buffer; ``(None, False)`` when
    tf has no path. ``stamp_s`` None asks for the latest (not a fallback)."""
    import rospy
    import tf2_ros

    if not math.isfinite(timeout_s) or timeout_s < 0.0:
        from harvest_servo.errors import InvalidParameterError

        raise InvalidParameterError(f"timeout_s = {timeout_s} is outside the valid range [0, inf)")
    if stamp_s is not None:
        try:
            t = rospy.Time.from_sec(float(stamp_s))
            if timeout_s > 0.0:
                tf = buffer.lookup_transform(parent, child, t, rospy.Duration.from_sec(timeout_s))
            else:
                tf = buffer.lookup_transform(parent, child, t)
            return transform_to_pose(tf), False
        except tf2_ros.ExtrapolationException:
            pass  # outside the buffer: the latest, counted by the caller
        except Exception:
            return None, False
    try:
        return transform_to_pose(buffer.lookup_transform(parent, child, rospy.Time(0))), stamp_s is not None
    except Exception:
        return None, False


# --- camera info ---------------------------------------------------------------------------------------------------
def intrinsics_error_px(got: PinholeCamera, want: PinholeCamera) -> float:
    """The largest difference of ``fx, fy, u0, v0, width, height`` (px)."""
    return float(max(abs(got.fx - want.fx), abs(got.fy - want.fy), abs(got.u0 - want.u0), abs(got.v0 - want.v0),
                     abs(got.width - want.width), abs(got.height - want.height)))


def same_model(a: PinholeCamera, b: PinholeCamera, atol_px: float = 1e-6) -> bool:
    """Whether two models agree (``K`` within ``atol_px``, the distortion within 1e-9, the same size)."""
    import numpy as np

    da, db = np.asarray(tuple(a.distortion), float), np.asarray(tuple(b.distortion), float)
    return bool((a.width, a.height) == (b.width, b.height) and np.allclose(a.K, b.K, rtol=0.0, atol=atol_px)
                and da.shape == db.shape and np.allclose(da, db, rtol=0.0, atol=1e-9))


def config_with_camera(cfg: RunConfig, camera: str, model: PinholeCamera) -> RunConfig:
    """``cfg`` with ``cameras.<camera>`` intrinsics and distortion replaced by ``model``'s (a CameraInfo's)."""
    k1, k2, p1, p2, k3 = (float(x) for x in (tuple(model.distortion) + (0.0,) * 5)[:5])
    base = f"cameras.{camera}"
    return load_config(to_dict(cfg), {
        f"{base}.intrinsics.fx": float(model.fx), f"{base}.intrinsics.fy": float(model.fy),
        f"{base}.intrinsics.cx": float(model.u0), f"{base}.intrinsics.cy": float(model.v0),
        f"{base}.intrinsics.width": int(model.width), f"{base}.intrinsics.height": int(model.height),
        f"{base}.distortion.k1": k1, f"{base}.distortion.k2": k2, f"{base}.distortion.p1": p1,
        f"{base}.distortion.p2": p2, f"{base}.distortion.k3": k3})


# --- the nodes ---------------------------------------------------------------------------------------------------
class RosNodeBase:
    """The two nodes' shared half: :meth:`_init_node` (node, ``~config``, lock, markers and diagnostics
    publishers, ``~use_camera_info``), :meth:`_subscribe_infos`, :meth:`_start_timers` (the watchdog tick, the
    diagnostics every 0.5 s, the roscore check every second), :meth:`_publish_status` and :meth:`spin`."""

    STATUS_NAME = "harvest_servo"
    rospy: Any
    last: Any
    core: Any

    def _init_node(self, cfg: RunConfig, name: str) -> Any:
        import rospy
        from diagnostic_msgs.msg import DiagnosticArray
        from visualization_msgs.msg import MarkerArray

        self.rospy = rospy
        rospy.init_node(name, anonymous=False)
        rospy.set_param("~config", param_value(to_dict(cfg)))
        self.use_camera_info = bool(rospy.get_param(USE_CAMERA_INFO_PARAM, False))
        self.lock = threading.Lock()
        self.pub_markers = rospy.Publisher(MARKER_TOPIC, MarkerArray, queue_size=2)
        self.pub_diag = rospy.Publisher(DIAGNOSTICS_TOPIC, DiagnosticArray, queue_size=10)
        self.last = None
        self.exit_code = 0
        self._master_misses = 0
        self.info_ok: dict[str, bool] = {}
        self.counts: dict[str, int] = {"camera_info_mismatch": 0, "tf_latest_fallback": 0}
        return rospy

    def _subscribe_infos(self, cameras: Iterable[str]) -> list[Any]:
        from sensor_msgs.msg import CameraInfo

        return [self.rospy.Subscriber(info_topic(c), CameraInfo, self._on_info, c, queue_size=1) for c in cameras]

    def _subscribe_images(self, cameras: Iterable[str], queue_size: int) -> list[Any]:
        from sensor_msgs.msg import Image

        return [self.rospy.Subscriber(image_topic(c), Image, self._on_image, c, queue_size=queue_size,
                                      buff_size=2**24) for c in cameras]

    def _convert(self, convert: Callable[[Any], Any], msg: Any, what: str) -> Any:
        """``convert(msg)``, or None with a throttled warning naming ``what`` when the message is unusable."""
        try:
            return convert(msg)
        except Exception as exc:
            self.rospy.logwarn_throttle(5.0, f"{what}: {exc}")
            return None

    def _image_rgb(self, msg: Any, camera: str) -> Any:
        """An image message's RGB array; None when its camera's CameraInfo mismatched or the image is unusable."""
        if not self.info_ok.get(camera, True):
            return None
        from harvest_servo.ros.convert import image_to_rgb

        return self._convert(image_to_rgb, msg, image_topic(camera))

    def _on_info(self, msg: Any, camera: str) -> None:  # pragma: no cover - each node's own
        raise NotImplementedError

    def _on_image(self, msg: Any, camera: str) -> None:  # pragma: no cover - each node's own
        raise NotImplementedError

    def _start_timers(self, tick_period_s: float) -> None:
        rospy = self.rospy
        self.timers = [rospy.Timer(rospy.Duration(tick_period_s), self._on_tick),
                       rospy.Timer(rospy.Duration(0.5), self._on_diag_timer),
                       rospy.Timer(rospy.Duration(1.0), self._on_master_check)]

    def _on_tick(self, _event: Any) -> None:  # pragma: no cover - each node's own
        raise NotImplementedError

    def _publish_diagnostics(self, out: Any) -> None:  # pragma: no cover - each node's own
        raise NotImplementedError

    def _check_info(self, camera: str, got: PinholeCamera, want: PinholeCamera, section: str) -> bool:
        """Whether ``got`` (a CameraInfo's model) agrees with ``want`` within :data:`INFO_TOLERANCE_PX`; a mismatch
        is counted and warned (that camera's images are ignored by the caller)."""
        err = intrinsics_error_px(got, want)
        ok = err <= INFO_TOLERANCE_PX
        if not ok:
            self.counts["camera_info_mismatch"] += 1
            self.rospy.logwarn_throttle(5.0, f"camera_info of {camera} differs from the configuration's intrinsics "
                                             f"by {err:.3g} px (> {INFO_TOLERANCE_PX} px): its images are ignored; "
                                             f"set cameras.{section}.intrinsics or {USE_CAMERA_INFO_PARAM}:=true")
        self.info_ok[camera] = ok
        return ok

    def _lookup(self, buffer: Any, child: str, stamp_s: float | None) -> SE3 | None:
        """``base_T_child`` at ``stamp_s`` (:func:`lookup_pose_at`, :data:`TF_TIMEOUT_S`); a fallback to the latest
        is counted (``tf_latest_fallback``) and warned."""
        pose, fell_back = lookup_pose_at(buffer, BASE_FRAME, child, stamp_s, TF_TIMEOUT_S)
        if fell_back:
            self.counts["tf_latest_fallback"] += 1
            self.rospy.logwarn_throttle(5.0, f"tf {BASE_FRAME} -> {child} at the image stamp {stamp_s:.6f} s is "
                                             "outside the tf buffer: the latest transform is used")
        return pose

    def _on_diag_timer(self, _event: Any) -> None:
        with self.lock:
            if self.last is not None:
                self._publish_diagnostics(self.last)

    def _on_master_check(self, _event: Any) -> None:
        if master_online():
            self._master_misses = 0
            return
        self._master_misses += 1
        if self._master_misses >= 2:
            self.exit_code = 1
            self.rospy.signal_shutdown("roscore went away")

    def _publish_status(self, out: Any, levels: Mapping[Any, str], values: Mapping[str, str],
                        stamp_s: float) -> None:
        """One ``/diagnostics`` status (:attr:`STATUS_NAME`) of ``out``: level by node status (``levels``: the
        name of a ``DiagnosticStatus`` level; ERROR otherwise), ``values`` then the core's and the node's counts."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        st = DiagnosticStatus()
        st.name, st.hardware_id = self.STATUS_NAME, self.rospy.get_name()
        st.level = getattr(DiagnosticStatus, levels.get(out.node_status, "ERROR"))
        st.message = f"{out.node_status} ({out.status})"
        allv = dict(values)
        allv.update({k: str(v) for k, v in self.core.counts.items()})
        allv.update({k: str(v) for k, v in self.counts.items()})
        st.values = [KeyValue(k, v) for k, v in allv.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.rospy.Time.from_sec(stamp_s)
        arr.status = [st]
        self.pub_diag.publish(arr)

    def spin(self) -> int:
        self.rospy.spin()
        for t in self.timers:
            t.shutdown()
        return self.exit_code


def ms_text(x: object) -> str:
    """Seconds as milliseconds text (3 decimals; ``nan`` for None or not finite)."""
    return "nan" if x is None or not math.isfinite(float(x)) else f"{1e3 * float(x):.3f}"  # type: ignore[arg-type]


def stamp_text(s: float) -> str:
    return "nan" if not math.isfinite(s) else f"{s:.6f}"


# --- the simulators ------------------------------------------------------------------------------------------------
class RosSimBase:
    """The three simulators' shared half: :meth:`_init_sim` (the node ``harvest_servo_sim``, tf broadcasters, the
    truth publisher), :meth:`_camera_publishers`, :meth:`_publish_camera`, :meth:`_publish_truth_values`,
    :meth:`_check_twist_frame` and :meth:`_run_realtime` (the loop, the cameras' stop, the roscore check)."""

    rospy: Any
    cameras_stopped: bool

    def _init_sim(self, stop_cameras_after_s: float | None, duration_s: float | None, image_encoding: str,
                  depth: bool) -> Any:
        import rospy
        import tf2_ros
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState

        self.rospy = rospy
        rospy.init_node("harvest_servo_sim", anonymous=False)
        self.stop_after, self.duration = stop_cameras_after_s, duration_s
        self.encoding, self.depth = image_encoding, depth
        self.pub_truth = rospy.Publisher(TRUTH_TOPIC, DiagnosticArray, queue_size=10)
        self.tf = tf2_ros.TransformBroadcaster()
        self.static_tf = tf2_ros.StaticTransformBroadcaster()
        self.JointState, self.DiagnosticArray = JointState, DiagnosticArray
        self.cameras_stopped = False
        return rospy

    def _camera_publishers(self, cameras: Iterable[str], depth_cameras: Iterable[str],
                           depth_info: bool = False) -> None:
        """``/camera_c/image_raw`` + ``camera_info`` of each camera, ``/camera_c/depth/image_raw`` (and its
        ``depth/camera_info`` with ``depth_info``) of each depth camera."""
        from sensor_msgs.msg import CameraInfo, Image

        rospy = self.rospy
        cameras = tuple(cameras)
        self.pub_img = {c: rospy.Publisher(image_topic(c), Image, queue_size=2) for c in cameras}
        self.pub_info = {c: rospy.Publisher(info_topic(c), CameraInfo, queue_size=2) for c in cameras}
        self.pub_depth = {c: rospy.Publisher(depth_topic(c), Image, queue_size=2) for c in depth_cameras}
        self.pub_depth_info = {c: rospy.Publisher(depth_info_topic(c), CameraInfo, queue_size=2)
                               for c in (self.pub_depth if depth_info else ())}

    def _publish_camera(self, camera: str, model: PinholeCamera, frame_id: str, stamp: float, rgb: Any,
                        depth: Any = None, depth_encoding: str = "32FC1") -> None:
        """One camera's frame: camera_info (and the depth's), the depth image (when ``self.depth``, a depth
        camera and ``depth`` is not None), then the colour image (``self.encoding``), all at ``stamp``."""
        info = model_to_camera_info(model, frame_id, stamp)
        self.pub_info[camera].publish(info)
        if self.depth and depth is not None and camera in self.pub_depth:
            if camera in self.pub_depth_info:
                self.pub_depth_info[camera].publish(info)
            self.pub_depth[camera].publish(depth_to_image(depth, stamp, frame_id, depth_encoding))
        self.pub_img[camera].publish(rgb_to_image(rgb, stamp, frame_id, self.encoding))

    def _publish_truth_values(self, stamp: float, name: str, message: str, values: Mapping[str, str]) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        st = DiagnosticStatus()
        st.name, st.level, st.message = name, DiagnosticStatus.OK, message
        st.values = [KeyValue(k, str(v)) for k, v in values.items()]
        arr = self.DiagnosticArray()
        arr.header.stamp = self.rospy.Time.from_sec(stamp)
        arr.status = [st]
        self.pub_truth.publish(arr)

    def _check_twist_frame(self, topic: str, frame: str, want: str) -> bool:
        if frame != want:
            self.rospy.logwarn_throttle(5.0, f"{topic}: frame_id {frame!r} is not {want!r}; ignored")
            return False
        return True

    def _run_realtime(self, dt: float, sim_time: Callable[[], float], step: Callable[[int, float], None]) -> int:
        """Until SIGINT, ``duration_s`` of sim time (0) or roscore goes away (1): ``step(k, stamp)`` every ``dt``
        of wall time (sim time follows the wall clock), the cameras stopped at ``stop_cameras_after_s``."""
        rospy = self.rospy
        k = 0
        t0 = time.monotonic()
        last_master = t0
        while not rospy.is_shutdown():
            stamp = rospy.Time.now().to_sec()
            if self.stop_after is not None and sim_time() >= self.stop_after and not self.cameras_stopped:
                self.cameras_stopped = True
                rospy.loginfo("sim: cameras stopped")
            step(k, stamp)
            k += 1
            if self.duration is not None and sim_time() >= self.duration:
                break
            now = time.monotonic()
            if now - last_master > 1.0:
                last_master = now
                if not master_online():
                    return 1
            delay = t0 + k * dt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        return 0


__all__ = ["BASE_FRAME", "DIAGNOSTICS_TOPIC", "INFO_TOLERANCE_PX", "MARKER_TOPIC", "TF_TIMEOUT_S", "TRUTH_TOPIC",
           "USE_CAMERA_INFO_PARAM", "RosNodeBase", "RosSimBase", "config_with_camera", "depth_info_topic",
           "depth_topic", "image_topic", "info_topic", "intrinsics_error_px", "lookup_pose_at", "master_online",
           "ms_text", "param_value", "same_model", "stamp_text"]
