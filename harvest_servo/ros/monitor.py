"""A topic recorder in its own process (rospy inits once per process, so tests that need several graphs watch each
through one of these): ``python -m harvest_servo.ros.monitor OUT.jsonl TOPIC:PKG/TYPE ...`` appends one JSON line per
message, ``{"topic", "wall_s", ...}`` with the fields of :func:`summary` (no pixel data). :func:`read_jsonl` reads it.
"""

from __future__ import annotations

import importlib
import json
import sys
import threading
import time
from typing import Any


def summary(msg: Any) -> dict[str, Any]:
    """The fields the tests read, by message type."""
    t = msg._type
    if t == "sensor_msgs/JointState":
        return {"name": list(msg.name), "position": [float(x) for x in msg.position]}
    if t == "trajectory_msgs/JointTrajectory":
        return {"name": list(msg.joint_names), "position": [float(x) for x in msg.points[0].positions]
                if msg.points else []}
    if t in ("sensor_msgs/Image", "sensor_msgs/CameraInfo"):
        return {"width": int(msg.width), "height": int(msg.height), "encoding": getattr(msg, "encoding", "")}
    if t == "diagnostic_msgs/DiagnosticArray":
        st = msg.status[0] if msg.status else None
        return {"name": st.name if st else "", "values": {kv.key: kv.value for kv in st.values} if st else {}}
    return {}


def read_jsonl(path: str) -> list[dict[str, Any]]:
    """The complete lines of a monitor's file (a partial last line is left for the next read)."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError:
        return []
    out = []
    for line in text.split("\n")[:-1]:
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            pass
    return out


def main(argv: list[str]) -> int:
    import rospy

    path, specs = argv[0], argv[1:]
    lock = threading.Lock()
    f = open(path, "a", encoding="utf-8")  # open for the process's life

    def cb(msg: Any, topic: str) -> None:
        line = json.dumps({"topic": topic, "wall_s": time.time(), **summary(msg)})
        with lock:
            f.write(line + "\n")
            f.flush()

    rospy.init_node("harvest_servo_monitor", anonymous=True)
    subs = []
    for spec in specs:
        topic, typ = spec.rsplit(":", 1)
        pkg, name = typ.split("/")
        try:
            cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
        except ImportError:
            continue
        subs.append(rospy.Subscriber(topic, cls, cb, topic, queue_size=100))
    rospy.spin()
    f.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
