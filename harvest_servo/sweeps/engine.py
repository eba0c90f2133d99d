"""Run a sweep: the plan's pending trials on a backend, streamed to the sweep directory, then the tables.

:func:`run_sweep` opens (or resumes) ``out_dir`` (:class:`~harvest_servo.sweeps.store.TrialStore`), feeds the rows
not yet done to the backend, appends each outcome to ``trials.jsonl`` as it arrives and, once every row is done,
writes ``results.csv``, ``results.json``, ``summary.json`` (per point statistics; the run's backend, workers,
throughput and the driver's peak RSS), ``report.md`` and the figures. Ctrl-C (``KeyboardInterrupt``) stops the
workers and propagates; the rows already written stay and running the same sweep again resumes with the rest.
"""

from __future__ import annotations

import contextlib
import resource
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harvest_servo.sweeps import plots
from harvest_servo.sweeps.backends import Backend, LocalBackend, Trial
from harvest_servo.sweeps.plan import SweepPlan
from harvest_servo.sweeps.store import REPORT_MD, SUMMARY_JSON, TrialStore, dumps, write_atomic
from harvest_servo.sweeps.summary import render_report, summarize


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did: ``n_rows`` trials in all, ``n_run`` run now, ``n_resumed`` found done,
    ``n_failed`` recorded failures; ``wall_s`` and ``trials_per_s`` of this call's trials; the files written
    (names in ``out_dir``) and ``summary`` (the content of ``summary.json``)."""

    out_dir: Path
    n_rows: int
    n_run: int
    n_resumed: int
    n_failed: int
    wall_s: float
    trials_per_s: float | None
    backend: str
    workers: int
    files: list[str] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)


def peak_rss_mb() -> float:
    """This process's peak resident memory (MB = 2^20 bytes)."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / 2**20 if sys.platform == "darwin" else rss / 1024.0  # bytes on macOS, kB on Linux


def default_trial() -> Trial:
    from harvest_servo.runs.trial import run_trial

    return run_trial


def progress_bar(total: int, initial: int, enabled: bool, desc: str = "sweep") -> Any:
    """A tqdm bar on stderr (``initial`` rows already done), only when ``enabled`` and stderr is a terminal; else a
    null context yielding None."""
    if not (enabled and sys.stderr.isatty()):
        return contextlib.nullcontext(None)
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="trial", file=sys.stderr, dynamic_ncols=True, desc=desc)


def run_rows(store: Any, backend: Backend, trial: Trial, tasks: Iterable[tuple[Any, Any]], *, total: int,
             progress: bool, desc: str = "sweep") -> int:
    """Run ``tasks`` (``(row, config)`` pairs) on ``backend`` with ``trial``, appending each outcome to ``store`` as
    it arrives (streamed: a kill keeps every finished row), with a progress bar; returns the number of rows run."""
    n_run = 0
    with progress_bar(total, store.n_done, progress, desc) as bar:
        with contextlib.closing(backend.run(trial, tasks)) as results:
            for row, outcome in results:
                store.append(row, outcome)
                n_run += 1
                if bar is not None:
                    bar.update(1)
    store.sync()
    return n_run


def run_sweep(plan: SweepPlan, out_dir: Path | str, backend: Backend | None = None, trial: Trial | None = None,
              progress: bool = False, restart: bool = False) -> SweepResult:
    """Run (or resume) ``plan`` into ``out_dir`` on ``backend`` (default: ``LocalBackend(1)``) with ``trial``
    (default: :func:`harvest_servo.runs.trial.run_trial`). ``progress``: a tqdm bar on stderr, only when stderr is
    a terminal (resumed rows count as done). ``restart``: discard what ``out_dir`` holds of an earlier sweep
    instead of refusing a different one (:class:`~harvest_servo.sweeps.store.SweepMismatchError`)."""
    backend = backend if backend is not None else LocalBackend(1)
    trial = trial if trial is not None else default_trial()
    t0 = time.perf_counter()
    with TrialStore(out_dir, plan, restart=restart) as store:
        n_resumed = store.n_done
        n_run = run_rows(store, backend, trial, ((row, plan.config(row)) for row in store.pending()),
                         total=plan.n_rows, progress=progress)
        wall = time.perf_counter() - t0
        files = store.write_tables()
        points = summarize(store.records(), plan.points)
        n_failed = sum(p["n_failed"] for p in points)
        summary: dict[str, Any] = {
            "name": plan.base.name, "fingerprint": plan.fingerprint, "n_points": plan.n_points,
            "trials": plan.trials, "n_rows": plan.n_rows, "base_seed": plan.base_seed, "n_failed": n_failed,
            "params": plan.grid.to_json(),
            "run": {"backend": backend.name, "workers": backend.workers, "trials_run": n_run,
                    "trials_resumed": n_resumed, "wall_s": wall,
                    "trials_per_s": n_run / wall if n_run and wall > 0 else None, "peak_rss_mb": peak_rss_mb()},
            "points": points}
        figures = plots.write_plots(store.dir, points, plan.grid.keys)
        summary["figures"] = figures
        summary["run"]["peak_rss_mb"] = peak_rss_mb()
        write_atomic(store.dir / SUMMARY_JSON, dumps(summary, indent=1) + "\n")
        write_atomic(store.dir / REPORT_MD, render_report(summary, figures))
        files += [SUMMARY_JSON, REPORT_MD, *figures]
        return SweepResult(store.dir, plan.n_rows, n_run, n_resumed, n_failed, wall, summary["run"]["trials_per_s"],
                           backend.name, backend.workers, files, summary)


__all__ = ["SweepResult", "default_trial", "peak_rss_mb", "run_sweep"]
