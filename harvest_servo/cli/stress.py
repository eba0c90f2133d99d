"""``harvest-servo stress --trials N --out DIR [--resume]``: N randomized trials (worlds, controllers, faults,
safety settings) counting crashes, NaN commands and over-limit commands (:mod:`harvest_servo.sweeps.stress`).

Trial i is drawn from ``numpy.random.default_rng([SEED, i])`` alone: the same seed gives the same trials and the
same counts, whatever the worker count. Trials are streamed to DIR/trials.jsonl as they finish; at the end DIR holds
metrics.json (trials, crashes, nan_commands, over_limit_commands, halts, aborts, successes, by_fault, by_world,
by_controller, the crash list, wall time, trials/s, peak RSS), report.md, plot_success_by_fault.png and a
crash_<i>.yaml per crashed trial (``harvest-servo run crash_<i>.yaml``). A run killed part-way keeps every finished
trial; the same command with ``--resume`` runs the rest. ``--only-trial I`` runs trial I alone and prints its
configuration and record (to rerun a crash). Exit codes: 0 when the run found no crash, NaN or over-limit command;
3 when it did; 2 bad input; 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from harvest_servo.cli.inputs import (
    CliInputError,
    NumberType,
    add_no_progress,
    add_number,
    check_ordered,
    show_progress,
)
from harvest_servo.cli.sweep import SweepDirType

MAX_TRIALS = 10_000_000
SEED_MAX = 2**63 - 1
EXIT_FOUND = 3
_DURATION = NumberType(0.0, 3600.0, lo_open=True, unit="s")


def _worlds(text: str) -> tuple[str, ...]:
    from harvest_servo.sweeps.stress import WORLDS

    names = tuple(w.strip() for w in text.split(",") if w.strip())
    bad = [w for w in names if w not in WORLDS]
    if not names or bad or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"{text!r} must be distinct comma-separated names from "
                                         f"{','.join(WORLDS)}")
    return names


_worlds.__name__ = "worlds"  # type: ignore[attr-defined]


def _spec(ns: argparse.Namespace) -> Any:
    from harvest_servo.sweeps.stress import StressSpec

    lo, hi = check_ordered("--duration", ns.duration, _DURATION.interval)
    return StressSpec(seed=ns.seed, worlds=ns.worlds, duration_s=(lo, hi))


def _only(ns: argparse.Namespace, spec: Any) -> int:
    from harvest_servo.config.load import to_yaml
    from harvest_servo.sweeps.stress import only_trial

    if ns.trials is not None and ns.only_trial >= ns.trials:
        raise CliInputError(f"argument --only-trial: {ns.only_trial} is not a trial of --trials {ns.trials} "
                            f"(valid: 0 to {ns.trials - 1})")
    cfg, rec = only_trial(spec, ns.only_trial)
    print(f"# stress trial {ns.only_trial} (seed {spec.seed}, worlds {','.join(spec.worlds)})")
    print(to_yaml(cfg), end="")
    print("# record:")
    print(json.dumps(rec, allow_nan=False, sort_keys=True))
    bad = rec["outcome"] == "crashed" or rec["nan_commands"] or rec["over_limit_commands"]
    return EXIT_FOUND if bad else 0


def _run(ns: argparse.Namespace) -> int:
    from harvest_servo.sweeps.backends import LocalBackend
    from harvest_servo.sweeps.stress import run_stress

    spec = _spec(ns)
    if ns.only_trial is not None:
        return _only(ns, spec)
    if ns.trials is None:
        raise CliInputError("argument --trials: required (an integer in [1, 10000000]) unless --only-trial is given")
    if ns.out is None:
        raise CliInputError("argument --out: required (the stress run's directory) unless --only-trial is given")
    backend = LocalBackend(ns.workers if ns.workers is not None else (os.cpu_count() or 1))
    try:
        res = run_stress(spec, ns.trials, ns.out, backend, progress=show_progress(ns), resume=ns.resume,
                         stop_after=ns.stop_after)
    except KeyboardInterrupt:
        from harvest_servo.sweeps.stress import _count_lines

        print(f"stress interrupted: {_count_lines(ns.out / 'trials.jsonl')} of {ns.trials} trials are kept in "
              f"{ns.out / 'trials.jsonl'}; run the same command with --resume to complete it", file=sys.stderr)
        raise
    m = res.metrics
    tput = f", {m['trials_per_s']:.3g} trials/s" if m["trials_per_s"] is not None else ""
    state = "" if m["complete"] else f" (incomplete: {m['trials']} of {m['trials_planned']}; --resume completes it)"
    print(f"stress: {m['trials']} trials{state}: {m['crashes']} crashes, {m['nan_commands']} NaN commands, "
          f"{m['over_limit_commands']} over-limit commands; {m['successes']} successes, {m['halts']} halts, "
          f"{m['aborts']} aborts, {m['timeouts']} timeouts")
    print(f"ran {m['trials_run']} ({m['trials_resumed']} resumed) in {m['wall_s']:.3g} s{tput} on "
          f"{m['backend']} x{m['workers']}; peak RSS {m['peak_rss_mb']:.0f} MB; results in {res.out_dir} "
          f"({', '.join(res.files)})")
    for c in m["crash_list"][:5]:
        print(f"crash in trial {c['trial']}: {c['type']}: {c['message']} ({c['where']})", file=sys.stderr)
    found = m["crashes"] or m["nan_commands"] or m["over_limit_commands"]
    return EXIT_FOUND if found else 0


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from harvest_servo.sweeps.stress import DEFAULT_WORLDS, WORLDS

    p = sub.add_parser("stress", help="N randomized trials across worlds, controllers and faults: crashes, NaN and "
                                      "over-limit commands", description=__doc__)
    add_number(p, "--trials", lo=1, hi=MAX_TRIALS, integer=True, default=None,
               help="number of trials N (required unless --only-trial)")
    p.add_argument("--out", type=SweepDirType(), default=None, metavar="DIR",
                   help="the stress run's directory: trials.jsonl streamed, then metrics.json, report.md, the plot "
                        "and crash_<i>.yaml (required unless --only-trial)")
    p.add_argument("--resume", action="store_true",
                   help="complete the stress run DIR holds (same --trials, --seed, --worlds, --duration); without "
                        "it, a DIR that holds one is refused")
    add_number(p, "--seed", lo=0, hi=SEED_MAX, integer=True, default=0,
               help="the stress seed: trial i draws from default_rng([SEED, i])")
    add_number(p, "--workers", lo=1, hi=4096, integer=True, default=None,
               help="worker processes (1: in this process) (default: the CPU count)")
    p.add_argument("--worlds", type=_worlds, default=DEFAULT_WORLDS, metavar=",".join(WORLDS),
                   help="comma-separated worlds the trials are drawn from (default: citrus, the kinematic free "
                        "flyer)")
    p.add_argument("--duration", type=_DURATION, nargs=2, default=(1.0, 3.0), metavar=("MIN", "MAX"),
                   help=f"duration range (s) of the citrus trials, each in {_DURATION.interval} (default: 1 3)")
    add_number(p, "--stop-after", lo=1, hi=MAX_TRIALS, integer=True, default=None,
               help="run at most this many trials now (the rest with --resume)")
    add_number(p, "--only-trial", lo=0, hi=MAX_TRIALS - 1, integer=True, default=None,
               help="run trial I of this --seed/--worlds/--duration alone; print its configuration and record")
    add_no_progress(p)
    p.set_defaults(func=_run)
    return p


__all__ = ["add_parser"]
