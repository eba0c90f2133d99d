"""Peak resident memory of a batch citrus run (not a test): memory must stay flat in the number of trials.

Run: ``.venv/bin/python -m bench.bench_memory [--trials 100000] [--duration 8.0]`` (prints JSON). :func:`run` starts
a fresh interpreter (so the peak is this run's alone), which builds ``trials`` random fruit-motion trials on the
free-flying camera (the scene of ``bench_citrus``), runs ``run_citrus`` at 1 kHz (controller = camera = physics
step = 1 ms) for ``duration_s`` with ``record`` as given (default: ``run_citrus``'s own default, a trace decimated to
its memory budget), and reports the peak RSS from ``resource.getrusage`` (MB = 2^20 bytes), the RSS before the run
(interpreter, imports and scene), the size of the trace kept, and whether the peak is under ``limit_mb`` (1 GB).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import subprocess
import sys
import time
from typing import Any

LIMIT_MB = 1024.0
_ROOT = pathlib.Path(__file__).resolve().parent.parent


def _rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: kB


def _child(trials: int, duration_s: float, record: bool | int | None, seed: int) -> None:
    """In the subprocess: build, run, print one JSON line."""
    import numpy as np

    from bench.bench_citrus import random_batch_scene
    from harvest_servo.cameras.pinhole import MEHTA_CIH
    from harvest_servo.control.gains import MEHTA_SIMULATION, GainTable
    from harvest_servo.control.rotate_then_translate import SwitchingConfig
    from harvest_servo.experiments.mehta2016.config import SEED_CAM_T, SEED_R
    from harvest_servo.geometry.se3 import SE3
    from harvest_servo.safety.limits import TwistLimits
    from harvest_servo.scenarios.citrus import CitrusTiming, run_citrus

    B = trials
    scene = random_batch_scene(B, seed)
    pose0 = SE3(np.repeat(SEED_R[None], B, 0), np.repeat(SEED_CAM_T[None], B, 0))
    gains = GainTable.stack([MEHTA_SIMULATION] * B, [True] * B)
    timing = CitrusTiming(dt=1e-3, controller_period=1e-3, camera_period=1e-3, duration_s=duration_s)
    kw: dict[str, Any] = {} if record is None else {"record": record}
    base = _rss_mb()
    t0 = time.perf_counter()
    trace, summary = run_citrus(scene, MEHTA_CIH, gains, SwitchingConfig(), timing, np.random.default_rng(seed),
                                camera_pose0=pose0, limits=TwistLimits(50.0, 50.0), **kw)
    wall = time.perf_counter() - t0
    trace_mb = 0.0 if trace is None else sum(a.nbytes for a in trace) / 2**20
    print(json.dumps({"trials": B, "duration_s": duration_s, "ticks": summary.ticks,
                      "record": "default" if record is None else record, "baseline_rss_mb": base,
                      "peak_rss_mb": _rss_mb(), "trace_records": 0 if trace is None else int(trace.t.shape[0]),
                      "trace_mb": trace_mb, "wall_s": wall}))


def run(trials: int = 100000, duration_s: float = 8.0, record: bool | int | None = None,
        seed: int = 0) -> dict[str, Any]:
    """Peak RSS (MB) of one batch run in a fresh interpreter; see the module docstring."""
    code = (f"from bench.bench_memory import _child; _child({int(trials)}, {float(duration_s)!r}, {record!r}, "
            f"{int(seed)})")
    proc = subprocess.run([sys.executable, "-c", code], cwd=_ROOT, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"bench_memory child failed ({proc.returncode}):\n{proc.stderr[-4000:]}")
    out: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    out["limit_mb"] = LIMIT_MB
    out["within_limit"] = out["peak_rss_mb"] < LIMIT_MB
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=100000)
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--record", type=int, default=None, help="record every n-th tick (0: nothing); default: auto")
    a = ap.parse_args()
    rec: bool | int | None = None if a.record is None else (False if a.record == 0 else a.record)
    print(json.dumps(run(a.trials, a.duration, rec), indent=1))
