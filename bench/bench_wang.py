"""Benchmarks of the Wang et al. dual-camera IBVS: one control iteration (4)-(8) and one full event on the runner.

Run: ``.venv/bin/python -m bench.bench_wang`` (prints JSON). Target: one IBVS iteration <= 25 us.
"""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np

from harvest_servo.control.dual_camera_ibvs import DualCameraIbvs, DualCameraIbvsConfig
from harvest_servo.experiments.wang.event import run_event
from harvest_servo.experiments.wang.reproduction import WangSetup
from harvest_servo.worlds.tomato_rig import ETH_CAMERA, ETH_POSE_NOMINAL
from harvest_servo.worlds.tomato_scene import sample_scene


def bench_iteration(n: int = 20000) -> float:
    """Mean time (us) of ``DualCameraIbvs.step`` on a measurement outside the threshold."""
    ctrl = DualCameraIbvs(DualCameraIbvsConfig(gain=0.2), ETH_CAMERA, ETH_POSE_NOMINAL)
    ctrl.start_event(np.array([380.0, 320.0]), 0.6)
    m = np.array([420.0, 200.0])
    best = float("inf")
    for _ in range(3):
        ctrl.start_event(np.array([380.0, 320.0]), 0.6)
        t = time.perf_counter()
        for _ in range(n):
            ctrl.step(m)
        best = min(best, (time.perf_counter() - t) / n * 1e6)
    return best


def bench_event(n: int = 50, seed: int = 0) -> float:
    """Mean wall time (s) of one full randomized event (selection, IBVS, grasp, retrieve) on the runner, a new
    placement (arm at home, empty compensation) per event."""
    setup = WangSetup()
    rng = np.random.default_rng(seed)
    t = time.perf_counter()
    for _ in range(n):
        run_event(setup.placement(), sample_scene(rng, setup.plant), rng)
    return (time.perf_counter() - t) / n


def run() -> dict[str, Any]:
    it = bench_iteration()
    ev = bench_event()
    return {"ibvs_iteration_us": round(it, 3), "ibvs_iteration_target_us": 25.0,
            "ibvs_iteration_within_target": it <= 25.0, "full_event_s": round(ev, 6)}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
