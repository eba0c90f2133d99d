"""rosbag record / replay of the node's topics and the calibration export (issue 11: "everything is recordable with
rosbag; a recorded bag can be replayed into the node").

* :data:`SIM_TOPICS` are the node's inputs (what the sim or a robot publishes), :data:`NODE_TOPICS` its outputs;
  ``rosbag record -O run.bag`` of both records a run (docs/ros.md).
* :func:`replay_bag` replays a bag's inputs into a fresh ROS-free node core, offline and deterministically (no
  roscore): the core's clock is the bag's record time of each message (what ``rosbag play --clock`` with
  ``use_sim_time`` gives a live node), the watchdog timer ticks at ``core.tick_period_s`` in between, tf (``/tf``,
  ``/tf_static``) fills a ``tf2_ros.Buffer`` and the hand camera's pose is looked up at the image's stamp (the
  latest one, counted in ``tf_latest_fallback``, only where the stamp is outside the bag's tf); the configuration is
  the calibration unless ``use_camera_info`` (the live node's ``~use_camera_info``). It returns every step's
  :class:`NodeOutput`.
* :func:`write_sim_bag` records a closed-loop run of the kinematic sim and a node core into a bag, offline (the
  same messages as ``ros sim`` + ``ros run``, stamped on the sim clock): a bag to test replay and export on.
* :func:`export_calibration` writes a bag's images of one topic and the ``base -> flange`` tf at each image's stamp
  in the neutral format of docs/calibration.md (``img_000.png`` ..., ``poses.yaml``, ``frame: base_T_flange``).

Sign convention: as the node's (camera twist in the CIH optical frame, Mehta 2016 (12), (20), (23)); poses are
``parent_T_child`` (``x_parent = R x_child + t``), m.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from harvest_servo.calibration.pose_file import poses_yaml
from harvest_servo.config.schema import RunConfig
from harvest_servo.errors import ConfigurationError, InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.logs.runlog import camera_frame
from harvest_servo.node.citrus_core import FIXED, HAND, CitrusNodeCore
from harvest_servo.node.records import CameraInfoRecord, CameraPose, ImageRecord, NodeOutput
from harvest_servo.node.synthetic import SyntheticCitrusSim
from harvest_servo.ros.common import INFO_TOLERANCE_PX, intrinsics_error_px, lookup_pose_at
from harvest_servo.ros.convert import (
    camera_info_to_model,
    depth_to_image,
    image_to_depth_m,
    image_to_rgb,
    model_to_camera_info,
    pose_to_transform,
    require_ros,
    rgb_to_image,
    stamp_of,
    transform_to_pose,
    twist_to_msg,
)
from harvest_servo.ros.node import BASE_FRAME, DIAGNOSTICS_TOPIC, TWIST_TOPIC, image_topic, info_topic

TF_TOPIC, TF_STATIC_TOPIC = "/tf", "/tf_static"
SIM_TOPICS: tuple[str, ...] = (image_topic(HAND), info_topic(HAND), image_topic(FIXED), info_topic(FIXED),
                               TF_TOPIC, TF_STATIC_TOPIC, "/joint_states")
NODE_TOPICS: tuple[str, ...] = (TWIST_TOPIC, DIAGNOSTICS_TOPIC, "/harvest_servo/markers")


def _open_bag(path: str | Path, mode: str = "r") -> Any:
    require_ros()
    import rosbag

    if mode == "r" and not Path(path).is_file():
        raise InvalidParameterError(f"bag = {str(path)!r} is not a readable file")
    try:
        return rosbag.Bag(str(path), mode)
    except (rosbag.ROSBagException, OSError) as exc:
        raise InvalidParameterError(f"bag = {str(path)!r} cannot be opened: {exc}") from exc


def _tf_buffer() -> Any:
    import rospy
    import tf2_ros

    return tf2_ros.Buffer(cache_time=rospy.Duration(3600.0), debug=False)


def _add_tf(buffer: Any, msg: Any, static: bool) -> None:
    for tr_bag in msg.transforms:  # the bag's own message classes -> geometry_msgs' (tf2 checks the types)
        tr = pose_to_transform(transform_to_pose(tr_bag), tr_bag.header.frame_id, tr_bag.child_frame_id,
                               stamp_of(tr_bag))
        if static:
            buffer.set_transform_static(tr, "rosbag")
        else:
            buffer.set_transform(tr, "rosbag")


def _lookup(buffer: Any, parent: str, child: str, stamp_s: float | None) -> SE3 | None:
    """``parent_T_child`` at ``stamp_s`` (interpolated); the latest one where ``stamp_s`` is None or outside the
    buffer; None when tf has no path (:func:`~harvest_servo.ros.common.lookup_pose_at`)."""
    return lookup_pose_at(buffer, parent, child, stamp_s)[0]


# --- replay ----------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ReplayResult:
    """What a replay produced: every step's output (images and timer ticks, in order), the number of images by
    camera, and the commands (outputs with ``publish``)."""

    outputs: tuple[NodeOutput, ...]
    images: dict[str, int]
    #: hand images whose stamp was outside the tf buffer (the latest transform was used)
    tf_latest_fallback: int = 0
    #: CameraInfo messages that disagreed with the configuration (their camera's images were ignored)
    camera_info_mismatch: int = 0

    @property
    def commands(self) -> tuple[NodeOutput, ...]:
        return tuple(o for o in self.outputs if o.publish)


class _BagClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def replay_bag(path: str | Path, cfg: RunConfig, *, base_frame: str = BASE_FRAME,
               core_factory: Callable[..., CitrusNodeCore] = CitrusNodeCore,
               use_camera_info: bool = False) -> ReplayResult:
    """Replay the inputs of the bag at ``path`` into a fresh node core built from ``cfg`` (module docstring). As the
    live node's ``~use_camera_info``: true makes the bag's CameraInfo the calibration; by default the configuration
    is, and a camera whose CameraInfo differs from it (:data:`~harvest_servo.ros.common.INFO_TOLERANCE_PX`) is
    ignored."""
    clock = _BagClock()
    core = core_factory(cfg, clock=clock)
    config_models = dict(core.models)
    info_ok: dict[str, bool] = {}
    fallbacks = mismatches = 0
    buffer = _tf_buffer()
    outputs: list[NodeOutput] = []
    images = {c: 0 for c in core.CAMERAS}
    topic_camera = {image_topic(c): c for c in core.CAMERAS}
    info_camera = {info_topic(c): c for c in core.CAMERAS}
    next_tick: float | None = None
    fixed_from_tf = False
    bag = _open_bag(path)
    try:
        for topic, msg, t in bag.read_messages(topics=[*topic_camera, *info_camera, TF_TOPIC, TF_STATIC_TOPIC]):
            now = float(t.to_sec())
            while next_tick is not None and next_tick <= now:
                clock.t = next_tick
                outputs.append(core.tick(None))
                next_tick += core.tick_period_s
            clock.t = now
            if next_tick is None:
                next_tick = now + core.tick_period_s
            if topic in (TF_TOPIC, TF_STATIC_TOPIC):
                _add_tf(buffer, msg, topic == TF_STATIC_TOPIC)
            elif topic in info_camera:
                camera, model = info_camera[topic], camera_info_to_model(msg)
                if not use_camera_info:
                    info_ok[camera] = intrinsics_error_px(model, config_models[camera]) <= INFO_TOLERANCE_PX
                    mismatches += not info_ok[camera]
                    model = config_models[camera]
                if info_ok.get(camera, True):
                    core.set_camera_info(CameraInfoRecord(camera, model, msg.header.frame_id))
            else:
                camera = topic_camera[topic]
                images[camera] += 1
                if not info_ok.get(camera, True):
                    continue
                stamp = stamp_of(msg)
                if camera == FIXED and not fixed_from_tf:
                    P = _lookup(buffer, base_frame, core.frame_ids[FIXED], None)
                    if P is not None:
                        core.set_fixed_pose(P)
                        fixed_from_tf = True
                pose = None
                if camera == HAND:
                    pose, fell_back = lookup_pose_at(buffer, base_frame, core.frame_ids[HAND], stamp)
                    fallbacks += fell_back
                out = core.on_image(ImageRecord(camera, stamp, image_to_rgb(msg), None, msg.header.frame_id),
                                    None if pose is None else CameraPose(stamp, pose))
                if out is not None:
                    outputs.append(out)
    finally:
        bag.close()
    return ReplayResult(tuple(outputs), images, fallbacks, mismatches)


# --- an offline recording of the sim + node loop --------------------------------------------------------------------
def write_sim_bag(path: str | Path, cfg: RunConfig, duration_s: float, *, t0_s: float = 1000.0,
                  with_node: bool = True, depth: bool = False) -> tuple[NodeOutput, ...]:
    """Run the kinematic sim (:class:`SyntheticCitrusSim`) for ``duration_s`` at the camera rate with a node core in
    the loop (``with_node``; its commands applied), and write what ``ros sim`` publishes (:data:`SIM_TOPICS`,
    images rgb8, tf) and the node's twists to ``path``, record time = stamp = ``t0_s`` + sim time. Returns the
    live core's outputs (the "live" detections a replay is compared with)."""
    if not (duration_s > 0 and np.isfinite(duration_s)):
        raise InvalidParameterError(f"duration_s = {duration_s!r} must be a positive number of seconds")
    import rospy
    from tf2_msgs.msg import TFMessage

    sim = SyntheticCitrusSim(cfg)
    clock = _BagClock()
    core = CitrusNodeCore(cfg, clock=clock) if with_node else None
    dt = 1.0 / cfg.cameras[HAND].rate_hz
    outs: list[NodeOutput] = []
    bag = _open_bag(path, "w")
    try:
        stamp = t0_s
        bag.write(TF_STATIC_TOPIC, TFMessage([pose_to_transform(sim.fixed_pose, BASE_FRAME, camera_frame(FIXED),
                                                                stamp)]), rospy.Time.from_sec(stamp))
        for k in range(round(duration_s / dt)):
            stamp = t0_s + k * dt
            rt = rospy.Time.from_sec(stamp)
            clock.t = stamp
            bag.write(TF_TOPIC, TFMessage([pose_to_transform(sim.pose, BASE_FRAME, camera_frame(HAND), stamp)]), rt)
            for c in (FIXED, HAND):
                frame = camera_frame(c)
                rgb, dep = sim.render(c)
                bag.write(info_topic(c), model_to_camera_info(sim.models[c], frame, stamp), rt)
                bag.write(image_topic(c), rgb_to_image(rgb, stamp, frame), rt)
                if depth:
                    bag.write(f"/camera_{c}/depth/image_raw", depth_to_image(dep, stamp, frame), rt)
                if core is not None:
                    out = core.on_image(ImageRecord(c, stamp, rgb, None, frame),
                                        CameraPose(stamp, sim.pose) if c == HAND else None)
                    if out is not None:
                        outs.append(out)
                        if out.publish:
                            sim.command(out.v, out.w, sim.t)
                            bag.write(TWIST_TOPIC, twist_to_msg(out.v, out.w, out.frame_id, out.stamp_s), rt)
            sim.step(dt)
    finally:
        bag.close()
    return tuple(outs)


# --- calibration export -----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExportResult:
    """``written`` images (with a pose), ``skipped`` images without a tf at their stamp, the poses file."""

    written: int
    skipped: int
    poses_path: Path


def bag_topics(path: str | Path) -> dict[str, str]:
    """Topic -> message type of a bag."""
    bag = _open_bag(path)
    try:
        return {k: v.msg_type for k, v in bag.get_type_and_topic_info().topics.items()}
    finally:
        bag.close()


def export_calibration(path: str | Path, out_dir: str | Path, *, image_topic_name: str = image_topic(HAND),
                       base_frame: str = BASE_FRAME, flange_frame: str | None = None, every: int = 1,
                       max_images: int | None = None, tolerance_s: float = 0.05) -> ExportResult:
    """Images of ``image_topic_name`` (colour, or depth as 16-bit mm PNG) and ``base_T_flange`` from tf at each
    image's stamp (interpolated; images farther than ``tolerance_s`` from any tf of the flange are skipped) into
    ``out_dir`` (``img_000.png`` ..., ``poses.yaml``). ``flange_frame`` defaults to the image's ``frame_id`` (a hand
    camera that is the flange, as the sim's free flyer); ``every`` keeps every n-th image."""
    if every < 1:
        raise InvalidParameterError(f"every = {every} must be >= 1")
    topics = bag_topics(path)
    if image_topic_name not in topics:
        raise InvalidParameterError(f"image_topic = {image_topic_name!r} is not in the bag; it has "
                                    f"{sorted(t for t, ty in topics.items() if ty == 'sensor_msgs/Image')}")
    import cv2

    buffer = _tf_buffer()
    tf_stamps: dict[str, list[float]] = {}
    bag = _open_bag(path)
    try:
        for topic, msg, _ in bag.read_messages(topics=[TF_TOPIC, TF_STATIC_TOPIC]):
            _add_tf(buffer, msg, topic == TF_STATIC_TOPIC)
            for tr in msg.transforms:
                tf_stamps.setdefault(tr.child_frame_id, []).append(
                    float("-inf") if topic == TF_STATIC_TOPIC else stamp_of(tr))
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        names: list[str] = []
        poses: list[SE3] = []
        skipped = 0
        for k, (_, msg, _) in enumerate(bag.read_messages(topics=[image_topic_name])):
            if k % every:
                continue
            if max_images is not None and len(names) >= max_images:
                break
            stamp, flange = stamp_of(msg), flange_frame or str(msg.header.frame_id)
            near = _near(tf_stamps.get(flange, ()), stamp, tolerance_s)
            P = _lookup_exact(buffer, base_frame, flange, stamp) if near else None
            if P is None:
                skipped += 1
                continue
            name = f"img_{len(names):03d}.png"
            if msg.encoding in ("16UC1", "32FC1"):
                d = image_to_depth_m(msg)
                img = np.where(np.isfinite(d), np.clip(np.round(d * 1000.0), 0, 65535), 0).astype(np.uint16)
            else:
                img = np.ascontiguousarray(image_to_rgb(msg)[..., ::-1])
            if not cv2.imwrite(str(out / name), img):
                raise ConfigurationError(f"cannot write {out / name}")
            names.append(name)
            poses.append(P)
    finally:
        bag.close()
    poses_path = out / "poses.yaml"
    poses_path.write_text(poses_yaml(names, poses), encoding="utf-8")
    return ExportResult(len(names), skipped, poses_path)


def _near(stamps: Iterable[float], t: float, tol: float) -> bool:
    s = np.asarray(list(stamps), float)
    return bool(s.size) and (bool(np.any(np.isneginf(s))) or float(np.min(np.abs(s - t))) <= tol)


def _lookup_exact(buffer: Any, parent: str, child: str, stamp_s: float) -> SE3 | None:
    import rospy

    try:
        return transform_to_pose(buffer.lookup_transform(parent, child, rospy.Time.from_sec(stamp_s)))
    except Exception:
        return None


def detections_by_stamp(outputs: Sequence[NodeOutput], camera: str = HAND) -> dict[float, np.ndarray]:
    """Image stamp (s, rounded to 1 us) -> the (N, 2) centroids (px) of ``camera``'s detections of that image."""
    res: dict[float, np.ndarray] = {}
    for o in outputs:
        if np.isfinite(o.image_stamp_s) and camera in o.detections:
            res[round(o.image_stamp_s, 6)] = np.array(
                [np.asarray(d.centroid_px, float).reshape(-1, 2)[0] for d in o.detections[camera]]).reshape(-1, 2)
    return res


__all__ = ["NODE_TOPICS", "SIM_TOPICS", "TF_STATIC_TOPIC", "TF_TOPIC", "ExportResult", "ReplayResult", "bag_topics",
           "detections_by_stamp", "export_calibration", "replay_bag", "write_sim_bag"]
