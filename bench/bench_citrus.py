"""Benchmarks of the citrus controller (not tests): one control step and a vectorised batch of trials."""

from __future__ import annotations

import json
import time
import timeit

import numpy as np

from harvest_servo.analysis.depth_from_size import CITRUS
from harvest_servo.cameras.pinhole import MEHTA_CIH
from harvest_servo.control.gains import MEHTA_SIMULATION, GainTable
from harvest_servo.control.records import CihDetection
from harvest_servo.control.robust_rotation import RobustRotationController
from harvest_servo.control.robust_translation import RobustTranslationController
from harvest_servo.control.supervisor import Supervisor, SupervisorConfig


def _per_call_us(fn, number: int = 20000, repeat: int = 5) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def control_step() -> dict[str, float]:
    cam, g = MEHTA_CIH, MEHTA_SIMULATION
    tr = RobustTranslationController(g, cam, 0.15)
    rot = RobustRotationController(g)
    sup = Supervisor(cam, g, CITRUS, SupervisorConfig(), dt=1e-3)
    p = np.array([170.0, 100.0])
    m = np.array([0.01, 0.02, 1.0])
    det = CihDetection(p, 400.0, True)
    return {
        "robust_translation_step_us": _per_call_us(lambda: tr.step(p, 0.5)),
        "robust_rotation_step_us": _per_call_us(lambda: rot.step(m)),
        "supervisor_step_us": _per_call_us(lambda: sup.step(m, det), number=5000),
    }


def batch_throughput(trials: int = 4096, duration_s: float = 0.5, seed: int = 0) -> dict[str, float]:
    """Closed loop of ``trials`` random fruit-motion draws at 1 kHz on the free-flying camera."""
    from harvest_servo.experiments.mehta2016.reproduction import SEED_CAM_T, SEED_ESTIMATE, SEED_FRUIT, SEED_R
    from harvest_servo.worlds.citrus_loop import CitrusScene, LoopTiming, run_citrus_loop
    from harvest_servo.worlds.free_camera import FreeCameraWorld
    from harvest_servo.worlds.fruit_motion import PendulumSway

    rng = np.random.default_rng(seed)
    B = trials
    motion = PendulumSway(rng.uniform(0.1, 0.6, B), np.deg2rad(rng.uniform(5, 15, B)), rng.uniform(4, 10, B),
                          rng.uniform(0, 2 * np.pi, B))
    scene = CitrusScene(np.repeat(SEED_FRUIT[None], B, 0), np.repeat(SEED_ESTIMATE[None], B, 0), motion, CITRUS)
    world = FreeCameraWorld(np.repeat(SEED_R[None], B, 0), np.repeat(SEED_CAM_T[None], B, 0))
    gains = GainTable.stack([MEHTA_SIMULATION] * B, [True] * B)
    timing = LoopTiming(dt=1e-3, controller_period=1e-3, camera_period=1e-3, duration_s=duration_s)
    t0 = time.perf_counter()
    run_citrus_loop(world, scene, MEHTA_CIH, gains, SupervisorConfig(), timing, rng, record=False)
    wall = time.perf_counter() - t0
    steps = B * (timing.steps + 1)
    return {"batch_trials": B, "batch_controller_steps": steps, "batch_wall_s": wall,
            "batch_controller_steps_per_s": steps / wall}


def run() -> dict[str, float]:
    return {**control_step(), **batch_throughput()}


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))
