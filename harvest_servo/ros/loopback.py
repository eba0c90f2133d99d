"""A private ROS 1 graph on the loopback interface for tests, benchmarks and ``make ros-test``: a roscore on a free
port (``ROS_MASTER_URI=http://127.0.0.1:<port>``, ``ROS_IP=127.0.0.1``, its own ``ROS_HOME`` for logs) and
processes started in it, all ended (SIGINT, then SIGKILL) by :meth:`LoopbackGraph.close`."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence

from harvest_servo.errors import ConfigurationError


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def ros_missing() -> str | None:
    """Why a loopback graph cannot run here (``None`` when it can)."""
    if shutil.which("roscore") is None:
        return "roscore is not installed (sh scripts/ensure_ros.sh)"
    try:
        import rospy  # noqa: F401
        import tf2_ros  # noqa: F401
    except ImportError as exc:
        return f"rospy/tf2_ros do not import ({exc}; sh scripts/ensure_ros.sh)"
    return None


class LoopbackGraph:
    """``with LoopbackGraph() as g: g.spawn([...])``; ``g.env`` is the environment of the graph."""

    def __init__(self, startup_timeout_s: float = 30.0) -> None:
        why = ros_missing()
        if why:
            raise ConfigurationError(why)
        self.port = free_port()
        self.home = tempfile.mkdtemp(prefix="harvest_servo_ros_")
        self.env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{self.port}", ROS_IP="127.0.0.1",
                        ROS_HOSTNAME="127.0.0.1", ROS_HOME=self.home, ROS_LOG_DIR=os.path.join(self.home, "log"),
                        PYTHONUNBUFFERED="1", MPLBACKEND="Agg")
        self.procs: list[tuple[str, subprocess.Popen[bytes]]] = []
        self.logs: dict[str, str] = {}
        self.startup_timeout_s = startup_timeout_s

    def __enter__(self) -> LoopbackGraph:
        os.environ.update({k: self.env[k] for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOSTNAME", "ROS_HOME",
                                                    "ROS_LOG_DIR")})
        self.spawn("roscore", ["roscore", "-p", str(self.port)])
        deadline = time.monotonic() + self.startup_timeout_s
        import rosgraph

        while time.monotonic() < deadline:
            try:
                if rosgraph.Master("/harvest_servo_probe", master_uri=self.env["ROS_MASTER_URI"]).is_online():
                    return self
            except Exception:
                pass
            time.sleep(0.2)
        self.close()
        raise ConfigurationError(f"roscore did not come up on port {self.port} within {self.startup_timeout_s} s")

    def spawn(self, name: str, argv: Sequence[str]) -> subprocess.Popen[bytes]:
        """Start ``argv`` in the graph; its output goes to ``<ROS_HOME>/<name>.log`` (:meth:`log`)."""
        path = os.path.join(self.home, f"{name}.log")
        self.logs[name] = path
        with open(path, "wb") as out:
            p = subprocess.Popen(list(argv), env=self.env, stdout=out, stderr=subprocess.STDOUT,
                                 start_new_session=True)
        self.procs.append((name, p))
        return p

    def harvest_servo(self, name: str, args: Sequence[str]) -> subprocess.Popen[bytes]:
        """``python -m harvest_servo.cli ARGS`` with this interpreter."""
        return self.spawn(name, [sys.executable, "-m", "harvest_servo.cli", *args])

    def log(self, name: str) -> str:
        try:
            with open(self.logs[name], encoding="utf-8", errors="replace") as f:
                return f.read()
        except (KeyError, OSError):
            return ""

    @staticmethod
    def stop(p: subprocess.Popen[bytes], timeout_s: float = 10.0) -> int | None:
        """SIGINT to ``p``'s process group, SIGKILL after ``timeout_s``; its exit code."""
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
            try:
                p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait(5.0)
        return p.returncode

    def close(self) -> None:
        for _, p in reversed(self.procs):
            self.stop(p)

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["LoopbackGraph", "free_port", "ros_missing"]
