"""The tomato SCARA (Wang et al.) end to end against a real roscore on loopback (issue 11): ``ros sim ros_tomato``
(synthetic ETH RGB + 16UC1 depth and EIH cameras, the kinematic tomato world) and ``ros run ros_tomato`` as
subprocesses. The event converges (the true EIH error below the law's threshold (8)) through ``sensor_msgs/JointState``
setpoints; when the cameras stop during a slow move, at most one hold setpoint follows, none later than the timeout
(plus slack), and the arm stops. Skips (with the reason) where ROS 1 is not installed."""

from __future__ import annotations

import importlib.util
import os
import sys
import threading
import time

import numpy as np
import pytest

from harvest_servo.node.tomato_sim import JOINT_NAMES
from harvest_servo.ros.loopback import LoopbackGraph, ros_missing
from harvest_servo.ros.monitor import read_jsonl

pytestmark = [pytest.mark.skipif(ros_missing() is not None, reason=str(ros_missing())),
              pytest.mark.filterwarnings("ignore::DeprecationWarning")]  # rospy's notifyAll

TIMEOUT_S = 0.5  # safety.timeout_s of ros_tomato
SLACK_S = 1.0  # the node's tick period, scheduling on a loaded 2-core machine


TOPICS = ["/harvest_servo/joint_command:sensor_msgs/JointState",
          "/harvest_servo/joint_trajectory:trajectory_msgs/JointTrajectory",
          "/camera_eih/image_raw:sensor_msgs/Image", "/sim/truth:diagnostic_msgs/DiagnosticArray",
          "/diagnostics:diagnostic_msgs/DiagnosticArray"]


class Monitor:
    """The graph's topics, recorded by a ``harvest_servo.ros.monitor`` subprocess (rospy inits once per process)."""

    def __init__(self, g: LoopbackGraph) -> None:
        self.g, self.n = g, 0
        self.lock = threading.Lock()
        self.has_trajectory = importlib.util.find_spec("trajectory_msgs") is not None
        self.start()

    def start(self) -> None:
        self.n += 1
        self.path = os.path.join(self.g.home, f"monitor{self.n}.jsonl")
        self.proc = self.g.spawn(f"monitor{self.n}", [sys.executable, "-m", "harvest_servo.ros.monitor", self.path,
                                                      *TOPICS])
        time.sleep(1.0)

    def clear(self) -> None:
        self.g.stop(self.proc)
        self.start()

    def _rows(self, topic: str) -> list[dict]:  # type: ignore[type-arg]
        return [r for r in read_jsonl(self.path) if r["topic"] == topic]

    @property
    def setpoints(self) -> list[tuple[float, list[str], np.ndarray]]:
        return [(r["wall_s"], r["name"], np.asarray(r["position"], float))
                for r in self._rows("/harvest_servo/joint_command")]

    @property
    def trajectories(self) -> list[tuple[list[str], np.ndarray]]:
        return [(r["name"], np.asarray(r["position"], float)) for r in self._rows("/harvest_servo/joint_trajectory")]

    @property
    def images(self) -> list[float]:
        return [r["wall_s"] for r in self._rows("/camera_eih/image_raw")]

    @property
    def truth(self) -> list[dict[str, str]]:
        return [r["values"] for r in self._rows("/sim/truth")]

    @property
    def diag(self) -> list[dict[str, str]]:
        return [r["values"] for r in self._rows("/diagnostics") if "tomato" in r["name"]]

    def close(self) -> None:
        self.g.stop(self.proc)


@pytest.fixture(scope="module")
def graph():  # type: ignore[no-untyped-def]
    """One roscore for the module and a recorder process."""
    with LoopbackGraph() as g:
        mon = Monitor(g)
        try:
            yield g, mon
        finally:
            mon.close()


def test_tomato_event_converges_over_the_wire(graph):  # type: ignore[no-untyped-def]
    g, mon = graph
    mon.clear()
    node = g.harvest_servo("node", ["ros", "run", "ros_tomato"])
    time.sleep(1.0)
    sim = g.harvest_servo("sim", ["ros", "sim", "ros_tomato", "--depth-encoding", "16UC1"])
    try:
        deadline = time.time() + 90.0
        done = False
        while time.time() < deadline and not done:
            time.sleep(0.25)
            with mon.lock:
                done = bool(mon.diag) and mon.diag[-1].get("node_status") == "DONE"
            assert node.poll() is None, g.log("node")
            assert sim.poll() is None, g.log("sim")
        time.sleep(0.5)  # the last setpoint's move ends; the truth catches up
        with mon.lock:
            sp, tr, dg, tj = list(mon.setpoints), list(mon.truth), list(mon.diag), list(mon.trajectories)
        assert done, f"no DONE: {dg[-1] if dg else None}\n{g.log('node')[-3000:]}\n{g.log('sim')[-2000:]}"
        assert dg[-1]["outcome"] == "CONVERGED", dg[-1]
        # the sim's truth: the target within the law's threshold box of the EIH principal point
        assert float(tr[-1]["eih_error_px"]) < float(tr[-1]["threshold_px"]), tr[-1]
        assert int(tr[-1]["setpoints_applied"]) == len(sp) >= 2, (tr[-1], len(sp))
        for _, names, q in sp:
            assert names == list(JOINT_NAMES) and q.shape == (4,) and np.all(np.isfinite(q))
        if mon.has_trajectory:
            assert len(tj) == len(sp) and all(np.allclose(a[2], b[1]) for a, b in zip(sp, tj, strict=True))
        lat = [d for d in dg if d.get("latency_median_ms", "nan") != "nan"]
        assert lat and 0.0 < float(lat[-1]["latency_median_ms"]) <= float(lat[-1]["latency_p99_ms"]) < 1000.0
        # done: nothing more is published
        n = len(sp)
        time.sleep(1.0)
        with mon.lock:
            assert len(mon.setpoints) == n
        assert g.stop(sim) == 0, g.log("sim")
        assert g.stop(node) == 0, g.log("node")
    finally:
        g.stop(sim)
        g.stop(node)


def test_tomato_node_holds_once_when_the_cameras_stop(graph):  # type: ignore[no-untyped-def]
    stop_after = 1.5  # sim s: the slow standoff move (5 % speed) is still under way
    g, mon = graph
    mon.clear()
    node = g.harvest_servo("node", ["ros", "run", "ros_tomato"])
    time.sleep(1.0)
    sim = g.harvest_servo("sim", ["ros", "sim", "ros_tomato", "--depth-encoding", "32FC1",
                                  "--joint-speed-scale", "0.05", "--stop-cameras-after", str(stop_after)])
    try:
        deadline = time.time() + 60.0
        while time.time() < deadline:
            time.sleep(0.25)
            with mon.lock:
                stopped = bool(mon.truth) and mon.truth[-1].get("cameras_stopped") == "True"
                last_img = mon.images[-1] if mon.images else None
            if stopped and last_img is not None and time.time() - last_img > TIMEOUT_S + SLACK_S + 2.0:
                break
            assert node.poll() is None, g.log("node")
            assert sim.poll() is None, g.log("sim")
        with mon.lock:
            sp, im, tr, dg = list(mon.setpoints), list(mon.images), list(mon.truth), list(mon.diag)
        assert im and sp, f"no images or no setpoints\n{g.log('node')[-3000:]}\n{g.log('sim')[-2000:]}"
        assert tr[-1]["cameras_stopped"] == "True", tr[-1]
        t_stop = im[-1]
        after = [(t, q) for t, _, q in sp if t > t_stop]
        assert len(after) <= 1, [t - t_stop for t, _ in after]  # the hold, nothing else
        late = [t - t_stop for t, _ in after if t > t_stop + TIMEOUT_S + SLACK_S]
        assert not late, f"a setpoint {late[0]:.2f} s after the last image"
        assert after, "no hold: the arm would finish a move it cannot see"
        assert not np.allclose(after[0][1], sp[0][2], atol=1e-3)  # held on the way, not at the target
        assert tr[-1]["moving"] == "False", tr[-1]  # the arm stopped at the hold
        assert dg[-1]["node_status"] in ("HALTING", "HALTED"), dg[-1]
        assert int(dg[-1]["halts"]) == 1, dg[-1]
        assert g.stop(sim) == 0, g.log("sim")
        assert g.stop(node) == 0, g.log("node")
    finally:
        g.stop(sim)
        g.stop(node)
