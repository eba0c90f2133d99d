"""Conversions between ROS 1 messages and the package's values (SI units; pixels suffixed ``_px``).

* ``sensor_msgs/Image`` <-> numpy: encodings ``rgb8``, ``bgr8`` (H, W, 3 uint8), ``mono8`` (H, W uint8), ``16UC1``
  (H, W uint16, depth in mm by the ROS convention REP 118), ``32FC1`` (H, W float32, depth in m); rows padded to
  ``step`` bytes and big-endian data (``is_bigendian``) are read correctly; written messages are little-endian
  with ``step = width * pixel size``. :func:`image_to_rgb` gives RGB order, :func:`image_to_depth_m` metres.
* ``sensor_msgs/CameraInfo`` <-> :class:`~harvest_servo.cameras.pinhole.PinholeCamera`: ``K``, size, ``plumb_bob``
  distortion ``D = [k1, k2, p1, p2, k3]`` (OpenCV order); ``R`` identity and ``P = [K | 0]`` (a monocular camera).
* ``geometry_msgs/TwistStamped`` <-> ``(v (3,), w (3,), frame_id, stamp_s)``: the camera twist in the camera frame
  ``frame_id`` (the seed's laws (12), (20), (23) of Mehta 2016).
* ``geometry_msgs/TransformStamped`` <-> :class:`~harvest_servo.geometry.se3.SE3` (``parent_T_child``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import ConfigurationError, InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import project_to_so3

try:  # Debian's python3-rospy and message packages (scripts/ensure_ros.sh)
    import rospy
    from geometry_msgs.msg import TransformStamped, TwistStamped
    from sensor_msgs.msg import CameraInfo, Image

    ROS_IMPORT_ERROR: str | None = None
except ImportError as exc:  # pragma: no cover - depends on the machine
    ROS_IMPORT_ERROR = f"ROS 1 Python packages are not importable ({exc}); run: sh scripts/ensure_ros.sh"

#: encoding -> (numpy dtype, channels)
ENCODINGS: dict[str, tuple[str, int]] = {"rgb8": ("u1", 3), "bgr8": ("u1", 3), "mono8": ("u1", 1),
                                         "16UC1": ("u2", 1), "32FC1": ("f4", 1)}


def require_ros() -> None:
    """Raise :class:`ConfigurationError` (what to install) when the ROS packages do not import."""
    if ROS_IMPORT_ERROR is not None:
        raise ConfigurationError(ROS_IMPORT_ERROR)


def _time(stamp_s: float) -> Any:
    return rospy.Time.from_sec(max(0.0, float(stamp_s)))


def stamp_of(msg: Any) -> float:
    """``msg.header.stamp`` in s."""
    return float(msg.header.stamp.to_sec())


# --- Image ---------------------------------------------------------------------------------------------------------
def image_to_array(msg: Any) -> np.ndarray:
    """The pixels of ``msg`` as an (H, W) or (H, W, 3) array in the encoding's own channel order and dtype."""
    enc = str(msg.encoding)
    if enc not in ENCODINGS:
        raise InvalidParameterError(f"image.encoding = {enc!r} is not supported; valid: {sorted(ENCODINGS)}")
    kind, ch = ENCODINGS[enc]
    dt = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * ch * dt.itemsize
    if step < row:
        raise InvalidParameterError(f"image.step = {step} bytes is shorter than width * pixel size = {row}")
    data = msg.data if isinstance(msg.data, (bytes, bytearray)) else bytes(msg.data)
    if len(data) < h * step:
        raise InvalidParameterError(f"image.data has {len(data)} bytes; height * step = {h * step} needed")
    buf = np.frombuffer(data, np.uint8, count=h * step).reshape(h, step)[:, :row]
    arr = np.ascontiguousarray(buf).view(dt).reshape((h, w, ch) if ch > 1 else (h, w))
    return arr.astype(dt.newbyteorder("="), copy=False)


def image_to_rgb(msg: Any) -> np.ndarray:
    """An ``rgb8`` / ``bgr8`` / ``mono8`` image as (H, W, 3) uint8 in RGB order."""
    a = image_to_array(msg)
    if msg.encoding == "bgr8":
        return np.ascontiguousarray(a[..., ::-1])
    if msg.encoding == "mono8":
        return np.repeat(a[..., None], 3, axis=-1)
    if msg.encoding != "rgb8":
        raise InvalidParameterError(f"image.encoding = {msg.encoding!r} is not a colour image; valid: rgb8, bgr8, "
                                    "mono8")
    return a


def image_to_depth_m(msg: Any) -> np.ndarray:
    """A ``32FC1`` (m) or ``16UC1`` (mm, 0 = no return) depth image as (H, W) float32 metres (NaN = no return)."""
    a = image_to_array(msg)
    if msg.encoding == "32FC1":
        return a.astype(np.float32, copy=False)
    if msg.encoding == "16UC1":
        d = a.astype(np.float32) / 1000.0
        d[a == 0] = np.nan
        return d
    raise InvalidParameterError(f"image.encoding = {msg.encoding!r} is not a depth image; valid: 16UC1, 32FC1")


def array_to_image(arr: np.ndarray, encoding: str, stamp_s: float = 0.0, frame_id: str = "") -> Any:
    """A ``sensor_msgs/Image`` of ``arr`` (its layout must match ``encoding``; little-endian, unpadded)."""
    require_ros()
    if encoding not in ENCODINGS:
        raise InvalidParameterError(f"encoding = {encoding!r} is not supported; valid: {sorted(ENCODINGS)}")
    kind, ch = ENCODINGS[encoding]
    a = np.asarray(arr)
    if a.ndim != (3 if ch > 1 else 2) or (ch > 1 and a.shape[2] != ch):
        raise InvalidParameterError(f"an image of shape {a.shape} does not fit encoding {encoding!r}")
    a = np.ascontiguousarray(a.astype(np.dtype(kind).newbyteorder("<"), copy=False))
    msg = Image()
    msg.header.stamp = _time(stamp_s)
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(a.shape[0]), int(a.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(a.shape[1] * ch * a.dtype.itemsize)
    msg.data = a.tobytes()
    return msg


def rgb_to_image(rgb: np.ndarray, stamp_s: float = 0.0, frame_id: str = "", encoding: str = "rgb8") -> Any:
    """RGB (H, W, 3) uint8 -> ``rgb8`` or ``bgr8`` Image."""
    if encoding == "bgr8":
        return array_to_image(np.asarray(rgb)[..., ::-1], "bgr8", stamp_s, frame_id)
    return array_to_image(rgb, encoding, stamp_s, frame_id)


def depth_to_image(depth_m: np.ndarray, stamp_s: float = 0.0, frame_id: str = "", encoding: str = "32FC1") -> Any:
    """Depth (H, W) m -> ``32FC1`` (m, NaN kept) or ``16UC1`` (mm, NaN and out of range -> 0)."""
    d = np.asarray(depth_m, np.float64)
    if encoding == "16UC1":
        mm = np.where(np.isfinite(d) & (d > 0) & (d < 65.535), np.round(d * 1000.0), 0.0)
        return array_to_image(mm.astype(np.uint16), "16UC1", stamp_s, frame_id)
    return array_to_image(d.astype(np.float32), encoding, stamp_s, frame_id)


# --- CameraInfo ----------------------------------------------------------------------------------------------------
def camera_info_to_model(msg: Any) -> PinholeCamera:
    """``sensor_msgs/CameraInfo`` -> :class:`PinholeCamera` (``plumb_bob``; an empty ``D`` is no distortion)."""
    D = list(msg.D)
    model = str(msg.distortion_model or "plumb_bob")
    if model != "plumb_bob" and D:
        raise InvalidParameterError(f"camera_info.distortion_model = {model!r} is not supported; valid: plumb_bob")
    if D and len(D) != 5:
        raise InvalidParameterError(f"camera_info.D has {len(D)} entries; plumb_bob needs 5 (k1, k2, p1, p2, k3)")
    return PinholeCamera.from_camera_info({"K": list(msg.K), "D": D, "width": int(msg.width),
                                           "height": int(msg.height), "distortion_model": "plumb_bob"})


def model_to_camera_info(cam: PinholeCamera, frame_id: str = "", stamp_s: float = 0.0) -> Any:
    """:class:`PinholeCamera` -> ``sensor_msgs/CameraInfo`` (``plumb_bob``, ``R = I``, ``P = [K | 0]``)."""
    require_ros()
    d = cam.to_camera_info(frame_id)
    msg = CameraInfo()
    msg.header.stamp = _time(stamp_s)
    msg.header.frame_id = frame_id
    msg.width, msg.height = int(d["width"]), int(d["height"])
    msg.distortion_model = "plumb_bob"
    msg.D = [float(x) for x in d["D"]]
    msg.K = [float(x) for x in d["K"]]
    msg.R = [float(x) for x in d["R"]]
    msg.P = [float(x) for x in d["P"]]
    return msg


# --- TwistStamped, TransformStamped --------------------------------------------------------------------------------
def twist_to_msg(v: np.ndarray, w: np.ndarray, frame_id: str, stamp_s: float) -> Any:
    """The camera twist ``[v (m/s), w (rad/s)]`` in ``frame_id`` -> ``geometry_msgs/TwistStamped``."""
    require_ros()
    v, w = np.asarray(v, float).reshape(3), np.asarray(w, float).reshape(3)
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(w))):
        raise InvalidParameterError("twist: v and w must be finite (a controller never emits NaN)")
    msg = TwistStamped()
    msg.header.stamp = _time(stamp_s)
    msg.header.frame_id = frame_id
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(x) for x in v)
    msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z = (float(x) for x in w)
    return msg


def twist_from_msg(msg: Any) -> tuple[np.ndarray, np.ndarray, str, float]:
    """``TwistStamped`` -> ``(v, w, frame_id, stamp_s)``."""
    t = msg.twist
    return (np.array([t.linear.x, t.linear.y, t.linear.z], float),
            np.array([t.angular.x, t.angular.y, t.angular.z], float), str(msg.header.frame_id), stamp_of(msg))


def quaternion_to_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    q = np.array([w, x, y, z], float)
    n = float(np.linalg.norm(q))
    if not n > 0:
        raise InvalidParameterError("transform.rotation is a zero quaternion")
    w, x, y, z = q / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def matrix_to_quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """A rotation matrix -> ``(x, y, z, w)``, ``w >= 0``."""
    R = project_to_so3(np.asarray(R, float))
    tr = float(np.trace(R))
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = np.zeros(4)
        q[i] = s / 4
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
        q[3] = (R[k, j] - R[j, k]) / s
    if q[3] < 0:
        q = -q
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def pose_to_transform(pose: SE3, parent: str, child: str, stamp_s: float) -> Any:
    """``parent_T_child`` -> ``geometry_msgs/TransformStamped``."""
    require_ros()
    msg = TransformStamped()
    msg.header.stamp = _time(stamp_s)
    msg.header.frame_id, msg.child_frame_id = parent, child
    t = np.asarray(pose.t, float).reshape(3)
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = (float(x) for x in t)
    r = msg.transform.rotation
    r.x, r.y, r.z, r.w = matrix_to_quaternion(np.asarray(pose.R, float).reshape(3, 3))
    return msg


def transform_to_pose(msg: Any) -> SE3:
    """``TransformStamped`` (or ``Transform``) -> :class:`SE3` ``parent_T_child``."""
    tr = getattr(msg, "transform", msg)
    r, t = tr.rotation, tr.translation
    return SE3(quaternion_to_matrix(r.x, r.y, r.z, r.w), np.array([t.x, t.y, t.z], float))


__all__ = ["ENCODINGS", "ROS_IMPORT_ERROR", "array_to_image", "camera_info_to_model", "depth_to_image",
           "image_to_array", "image_to_depth_m", "image_to_rgb", "matrix_to_quaternion", "model_to_camera_info",
           "pose_to_transform", "quaternion_to_matrix", "require_ros", "rgb_to_image", "stamp_of",
           "transform_to_pose", "twist_from_msg", "twist_to_msg"]
