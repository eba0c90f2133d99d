"""``ros sim ros_citrus --world mujoco`` against a real roscore (issue 11): the rendered hand and fixed images arrive
(their size the camera_info's), and a camera twist published on ``/harvest_servo/cmd_twist`` moves the Panda (its
joints and the hand camera, forward along the optical axis); without a twist it holds. Skips where ROS 1 or an
OpenGL backend for MuJoCo is missing."""

from __future__ import annotations

import os
import sys
import time

import numpy as np
import pytest

from harvest_servo.ros.loopback import LoopbackGraph, ros_missing
from harvest_servo.ros.monitor import read_jsonl

pytestmark = [pytest.mark.skipif(ros_missing() is not None, reason=str(ros_missing())),
              pytest.mark.filterwarnings("ignore::DeprecationWarning")]

V_FORWARD = 0.05  # m/s along the hand camera's optical axis


def _gl_missing() -> str | None:
    from harvest_servo.ros.mujoco_sim import mujoco_missing

    return mujoco_missing()


def test_mujoco_world_publishes_cameras_and_follows_a_twist():
    why = _gl_missing()
    if why is not None:
        pytest.skip(why)
    with LoopbackGraph() as g:
        path = os.path.join(g.home, "monitor.jsonl")
        mon = g.spawn("monitor", [sys.executable, "-m", "harvest_servo.ros.monitor", path,
                                  "/camera_hand/image_raw:sensor_msgs/Image",
                                  "/camera_fixed/image_raw:sensor_msgs/Image",
                                  "/camera_hand/camera_info:sensor_msgs/CameraInfo",
                                  "/camera_fixed/camera_info:sensor_msgs/CameraInfo",
                                  "/joint_states:sensor_msgs/JointState", "/sim/truth:diagnostic_msgs/DiagnosticArray"])

        def rows(topic: str) -> list[dict]:  # type: ignore[type-arg]
            return [r for r in read_jsonl(path) if r["topic"] == topic]

        def joints() -> list[np.ndarray]:
            return [np.asarray(r["position"], float) for r in rows("/joint_states")]

        def truth() -> list[dict[str, str]]:
            return [r["values"] for r in rows("/sim/truth")]

        sim = g.harvest_servo("sim", ["ros", "sim", "ros_citrus", "--world", "mujoco", "--no-depth"])
        try:
            deadline = time.time() + 90.0
            ready = False
            while time.time() < deadline and not ready:
                time.sleep(0.5)
                ready = all(len(rows(f"/camera_{c}/image_raw")) >= 5 and rows(f"/camera_{c}/camera_info")
                            for c in ("hand", "fixed")) and len(joints()) >= 5
                assert sim.poll() is None, g.log("sim")
            assert ready, f"no images / joint states\n{g.log('sim')}"
            for c in ("hand", "fixed"):
                img, info = rows(f"/camera_{c}/image_raw")[-1], rows(f"/camera_{c}/camera_info")[-1]
                assert (img["width"], img["height"]) == (info["width"], info["height"]) and img["encoding"] == "rgb8"
            # no twist: the arm holds (the servos against gravity)
            time.sleep(1.0)
            p_rest = np.array([float(x) for x in truth()[-1]["camera_m"].split(",")])
            time.sleep(1.0)
            q_hold, truth_hold = joints()[-1], truth()[-1]
            p_hold = np.array([float(x) for x in truth_hold["camera_m"].split(",")])
            assert np.linalg.norm(p_hold - p_rest) < 0.01, (p_rest, p_hold)
            # a forward twist at 30 Hz for about 2 s
            pub = g.spawn("pub", ["rostopic", "pub", "-r", "30", "/harvest_servo/cmd_twist",
                                  "geometry_msgs/TwistStamped",
                                  f"{{header: {{frame_id: camera_hand}}, twist: {{linear: {{z: {V_FORWARD}}}}}}}"])
            t_end = time.time() + 30.0
            while time.time() < t_end and int(truth()[-1]["twists_received"]) < 60:
                time.sleep(0.1)
            g.stop(pub)
            time.sleep(1.0)
            q_moved, tr = joints()[-1], truth()[-1]
            p_moved = np.array([float(x) for x in tr["camera_m"].split(",")])
            n = int(tr["twists_received"])
            assert n >= 60, tr
            assert float(np.max(np.abs(q_moved - q_hold))) > 0.01, (q_hold, q_moved)
            axis = np.array([float(x) for x in truth_hold["camera_axis"].split(",")])
            forward = float((p_moved - p_hold) @ axis)  # nominal 0.05 m/s x n / 30 s
            assert 0.3 * V_FORWARD * n / 30 < forward < 2.0 * V_FORWARD * n / 30, (forward, n, p_hold, p_moved)
            assert sim.poll() is None, g.log("sim")
            assert g.stop(sim) == 0, g.log("sim")
        finally:
            g.stop(mon)
