"""Benchmarks of the citrus controller (not tests): one control step, and the batch runner's throughput.

Run: ``.venv/bin/python -m bench.bench_citrus`` (prints JSON; ``make bench`` calls :func:`run`). Times are the
minimum over ``timeit`` repeats of the mean per call (us).

* ``supervisor_step_us``: :meth:`CitrusServo.step` (one robot, safety included: size-based depth (5)-(6), the
  rotate-then-translate rule, the laws (12), (20)+(23), the safety rules), on a visible fruit in ``TRANSLATE``.
* ``supervisor_rotate_step_us``: the same in ``ROTATE`` (the rotation error (9) and the law (12)).
* ``robust_translation_step_us`` / ``robust_rotation_step_us``: the stateless single-law wrappers.
* ``batch_steps_per_s``: controller-steps per second of the batch runner: ``batch_trials`` random fruit-motion
  trials (stem, amplitude, frequency, phase drawn per trial) on the free-flying camera at 1 kHz, controller period
  = physics step = 1 ms, no traces recorded (``record=False``), ``batch_duration_s`` simulated;
  ``batch_controller_steps`` = trials x ticks and ``batch_wall_s`` its wall time.
"""

from __future__ import annotations

import json
import os
import platform
import time
import timeit
from collections.abc import Callable
from typing import Any

import numpy as np

from harvest_servo.analysis.depth_from_size import CITRUS, area_for_depth
from harvest_servo.cameras.pinhole import MEHTA_CIH
from harvest_servo.control.citrus_servo import CitrusServo
from harvest_servo.control.gains import MEHTA_SIMULATION, GainTable
from harvest_servo.control.robust_rotation import RobustRotationController
from harvest_servo.control.robust_translation import RobustTranslationController
from harvest_servo.control.rotate_then_translate import SwitchingConfig
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.stages.records import Detection, Phase

SUPERVISOR_TARGET_US = 25.0
BATCH_TARGET_STEPS_PER_S = 2e6


def _per_call_us(fn: Callable[[], object], number: int = 20000, repeat: int = 5) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def control_step() -> dict[str, float]:
    cam, g = MEHTA_CIH, MEHTA_SIMULATION
    tr = RobustTranslationController(g, cam, 0.15)
    rot = RobustRotationController(g)
    p = np.array([170.0, 100.0])
    m = np.array([0.01, 0.02, 1.0])
    det = Detection(p, float(area_for_depth(1.0, cam, CITRUS)), True)
    # translate: a visible fruit on the axis; limits high enough that the law's output passes
    servo = CitrusServo(cam, g, CITRUS, SwitchingConfig(halt_on_proximity=False), TwistLimits(5.0, 5.0), dt=1e-3)
    servo.step(m, det)
    assert servo.phase is Phase.TRANSLATE
    rot_servo = CitrusServo(cam, g, CITRUS, SwitchingConfig(), dt=1e-3)
    m_off = np.array([0.5, 0.3, 1.0])
    none = Detection(np.array([np.nan, np.nan]), float("nan"), False)
    return {
        "robust_translation_step_us": _per_call_us(lambda: tr.step(p, 0.5)),
        "robust_rotation_step_us": _per_call_us(lambda: rot.step(m)),
        "supervisor_step_us": _per_call_us(lambda: servo.step(m, det)),
        "supervisor_rotate_step_us": _per_call_us(lambda: rot_servo.step(m_off, none)),
        "supervisor_step_target_us": SUPERVISOR_TARGET_US,
    }


def random_batch_scene(trials: int, seed: int = 0) -> Any:
    """``trials`` random fruit-motion draws around the seed's scene (stem 0.1-0.6 m, 5-15 deg, 4-10 rad/s)."""
    from harvest_servo.experiments.mehta2016.config import SEED_ESTIMATE, SEED_FRUIT
    from harvest_servo.worlds.citrus_world import CitrusScene
    from harvest_servo.worlds.fruit_motion import PendulumSway

    rng = np.random.default_rng(seed)
    B = trials
    motion = PendulumSway(rng.uniform(0.1, 0.6, B), np.deg2rad(rng.uniform(5, 15, B)), rng.uniform(4, 10, B),
                          rng.uniform(0, 2 * np.pi, B))
    return CitrusScene(np.repeat(SEED_FRUIT[None], B, 0), np.repeat(SEED_ESTIMATE[None], B, 0), motion, CITRUS)


def batch_throughput(trials: int = 4096, duration_s: float = 0.5, seed: int = 0, repeat: int = 3
                     ) -> dict[str, Any]:
    """Closed loop of ``trials`` random fruit-motion draws at 1 kHz on the free-flying camera (``record=False``);
    the best wall time of ``repeat`` identical runs (the machine is shared)."""
    from harvest_servo.experiments.mehta2016.config import SEED_CAM_T, SEED_R
    from harvest_servo.geometry.se3 import SE3
    from harvest_servo.scenarios.citrus import CitrusTiming, run_citrus

    B = trials
    scene = random_batch_scene(B, seed)
    pose0 = SE3(np.repeat(SEED_R[None], B, 0), np.repeat(SEED_CAM_T[None], B, 0))
    gains = GainTable.stack([MEHTA_SIMULATION] * B, [True] * B)
    timing = CitrusTiming(dt=1e-3, controller_period=1e-3, camera_period=1e-3, duration_s=duration_s)
    limits = TwistLimits(v_max=50.0, w_max=50.0)
    walls = []
    for _ in range(max(1, repeat)):
        rng = np.random.default_rng(seed)
        t0 = time.perf_counter()
        _, summary = run_citrus(scene, MEHTA_CIH, gains, SwitchingConfig(), timing, rng, camera_pose0=pose0,
                                limits=limits, record=False)
        walls.append(time.perf_counter() - t0)
    wall = min(walls)
    steps = B * summary.ticks
    return {"batch_trials": B, "batch_duration_s": duration_s, "batch_controller_steps": steps,
            "batch_wall_s": wall, "batch_wall_s_all": walls, "batch_steps_per_s": steps / wall,
            "batch_steps_per_s_target": BATCH_TARGET_STEPS_PER_S}


def run() -> dict[str, Any]:
    out: dict[str, Any] = {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                           "numpy": np.__version__}
    out.update(control_step())
    out.update(batch_throughput())
    out["supervisor_within_target"] = out["supervisor_step_us"] <= SUPERVISOR_TARGET_US
    out["batch_within_target"] = out["batch_steps_per_s"] >= BATCH_TARGET_STEPS_PER_S
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))
