"""The ROS 1 node at 30 Hz with two 640 x 480 colour cameras (``ros_citrus_vga``), on a real roscore on loopback:
image stamp -> command stamp latency through the node (median, p99; from its ``/diagnostics``) and the node's CPU
use (user + system time of its process over the window, % of one core). ``python -m bench.bench_ros [--out F]``.
Skipped (``{"skipped": reason}``) where ROS 1 is not installed (sh scripts/ensure_ros.sh)."""

from __future__ import annotations

import argparse
import json
import os
import threading
import time
from typing import Any

WINDOW_S = 10.0
WARMUP_S = 4.0


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run(window_s: float = WINDOW_S) -> dict[str, Any]:
    from harvest_servo.ros.loopback import LoopbackGraph, ros_missing

    why = ros_missing()
    if why:
        return {"skipped": why}
    with LoopbackGraph() as g:
        import rospy
        from diagnostic_msgs.msg import DiagnosticArray

        lock = threading.Lock()
        diag: list[dict[str, str]] = []

        def on_diag(m: Any) -> None:
            if m.status and "citrus node" in m.status[0].name:
                with lock:
                    diag.append({kv.key: kv.value for kv in m.status[0].values})

        rospy.init_node("harvest_servo_bench", anonymous=True, disable_signals=True)
        sub = rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=100)
        node = g.harvest_servo("node", ["ros", "run", "ros_citrus_vga"])
        time.sleep(1.0)
        sim = g.harvest_servo("sim", ["ros", "sim", "ros_citrus_vga", "--no-depth"])
        time.sleep(WARMUP_S)
        c0, t0 = _cpu_s(node.pid), time.monotonic()
        with lock:
            n0 = int(diag[-1]["latency_count"]) if diag else 0
        time.sleep(window_s)
        c1, t1 = _cpu_s(node.pid), time.monotonic()
        with lock:
            last = dict(diag[-1]) if diag else {}
        sub.unregister()
        g.stop(sim)
        g.stop(node)
        rospy.signal_shutdown("bench done")
    n1 = int(last.get("latency_count", 0))
    return {"cameras": "2 x 640x480 rgb8 at 30 Hz", "window_s": round(t1 - t0, 2),
            "commands_per_s": round((n1 - n0) / (t1 - t0), 1) if n1 >= n0 else None,
            "ros_latency_median_ms": float(last["latency_median_ms"]) if last else None,
            "ros_latency_p99_ms": float(last["latency_p99_ms"]) if last else None,
            "ros_node_cpu_pct": round(100.0 * (c1 - c0) / (t1 - t0), 1)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default=None, help="write the JSON here (default: stdout)")
    ns = p.parse_args()
    text = json.dumps(run(), indent=2, allow_nan=False)
    if ns.out:
        with open(ns.out, "w") as f:
            f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
