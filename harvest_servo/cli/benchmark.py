"""``harvest-servo benchmark --out DIR [--trials N] [--backend local|ray] [--scenarios a,b] [--controllers a,b]
[--workers K] [--resume] [--mujoco]``: issue 10's harvest benchmark, every controller x scenario x seeded trials.

Trials run on the sweeps' backends (local processes or Ray, :mod:`harvest_servo.sweeps.backends`) and stream to
DIR/trials.jsonl; DIR then holds metrics.json (per controller and scenario: success rate with its Wilson interval,
mean cycle time, steady RMS image error and command jerk with t-intervals, n/a reasons, the field-case claim),
report.md (a table per scenario; where ours does not win, said in words) and PNG figures. ``--resume`` keeps the
trials DIR already holds. ``--scenarios sway140_cam30_lat100 --trials 10`` reruns the field case in seconds.
``--mujoco`` adds the MuJoCo grove scenarios (``grove_wind``, ``grove_gust_strong``: the Panda approaching a seeded
fruit under wind gusts, rendered segmentation; about 1-5 s per trial; use 1-2 trials); naming one in
``--scenarios`` needs ``--mujoco`` (and an OpenGL backend, EGL or OSMesa).
Bad input exits 2 with one line naming the flag.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path
from typing import Any

from harvest_servo.cli.inputs import CliInputError, OutputDirType, add_no_progress, add_number, show_progress

SEED_MAX = 2**62


class BenchDirType(OutputDirType):
    """``--out``: a new or empty directory, or one holding a benchmark (trials.jsonl / metrics.json)."""

    __name__ = "directory"

    def __call__(self, text: str) -> Path:
        if not text.strip():
            raise argparse.ArgumentTypeError("the directory must not be empty; give a path such as out/bench")
        p = Path(os.path.abspath(os.path.expanduser(text)))
        if p.exists() and not p.is_dir():
            raise argparse.ArgumentTypeError(f"{text} is an existing file, not a directory")
        if p.is_dir():
            entries = {e.name for e in os.scandir(p)}
            if entries and not entries & {"trials.jsonl", "metrics.json"}:
                raise argparse.ArgumentTypeError(f"{text} is a non-empty directory without trials.jsonl or "
                                                 "metrics.json (not a benchmark's); give a new or empty directory")
        anc = p if p.is_dir() else p.parent
        while not anc.exists() and anc != anc.parent:
            anc = anc.parent
        if not anc.is_dir():
            raise argparse.ArgumentTypeError(f"{text} cannot be created: {anc} is a file, not a directory")
        try:
            os.rmdir(tempfile.mkdtemp(prefix=".harvest-servo-probe-", dir=anc))
        except OSError as exc:
            raise argparse.ArgumentTypeError(f"{text} cannot be written ({exc.strerror or exc})") from None
        return p


def _names(flag: str, text: str | None, table: dict[str, Any], default: tuple[str, ...]) -> tuple[str, ...]:
    if text is None:
        return default
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise CliInputError(f"argument {flag}: no names given; choose from {','.join(table)}")
    for n in names:
        if n not in table:
            raise CliInputError(f"argument {flag}: {n!r} is not one of {','.join(table)}")
    return tuple(dict.fromkeys(names))


def _run(ns: argparse.Namespace) -> int:
    from harvest_servo.benchmark.controllers import BENCH_CONTROLLERS, DEFAULT_CONTROLLERS
    from harvest_servo.benchmark.scenarios import BENCH_SCENARIOS, DEFAULT_SCENARIOS, MUJOCO_SCENARIOS
    from harvest_servo.runs.benchmark import BenchPlan, run_benchmark
    from harvest_servo.sweeps.backends import LocalBackend, RayBackend

    default = (*DEFAULT_SCENARIOS, *MUJOCO_SCENARIOS) if ns.mujoco else DEFAULT_SCENARIOS
    scenarios = _names("--scenarios", ns.scenarios, BENCH_SCENARIOS, default)
    mj = [s for s in scenarios if s in MUJOCO_SCENARIOS]
    if mj and not ns.mujoco:
        raise CliInputError(f"argument --scenarios: {mj[0]!r} is a MuJoCo grove scenario; add --mujoco to run it")
    if mj:
        from harvest_servo.worlds.mj.render import gl_backend

        if gl_backend() is None:
            raise CliInputError("argument --mujoco: no OpenGL backend (EGL or OSMesa) can be created here to render "
                                "the grove's cameras")
    controllers = _names("--controllers", ns.controllers, BENCH_CONTROLLERS, DEFAULT_CONTROLLERS)
    if ns.backend == "local":
        if ns.address is not None:
            raise CliInputError("argument --address: only with --backend ray")
        backend: Any = LocalBackend(ns.workers if ns.workers is not None else min(os.cpu_count() or 1, 8))
    else:
        backend = RayBackend(ns.address, ns.workers)
    plan = BenchPlan(scenarios, controllers, ns.trials, ns.seed)
    res = run_benchmark(plan, ns.out, backend, resume=ns.resume, progress=show_progress(ns))
    m = res.metrics
    print(f"benchmark: {res.n_rows} trials ({res.n_run} run, {res.n_resumed} resumed, {res.n_failed} failed) in "
          f"{res.wall_s:.1f} s -> {res.out_dir}")
    fc = m.get("field_case")
    if fc is not None:
        o = fc["ours"]
        print(f"field case {fc['scenario']}: ours success {o['success_rate']}, mean cycle {o['mean_cycle_s']} s, "
              f"steady {o['steady_rms_px']} px; target {'holds' if fc['holds'] else 'does not hold'}")
    lost = [v["scenario"] for v in m["verdicts"] if v["ours_runs"] and not v["wins"]]
    if lost:
        print(f"ours does not win: {', '.join(lost)} (see report.md)")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("benchmark", help="every controller x scenario x seeded trials, with confidence intervals",
                       description=__doc__)
    p.add_argument("--out", type=BenchDirType(), required=True, metavar="DIR",
                   help="the benchmark directory: trials.jsonl, metrics.json, report.md, PNG figures")
    add_number(p, "--trials", lo=1, hi=10_000, integer=True, default=2,
               help="seeded trials per controller and scenario; trial t uses seed SEED + t")
    p.add_argument("--scenarios", metavar="A,B", default=None, help="comma-separated scenario names (default: all)")
    p.add_argument("--controllers", metavar="A,B", default=None,
                   help="comma-separated controller names (default: all)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local processes, or a Ray cluster (pip install 'harvest-servo[ray]')")
    add_number(p, "--workers", lo=1, hi=4096, integer=True, default=None,
               help="worker processes (local: 1 runs in this process) (default: the CPU count, at most 8)")
    p.add_argument("--address", metavar="auto|HOST:PORT", default=None,
                   help="with --backend ray: the cluster to connect to (default: start a local one)")
    add_number(p, "--seed", lo=0, hi=SEED_MAX, integer=True, default=0, help="base seed: trial t uses SEED + t")
    p.add_argument("--resume", action="store_true", help="keep the trials DIR/trials.jsonl already holds")
    p.add_argument("--mujoco", action="store_true",
                   help="also the MuJoCo grove scenarios (wind gusts, detachment, branch contacts; slow: 1-2 trials)")
    add_no_progress(p)
    p.set_defaults(func=_run)


__all__ = ["add_parser"]
