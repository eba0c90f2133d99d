"""harvest_servo.ros.common (issue 11): the hand camera's tf at the image stamp (the latest only outside the buffer,
counted), ``~use_camera_info`` (the configuration is the calibration unless asked), in the nodes and the bag replay.
No roscore needed; skips where ROS 1 is not installed."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from harvest_servo.ros.loopback import ros_missing

pytestmark = [pytest.mark.skipif(ros_missing() is not None, reason=str(ros_missing())),
              pytest.mark.filterwarnings("ignore::DeprecationWarning")]


class _Rospy:
    """rospy's logging, counted (the node methods under test run without init_node)."""

    def __init__(self) -> None:
        import rospy

        self.Time, self.Duration = rospy.Time, rospy.Duration
        self.warnings: list[str] = []

    def logwarn_throttle(self, _period: float, text: str) -> None:
        self.warnings.append(text)

    def loginfo(self, _text: str) -> None:
        pass


def _tf(x: float, stamp: float, child: str = "camera_hand") -> Any:
    from harvest_servo.geometry.se3 import SE3
    from harvest_servo.ros.convert import pose_to_transform

    return pose_to_transform(SE3(np.eye(3), np.array([x, 0.0, 0.0])), "base", child, stamp)


def _buffer() -> Any:
    import rospy
    import tf2_ros

    buf = tf2_ros.Buffer(cache_time=rospy.Duration(100.0), debug=False)
    buf.set_transform(_tf(0.0, 10.0), "test")
    buf.set_transform(_tf(1.0, 11.0), "test")
    return buf


def test_lookup_is_at_the_stamp_and_falls_back_only_outside_the_buffer():
    from harvest_servo.errors import InvalidParameterError
    from harvest_servo.ros.common import lookup_pose_at

    buf = _buffer()
    for stamp, x in ((10.0, 0.0), (10.25, 0.25), (11.0, 1.0)):
        P, fell_back = lookup_pose_at(buf, "base", "camera_hand", stamp)
        assert P is not None and not fell_back
        np.testing.assert_allclose(np.asarray(P.t).reshape(3), [x, 0.0, 0.0], atol=1e-9)
    P, fell_back = lookup_pose_at(buf, "base", "camera_hand", 12.0)  # newer than the buffer: the latest
    assert fell_back and P is not None and abs(float(np.asarray(P.t).reshape(3)[0]) - 1.0) < 1e-9
    P, fell_back = lookup_pose_at(buf, "base", "camera_hand", None)  # asked for the latest: no fallback
    assert P is not None and not fell_back
    assert lookup_pose_at(buf, "base", "nowhere", 10.5) == (None, False)
    with pytest.raises(InvalidParameterError, match="timeout_s"):
        lookup_pose_at(buf, "base", "camera_hand", 10.5, timeout_s=-1.0)


def test_node_lookup_counts_the_fallback_and_waits_briefly():
    import rospy.rostime

    from harvest_servo.ros.common import RosNodeBase

    rospy.rostime.set_rostime_initialized(True)  # the wall clock, for the lookup's timeout
    node = RosNodeBase()
    node.rospy, node.counts = _Rospy(), {"tf_latest_fallback": 0}
    buf = _buffer()
    P = node._lookup(buf, "camera_hand", 10.5)
    assert P is not None and abs(float(np.asarray(P.t).reshape(3)[0]) - 0.5) < 1e-9
    assert node.counts["tf_latest_fallback"] == 0
    P = node._lookup(buf, "camera_hand", 20.0)
    assert P is not None and node.counts["tf_latest_fallback"] == 1
    assert "outside the tf buffer" in node.rospy.warnings[-1]


def _hand_info(cfg: Any, dfx: float) -> Any:
    from harvest_servo.cameras.pinhole import PinholeCamera
    from harvest_servo.config.presets import to_camera
    from harvest_servo.ros.convert import model_to_camera_info

    c = to_camera(cfg, "hand")
    return model_to_camera_info(PinholeCamera(c.fx + dfx, c.fy, c.u0, c.v0, c.width, c.height, c.distortion),
                                "camera_hand", 1.0)


def _write_bag(path: Path, cfg: Any, dfx: float) -> None:
    """tf base -> camera_hand at 1 s (x = 0) and 2 s (x = 1 m); hand images stamped 1.5 s and 2.5 s."""
    import rosbag
    import rospy
    from tf2_msgs.msg import TFMessage

    from harvest_servo.config.presets import to_camera
    from harvest_servo.ros.convert import rgb_to_image

    cam = to_camera(cfg, "hand")
    rgb = np.zeros((cam.height, cam.width, 3), np.uint8)
    with rosbag.Bag(str(path), "w") as bag:
        bag.write("/camera_hand/camera_info", _hand_info(cfg, dfx), rospy.Time.from_sec(0.9))
        bag.write("/tf", TFMessage([_tf(0.0, 1.0)]), rospy.Time.from_sec(1.0))
        bag.write("/tf", TFMessage([_tf(1.0, 2.0)]), rospy.Time.from_sec(2.0))
        bag.write("/camera_hand/image_raw", rgb_to_image(rgb, 1.5, "camera_hand"), rospy.Time.from_sec(2.01))
        bag.write("/camera_hand/image_raw", rgb_to_image(rgb, 2.5, "camera_hand"), rospy.Time.from_sec(2.6))


def _recording_factory(poses: list[tuple[float, float]], models: list[float]) -> Any:
    from harvest_servo.node.citrus_core import CitrusNodeCore

    class Recording(CitrusNodeCore):
        def on_image(self, image, pose):  # type: ignore[no-untyped-def]
            poses.append((image.stamp_s, float("nan") if pose is None else float(np.asarray(pose.pose.t)[0])))
            models.append(float(self.models["hand"].fx))
            return super().on_image(image, pose)

    return Recording


def test_replay_uses_the_pose_at_the_image_stamp(tmp_path):
    from harvest_servo.node.configs import ros_citrus_config
    from harvest_servo.ros.bag import replay_bag

    cfg = ros_citrus_config()
    _write_bag(tmp_path / "tf.bag", cfg, 0.0)
    poses: list[tuple[float, float]] = []
    res = replay_bag(tmp_path / "tf.bag", cfg, core_factory=_recording_factory(poses, []))
    assert [round(s, 6) for s, _ in poses] == [1.5, 2.5]
    assert abs(poses[0][1] - 0.5) < 1e-9  # interpolated at 1.5 s, not the latest (1 m)
    assert abs(poses[1][1] - 1.0) < 1e-9  # 2.5 s is past the bag's tf: the latest, counted
    assert res.tf_latest_fallback == 1 and res.camera_info_mismatch == 0


def test_replay_camera_info_is_the_calibration_only_when_asked(tmp_path):
    from harvest_servo.node.configs import ros_citrus_config
    from harvest_servo.ros.bag import replay_bag

    cfg = ros_citrus_config()
    fx = float(_hand_info(cfg, 0.0).K[0])
    _write_bag(tmp_path / "info.bag", cfg, 10.0)
    poses: list[tuple[float, float]] = []
    models: list[float] = []
    res = replay_bag(tmp_path / "info.bag", cfg, core_factory=_recording_factory(poses, models))
    assert poses == [] and res.camera_info_mismatch == 1 and res.images["hand"] == 2  # ignored, counted
    res = replay_bag(tmp_path / "info.bag", cfg, core_factory=_recording_factory(poses, models),
                     use_camera_info=True)
    assert len(poses) == 2 and models == [fx + 10.0, fx + 10.0] and res.camera_info_mismatch == 0


def test_citrus_node_camera_info_policy():
    from harvest_servo.node.citrus_core import CitrusNodeCore
    from harvest_servo.node.configs import ros_citrus_config
    from harvest_servo.ros.node import RosCitrusNode

    cfg = ros_citrus_config()
    fx = float(_hand_info(cfg, 0.0).K[0])
    for use, want_fx, ok in ((False, fx, False), (True, fx + 10.0, True)):
        node = object.__new__(RosCitrusNode)
        node.rospy, node.lock, node.use_camera_info = _Rospy(), threading.Lock(), use
        node.core = CitrusNodeCore(cfg, clock=lambda: 0.0)
        node.config_models, node.info_ok = dict(node.core.models), {}
        node.counts = {"camera_info_mismatch": 0, "tf_latest_fallback": 0}
        node._on_info(_hand_info(cfg, 10.0), "hand")
        assert node.core.models["hand"].fx == pytest.approx(want_fx)
        assert node.info_ok.get("hand", True) is ok and node.counts["camera_info_mismatch"] == int(not ok)
        if not ok:
            assert node._image_rgb(object(), "hand") is None  # its images are ignored
        node._on_info(_hand_info(cfg, 0.3), "hand")  # within 0.5 px: accepted, the configuration's model kept
        if not use:
            assert node.info_ok["hand"] and node.core.models["hand"].fx == pytest.approx(fx)


def test_tomato_node_camera_info_policy():
    from harvest_servo.cameras.pinhole import PinholeCamera
    from harvest_servo.node.configs import ros_tomato_config
    from harvest_servo.ros.convert import model_to_camera_info
    from harvest_servo.ros.tomato_node import RosTomatoNode, tomato_core

    cfg = ros_tomato_config()
    for use in (False, True):
        node = object.__new__(RosTomatoNode)
        node.rospy, node.lock, node.use_camera_info, node.cfg = _Rospy(), threading.Lock(), use, cfg
        node.core = tomato_core(cfg, lambda: 0.0)
        node.info_ok = {}
        node.counts = {"camera_info_mismatch": 0, "unpaired_eth": 0, "camera_info_rebuilds": 0}
        c = node.core.models["eih"]
        got = PinholeCamera(c.fx + 8.0, c.fy + 8.0, c.u0, c.v0, c.width, c.height, c.distortion)
        node._on_info(model_to_camera_info(got, "camera_eih", 1.0), "eih")
        if use:
            assert node.core.models["eih"].fx == pytest.approx(c.fx + 8.0)
            assert node.cfg.cameras["eih"].intrinsics.fx == pytest.approx(c.fx + 8.0)
            assert node.info_ok["eih"] and node.counts["camera_info_rebuilds"] == 1
            node._on_info(model_to_camera_info(got, "camera_eih", 2.0), "eih")  # the same again: no rebuild
            assert node.counts["camera_info_rebuilds"] == 1
        else:
            assert node.core.models["eih"].fx == pytest.approx(c.fx)
            assert not node.info_ok["eih"] and node.counts["camera_info_mismatch"] == 1
            assert "use_camera_info" in node.rospy.warnings[-1]
