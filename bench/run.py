"""Run every benchmark and write JSON: ``python -m bench.run --out out/bench`` (``make bench``).

Benchmarks are not tests: nothing here asserts a time. The headline keys (µs unless named) are collected at the
top level of ``bench.json``; each module's full output is kept under its own name. Peers (the Machine Vision
Toolbox) are timed in the same run where they are installed (``pip install -e '.[peers]'``).
"""

from __future__ import annotations

import argparse
import importlib
import json
import platform
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

MODULES = ("bench_classic", "bench_citrus", "bench_arm", "bench_wang", "bench_logging",
           "bench_sweep", "bench_render", "bench_mujoco", "bench_onnx", "bench_perception", "bench_ros")
HEADLINE = ("classic_ibvs_step_us", "mvtb_ibvs_step_us", "classic_ibvs_speedup_vs_mvtb", "supervisor_step_us",
            "robust_translation_step_us", "arm_tick_us", "arm_jacobian_us", "batch_steps_per_s",
            "ibvs_iteration_us", "event_ms", "citrus_run_tick_us", "log_overhead_pct", "log_and_csv_overhead_pct",
            "sweep_local_trials_per_s", "sweep_ray_trials_per_s", "render_rgb_640_fps", "render_all_640_fps",
            "render_rgb_320_fps", "render_all_320_fps", "render_capture_320_fps", "mj_step_per_s",
            "mj_world_step_per_s", "e2e_rtf_640", "render_only_rtf_640", "non_render_share_640", "e2e_rtf_320",
            "render_only_rtf_320", "non_render_share_320", "e2e_rtf_color_320", "color_non_render_share_320",
            "onnx_overhead_ms", "color_detect_640_ms", "color_detect_640_3class_ms", "ros_latency_median_ms",
            "ros_latency_p99_ms", "ros_node_cpu_pct")


def collect(modules: tuple[str, ...] = MODULES) -> dict[str, Any]:
    results: dict[str, Any] = {"machine": platform.platform(), "python": platform.python_version(),
                               "numpy": np.__version__, "date": time.strftime("%Y-%m-%d")}
    for name in modules:
        try:
            mod = importlib.import_module(f"bench.{name}")
            results[name] = mod.run()
        except Exception as exc:  # a broken benchmark is reported, the others still run
            results[name] = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(limit=3)}
    for name in modules:
        part = results.get(name)
        if isinstance(part, dict):
            for k in HEADLINE:
                if k in part and k not in results:
                    results[k] = part[k]
    return results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="out/bench", help="output directory (default: %(default)s)")
    args = ap.parse_args()
    results = collect()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(results, indent=1, allow_nan=False, default=float))
    print(json.dumps({k: results[k] for k in HEADLINE if k in results}, indent=1))


if __name__ == "__main__":
    main()
