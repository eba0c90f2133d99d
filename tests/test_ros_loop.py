"""End to end against a real roscore on loopback (issue 11): the sim and the node as subprocesses; the fruit is
reached, no command is published after the cameras stop for longer than the timeout (beyond the smooth halt), and
the latency is reported on the status topic. Skips (with the reason) where ROS 1 is not installed."""

from __future__ import annotations

import itertools
import threading
import time

import numpy as np
import pytest

from harvest_servo.ros.loopback import LoopbackGraph, ros_missing

pytestmark = [pytest.mark.skipif(ros_missing() is not None, reason=str(ros_missing())),
              pytest.mark.filterwarnings("ignore::DeprecationWarning")]  # rospy's notifyAll

STOP_AFTER_S = 9.0  # sim time at which the cameras stop (the loop reaches the fruit in ~6 s)
TIMEOUT_S = 0.3  # safety.timeout_s of ros_citrus
V_MAX, V_DECEL = 0.5, 2.0


def _values(msg) -> dict[str, str]:  # type: ignore[no-untyped-def]
    return {kv.key: kv.value for kv in msg.status[0].values} if msg.status else {}


def test_loop_closes_halts_and_reports_latency():
    with LoopbackGraph() as g:
        import rospy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import TwistStamped
        from sensor_msgs.msg import Image

        lock = threading.Lock()
        twists: list[tuple[float, float]] = []  # (arrival wall time, |v| + |w|)
        images: list[float] = []
        truth: list[dict[str, str]] = []
        diag: list[dict[str, str]] = []

        def on_twist(m):  # type: ignore[no-untyped-def]
            t = m.twist
            with lock:
                twists.append((time.time(), float(np.hypot(np.linalg.norm([t.linear.x, t.linear.y, t.linear.z]),
                                                           np.linalg.norm([t.angular.x, t.angular.y,
                                                                           t.angular.z])))))

        def on_image(_m):  # type: ignore[no-untyped-def]
            with lock:
                images.append(time.time())

        def on_diag(m):  # type: ignore[no-untyped-def]
            with lock:
                (truth if m.status and "sim" in m.status[0].name else diag).append(_values(m))

        rospy.init_node("harvest_servo_test_monitor", anonymous=True, disable_signals=True)
        subs = [rospy.Subscriber("/harvest_servo/cmd_twist", TwistStamped, on_twist, queue_size=100),
                rospy.Subscriber("/camera_hand/image_raw", Image, on_image, queue_size=1),
                rospy.Subscriber("/sim/truth", DiagnosticArray, on_diag, queue_size=100),
                rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=100)]
        node = g.harvest_servo("node", ["ros", "run", "ros_citrus"])
        time.sleep(1.0)  # the node subscribes before the first image
        sim = g.harvest_servo("sim", ["ros", "sim", "ros_citrus", "--stop-cameras-after", str(STOP_AFTER_S),
                                      "--no-depth"])
        try:
            deadline = time.time() + 60.0
            while time.time() < deadline:
                time.sleep(0.25)
                with lock:
                    stopped = bool(truth) and truth[-1].get("cameras_stopped") == "True"
                    last_img = images[-1] if images else None
                if stopped and last_img is not None and time.time() - last_img > 3.0:
                    break
                assert node.poll() is None, g.log("node")
                assert sim.poll() is None, g.log("sim")
            with lock:
                tw, im, tr, dg = list(twists), list(images), list(truth), list(diag)
            assert im and tw, f"no images or no commands\n{g.log('node')}\n{g.log('sim')}"
            assert tr[-1]["cameras_stopped"] == "True", tr[-1]
            # the fruit is reached (the sim's truth: |z - z_d| <= 20 mm, image error <= 20 px)
            assert tr[-1]["ever_reached"] == "True", tr[-1]
            assert abs(float(tr[-1]["depth_error_m"])) < 0.03, tr[-1]
            # after the cameras stop: only the smooth halt, never later than timeout + halt time (+ slack)
            t_stop = im[-1]
            late = [t for t, _ in tw if t > t_stop + TIMEOUT_S + V_MAX / V_DECEL + 0.5]
            assert not late, f"{len(late)} commands published {late[0] - t_stop:.2f} s after the last image"
            after = [n for t, n in tw if t > t_stop + TIMEOUT_S + 0.1]
            assert all(b <= a + 1e-12 for a, b in itertools.pairwise(after)), after
            # latency on the status topic
            lat = [d for d in dg if d.get("latency_median_ms", "nan") != "nan"]
            assert lat, dg[-3:]
            med, p99 = float(lat[-1]["latency_median_ms"]), float(lat[-1]["latency_p99_ms"])
            assert 0.0 < med <= p99 < 1000.0, lat[-1]
            assert dg[-1]["node_status"] in ("HALTED", "HALTING"), dg[-1]
            # SIGINT: both exit cleanly (0)
            assert g.stop(sim) == 0, g.log("sim")
            assert g.stop(node) == 0, g.log("node")
        finally:
            for s in subs:
                s.unregister()
            rospy.signal_shutdown("test done")
