"""rosbag record / replay (issue 11): a recorded run replayed into the node gives commands and the same detections
as live; a bag's images and tf export to the calibration format. The offline tests need only the rosbag Python
package; the live one records the sim and the node on a loopback roscore with ``rosbag record`` and replays the bag
into a fresh node with ``rosbag play --clock`` and ``use_sim_time``. Skips (with the reason) without ROS 1."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from harvest_servo.ros.loopback import LoopbackGraph, ros_missing

pytestmark = [pytest.mark.skipif(ros_missing() is not None, reason=str(ros_missing())),
              pytest.mark.filterwarnings("ignore::DeprecationWarning")]

LIVE_S = 3.0  # sim seconds recorded
TOL_PX = 1.0  # detections of the same image, live vs replayed (the colour detector's RANSAC draws may differ)


@pytest.fixture(scope="module")
def cfg():  # type: ignore[no-untyped-def]
    from harvest_servo.node.configs import ros_citrus_config

    return ros_citrus_config()


@pytest.fixture(scope="module")
def sim_bag(cfg, tmp_path_factory):  # type: ignore[no-untyped-def]
    from harvest_servo.ros.bag import write_sim_bag

    path = tmp_path_factory.mktemp("bag") / "sim.bag"
    live = write_sim_bag(path, cfg, 2.0)
    return path, live


def test_offline_replay_reproduces_the_live_run(cfg, sim_bag):  # type: ignore[no-untyped-def]
    from harvest_servo.ros.bag import detections_by_stamp, replay_bag

    path, live = sim_bag
    res = replay_bag(path, cfg)
    assert res.images == {"hand": 60, "fixed": 60}
    cmds = [o for o in res.commands if np.isfinite(o.image_stamp_s)]
    assert len(cmds) == len([o for o in live if o.publish]) == 60
    a, b = detections_by_stamp(live), detections_by_stamp(res.outputs)
    assert set(a) == set(b) and all(a[k].shape == b[k].shape for k in a)
    seen = [k for k in a if a[k].shape == (1, 2)]  # the fruit enters the hand camera's view during the rotation
    assert len(seen) >= 20
    assert max(float(np.max(np.abs(a[k] - b[k]))) for k in seen) == 0.0
    # the same clock, images and poses: the same commands
    lv = np.array([np.r_[o.v, o.w] for o in live if o.publish])
    rv = np.array([np.r_[o.v, o.w] for o in cmds])
    np.testing.assert_allclose(rv, lv, atol=1e-12)
    assert np.any(np.abs(lv) > 1e-3)


def test_replay_refuses_a_missing_bag(cfg, tmp_path):  # type: ignore[no-untyped-def]
    from harvest_servo.errors import InvalidParameterError
    from harvest_servo.ros.bag import replay_bag

    with pytest.raises(InvalidParameterError, match="bag"):
        replay_bag(tmp_path / "nope.bag", cfg)


def test_export_calibration_writes_images_and_poses_at_their_stamps(sim_bag, tmp_path):  # type: ignore
    import cv2

    from harvest_servo.calibration.pose_file import read_poses
    from harvest_servo.errors import InvalidParameterError
    from harvest_servo.ros.bag import export_calibration

    path, _ = sim_bag
    res = export_calibration(path, tmp_path / "cal", every=6)
    assert (res.written, res.skipped) == (10, 0)
    poses = read_poses(res.poses_path)
    assert [n for n, _ in poses] == [f"img_{k:03d}.png" for k in range(10)]
    img = cv2.imread(str(tmp_path / "cal" / "img_000.png"))
    assert img is not None and img.shape == (240, 320, 3)
    # the first image is at the start pose of the free flyer (the camera is the flange)
    from harvest_servo.config.presets import pose_of
    from harvest_servo.node.configs import ros_citrus_config

    P0 = pose_of(ros_citrus_config().robot.start_camera)
    np.testing.assert_allclose(poses[0][1].t, P0.t, atol=1e-9)
    np.testing.assert_allclose(poses[0][1].R, P0.R, atol=1e-9)
    assert not np.allclose(poses[-1][1].R, P0.R, atol=1e-4)  # the camera rotated while recording
    with pytest.raises(InvalidParameterError, match="image_topic"):
        export_calibration(path, tmp_path / "x", image_topic_name="/nope")


def _wait_subscribed(g: LoopbackGraph, topic: str, prefix: str, timeout_s: float = 30.0) -> None:
    import rosgraph

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        _, subs, _ = rosgraph.Master("/harvest_servo_probe", master_uri=g.env["ROS_MASTER_URI"]).getSystemState()
        if any(t == topic and any(n.startswith(prefix) for n in nodes) for t, nodes in subs):
            return
        time.sleep(0.2)
    raise AssertionError(f"no {prefix}* subscribed to {topic} within {timeout_s} s")


def _diag_detections(path: Path) -> tuple[dict[float, np.ndarray], int]:
    """Image stamp -> hand detections from the node's /diagnostics in a bag; and the number of twists."""
    import rosbag

    from harvest_servo.ros.node import parse_detections_text

    det: dict[float, np.ndarray] = {}
    twists = 0
    with rosbag.Bag(str(path)) as bag:
        for topic, msg, _ in bag.read_messages(topics=["/diagnostics", "/harvest_servo/cmd_twist"]):
            if topic == "/harvest_servo/cmd_twist":
                twists += 1
                continue
            v = {kv.key: kv.value for kv in msg.status[0].values}
            if v.get("node_status") == "RUNNING" and v.get("image_stamp_s", "nan") != "nan":
                det[round(float(v["image_stamp_s"]), 6)] = parse_detections_text(v["detections_hand_px"])
    return det, twists


def _compare(a: dict[float, np.ndarray], b: dict[float, np.ndarray]) -> tuple[int, float]:
    """How many images of ``a`` have the same number of detections in ``b``, and the largest difference (px)
    between their centroids (at least one image must have a detection)."""
    common = [k for k in a if k in b and a[k].shape == b[k].shape]
    err = max((float(np.max(np.abs(a[k] - b[k]))) for k in common if a[k].size), default=float("inf"))
    return len(common), err


def test_record_live_then_replay_into_the_node(cfg, tmp_path):  # type: ignore[no-untyped-def]
    from harvest_servo.ros.bag import NODE_TOPICS, SIM_TOPICS, detections_by_stamp, replay_bag

    live_bag, replay_bag_path = tmp_path / "live.bag", tmp_path / "replay.bag"
    with LoopbackGraph() as g:
        node = g.harvest_servo("node", ["ros", "run", "ros_citrus"])
        rec = g.spawn("record", ["rosbag", "record", "-q", "-O", str(live_bag), *SIM_TOPICS, *NODE_TOPICS])
        _wait_subscribed(g, "/camera_hand/image_raw", "/harvest_servo_node")
        _wait_subscribed(g, "/camera_hand/image_raw", "/record")
        sim = g.harvest_servo("sim", ["ros", "sim", "ros_citrus", "--no-depth", "--duration", str(LIVE_S)])
        sim.wait(60.0)
        assert sim.returncode == 0, g.log("sim")
        time.sleep(0.5)
        assert g.stop(rec) == 0, g.log("record")
        assert g.stop(node) == 0, g.log("node")
        assert live_bag.is_file(), g.log("record")
        live_det, live_twists = _diag_detections(live_bag)
        assert live_twists > 0.5 * LIVE_S * 30 and len(live_det) > 0.5 * LIVE_S * 30, (live_twists, len(live_det))

        # offline: the bag's inputs into a fresh core; the same detections as the live node's
        res = replay_bag(live_bag, cfg)
        assert res.images["hand"] > 0.8 * LIVE_S * 30 and len(res.commands) > 0.5 * res.images["hand"]
        n, err = _compare(live_det, detections_by_stamp(res.outputs))
        assert n > 0.8 * len(live_det) and err <= TOL_PX, (n, len(live_det), err)

        # on the wire: rosbag play --clock into a node on the bag's clock
        g.spawn("param", ["rosparam", "set", "/use_sim_time", "true"]).wait(30.0)
        node2 = g.harvest_servo("node2", ["ros", "run", "ros_citrus"])
        rec2 = g.spawn("record2", ["rosbag", "record", "-q", "-O", str(replay_bag_path), *NODE_TOPICS])
        _wait_subscribed(g, "/camera_hand/image_raw", "/harvest_servo_node")
        _wait_subscribed(g, "/diagnostics", "/record")
        play = g.spawn("play", ["rosbag", "play", "-q", "--clock", str(live_bag), "--topics", *SIM_TOPICS])
        play.wait(60.0)
        assert play.returncode == 0, g.log("play")
        time.sleep(1.0)
        assert g.stop(rec2) == 0, g.log("record2")
        assert node2.poll() is None, g.log("node2")
        assert g.stop(node2) == 0, g.log("node2")
        rep_det, rep_twists = _diag_detections(replay_bag_path)
        assert rep_twists > 0.5 * res.images["hand"], (rep_twists, res.images, g.log("node2"))
        n, err = _compare(live_det, rep_det)
        assert n > 0.7 * len(live_det) and err <= TOL_PX, (n, len(live_det), err)


def test_cli_replay_and_export(sim_bag, tmp_path, capsys):  # type: ignore[no-untyped-def]
    import json

    from harvest_servo.cli import main

    path, _ = sim_bag
    assert main(["ros", "replay", "ros_citrus", str(path)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["images"] == {"hand": 60, "fixed": 60} and summary["commands_from_images"] == 60
    assert main(["ros", "export-calibration", str(path), "--out", str(tmp_path / "c"), "--every", "30"]) == 0
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == ["img_000.png", "img_001.png", "poses.yaml"]
    assert main(["ros", "replay", "ros_citrus", str(tmp_path / "none.bag")]) == 2
    assert "argument BAG" in capsys.readouterr().err
