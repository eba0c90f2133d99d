"""Run issue 10's harvest benchmark: every controller (:mod:`harvest_servo.benchmark.controllers`) on every scenario
(:mod:`harvest_servo.benchmark.scenarios`) with seeded trials, then the statistics, ``metrics.json``, ``report.md``
and the figures.

Trials. Trial ``t`` of every (controller, scenario) runs with ``seed = base_seed + t`` (common random numbers: all
controllers see the same sway phase and noise draws). A (controller, scenario) pair whose controller does not run
in the scenario's world is not run; it appears in ``metrics.json`` and the report with ``trials = 0`` and its
``not_applicable`` reason. Trials run on any backend with the sweeps' interface (``backend.run(trial, tasks)``
yielding ``(row, outcome)``: :class:`~harvest_servo.sweeps.backends.LocalBackend`, ``RayBackend``; the command line
passes one) or, without one, here one after another; every outcome is appended to ``DIR/trials.jsonl`` as it
arrives, and ``resume=True`` skips the rows already there.

Metrics per trial (:func:`run_bench_trial`): citrus world -- ``success`` the IR condition was met (``reached``),
``t_reach_s`` its time (``t_depth_s``; the cycle time of the approach), ``steady_rms_px`` the true image error's RMS
over the last 2 s (:func:`~harvest_servo.worlds.citrus_metrics.citrus_trace_metrics`; ``None`` when the fruit was
behind the camera then), ``jerk_m_s3`` the RMS second difference of the commanded velocity over the same window /
``T^2`` (:func:`~harvest_servo.runs.field_case.steady_jerk`); tomato world -- ``success`` harvested,
``t_reach_s`` the event's simulated time (Wang (11)), ``steady_rms_px`` the final EIH error (px), no jerk (the
law is a sequence of position steps). Per (controller, scenario): success rate with its Wilson 95 % interval, mean
cycle time (over the successful trials) and mean steady RMS and jerk with Student-t 95 % intervals
(:mod:`harvest_servo.benchmark.stats`).

MuJoCo grove scenarios (``--mujoco``, :mod:`harvest_servo.runs.benchmark_mujoco`): the same keys (``steady_rms_px``
and ``jerk_m_s3`` over the last second of the approach; success the IR switch on the intended fruit), plus per
(controller, scenario) ``detached_rate`` (the approach pulled the target off its stem: damage; Wilson 95 %) and the
mean ``branch_contacts`` (physics steps touching a branch or stem).

"Ours wins" a scenario when its success rate is the highest, its mean cycle time and its mean steady RMS the
lowest of the controllers run there (ties count as wins); every scenario where it does not is listed with the
metric and the controller that beats it.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harvest_servo.benchmark.controllers import (
    BENCH_CONTROLLERS,
    OURS,
    SEED_CONTROLLERS,
    BenchController,
    bench_controller,
)
from harvest_servo.benchmark.scenarios import (
    BENCH_SCENARIOS,
    PLOT_FAMILIES,
    BenchScenario,
    BenchWorld,
    bench_scenario,
)
from harvest_servo.benchmark.stats import mean_interval, wilson_interval
from harvest_servo.config.load import load_config
from harvest_servo.config.schema import RunConfig
from harvest_servo.errors import HarvestServoError, require_range
from harvest_servo.experiments.mehta2016.config import Mehta2016Config
from harvest_servo.experiments.mehta2016.reproduction import gammas_for
from harvest_servo.runs.benchmark_mujoco import MjBenchTrial, mujoco_trial, run_mujoco_trial
from harvest_servo.runs.citrus import run_citrus_config
from harvest_servo.runs.execute import execute
from harvest_servo.runs.field_case import steady_jerk
from harvest_servo.scenarios.field_case import FIELD_CASE
from harvest_servo.worlds.fruit_motion import PendulumSway

TRIALS_JSONL = "trials.jsonl"
METRICS_JSON = "metrics.json"
REPORT_MD = "report.md"
DEFAULT_TRIALS = 2
MAX_TRIALS = 10_000
#: The field-case targets of issue 10.
TARGET_STEADY_PX = 5.0
TARGET_REACH_S = 3.0


@dataclass(frozen=True)
class BenchRow:
    """One trial: ``controller`` on ``scenario``, trial index and seed; ``id`` is stable (resume key)."""

    controller: str
    scenario: str
    trial: int
    seed: int

    @property
    def id(self) -> str:
        return f"{self.controller}/{self.scenario}/s{self.seed}"


def bench_config(controller: BenchController | str, scenario: BenchScenario | str, seed: int) -> RunConfig:
    """The validated configuration of ``controller`` on ``scenario`` with ``seed`` (the controller must apply to
    the scenario's world)."""
    c = bench_controller(controller) if isinstance(controller, str) else controller
    s = bench_scenario(scenario) if isinstance(scenario, str) else scenario
    if not c.applies(s.world):
        raise HarvestServoError(f"controller {c.name!r} does not run in scenario {s.name!r}: {c.not_applicable}")
    ov = s.config_overrides(seed)
    ov.update(dict(c.overrides_for(s.world)))
    if c.bounding_gammas and s.case is not None:
        case = s.case
        motion = PendulumSway(case.stem_mm / 1000.0, np.deg2rad(case.amplitude_deg), case.omega_rad_s)
        gb = gammas_for(Mehta2016Config(), motion)
        ov["controller.gains.gamma_omega"] = min(float(gb.gamma_w), 1e4)
        ov["controller.gains.gamma_p_px_s"] = min(float(gb.gamma_p), 1e6)
        ov["controller.gains.gamma_d_mm_s"] = min(float(gb.gamma_d) * 1000.0, 1e6)
    return load_config(s.preset, ov)


def bench_task(controller: BenchController | str, scenario: BenchScenario | str, seed: int
               ) -> RunConfig | MjBenchTrial:
    """What :func:`run_bench_trial` runs: :func:`bench_config`, or in the MuJoCo world its :class:`MjBenchTrial`."""
    s = bench_scenario(scenario) if isinstance(scenario, str) else scenario
    cfg = bench_config(controller, s, seed)
    return mujoco_trial(cfg, s, seed) if s.mujoco else cfg


def _finite(x: Any) -> float | None:
    if x is None or isinstance(x, bool):
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def run_bench_trial(cfg: RunConfig | MjBenchTrial) -> dict[str, Any]:
    """One trial's benchmark metrics (module docstring); deterministic in ``cfg``."""
    if isinstance(cfg, MjBenchTrial):
        return run_mujoco_trial(cfg)
    if cfg.world.kind == BenchWorld.CITRUS.value:
        res = run_citrus_config(cfg, log=True)
        m = res.metrics
        jerk = None
        if res.log is not None:
            cmd = next(s for s in res.log.scalars if s.topic == "/control/command")
            v = np.stack([cmd.columns["v_x"], cmd.columns["v_y"], cmd.columns["v_z"]], -1)
            jerk = steady_jerk(np.asarray(cmd.t, float), v)
        success = bool(m["reached"])
        return {"success": success, "t_reach_s": _finite(m["t_depth_s"]) if success else None,
                "steady_rms_px": _finite(m["steady_rms_px"]), "jerk_m_s3": _finite(jerk),
                "max_speed_m_s": _finite(m["max_speed_m_s"]), "t_fov_s": _finite(m["t_fov_s"])}
    m = execute(cfg, log=False).metrics
    success = bool(m["success"])
    return {"success": success, "t_reach_s": _finite(m["time_sim_s"]) if success else None,
            "steady_rms_px": _finite(m["final_error_px"]), "jerk_m_s3": None, "max_speed_m_s": None,
            "t_fov_s": None, "status": m["status"], "cause": m["cause"]}


@dataclass(frozen=True)
class BenchPlan:
    """What a benchmark runs: ``scenarios`` x ``controllers`` x ``trials`` seeds from ``base_seed``."""

    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    trials: int = DEFAULT_TRIALS
    base_seed: int = 0

    def __post_init__(self) -> None:
        for s in self.scenarios:
            bench_scenario(s)
        for c in self.controllers:
            bench_controller(c)
        if not self.scenarios or not self.controllers:
            raise HarvestServoError("a benchmark needs at least one scenario and one controller")
        require_range("trials", self.trials, 1, MAX_TRIALS)
        require_range("base_seed", self.base_seed, 0, 2**62)

    def pairs(self) -> Iterator[tuple[BenchController, BenchScenario]]:
        for s in self.scenarios:
            for c in self.controllers:
                yield BENCH_CONTROLLERS[c], BENCH_SCENARIOS[s]

    def rows(self) -> list[BenchRow]:
        """Every runnable trial, trial-major (an interrupted run has covered every pair evenly)."""
        return [BenchRow(c.name, s.name, t, self.base_seed + t) for t in range(self.trials)
                for c, s in self.pairs() if c.applies(s.world)]


def _read_jsonl(path: Path) -> dict[str, dict[str, Any]]:
    done: dict[str, dict[str, Any]] = {}
    if not path.exists():
        return done
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:  # a line cut by an interruption
            continue
        if isinstance(rec, dict) and "id" in rec:
            done[str(rec["id"])] = rec
    return done


def _serial_run(trial: Callable[[RunConfig], Mapping[str, Any]], tasks: Iterable[tuple[BenchRow, RunConfig]]
                ) -> Iterator[tuple[BenchRow, Any]]:
    @dataclass(frozen=True)
    class _Outcome:
        metrics: dict[str, Any] | None
        error: str | None
        wall_s: float

    for row, cfg in tasks:
        t0 = time.perf_counter()
        try:
            out = _Outcome(dict(trial(cfg)), None, time.perf_counter() - t0)
        except HarvestServoError as exc:
            out = _Outcome(None, f"{type(exc).__name__}: {' '.join(str(exc).split())}", time.perf_counter() - t0)
        yield row, out


def _json(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, np.floating | np.integer | np.bool_):
        return _json(x.item())
    if isinstance(x, Mapping):
        return {str(k): _json(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json(v) for v in x]
    return x


def dumps(x: Any, **kw: Any) -> str:
    return json.dumps(_json(x), allow_nan=False, **kw)


@dataclass
class BenchmarkResult:
    """What :func:`run_benchmark` did and wrote."""

    out_dir: Path
    n_rows: int
    n_run: int
    n_resumed: int
    n_failed: int
    wall_s: float
    metrics: dict[str, Any] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)


def run_benchmark(plan: BenchPlan, out_dir: Path | str, backend: Any = None, *, resume: bool = False,
                  progress: bool = False, plots: bool = True) -> BenchmarkResult:
    """Run ``plan`` into ``out_dir`` (created) on ``backend`` (default: here, one trial after another) and write
    ``metrics.json``, ``report.md`` and the figures. ``resume``: keep the trials already in ``trials.jsonl`` (else
    it is started afresh). ``progress``: a tqdm bar, only on a terminal."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jl = out / TRIALS_JSONL
    done = _read_jsonl(jl) if resume else {}
    if not resume and jl.exists():
        jl.unlink()
    rows = plan.rows()
    pending = [r for r in rows if r.id not in done]
    t0 = time.perf_counter()
    tasks = ((r, bench_task(r.controller, r.scenario, r.seed)) for r in pending)
    bar = None
    if progress and sys.stderr.isatty() and pending:
        from tqdm import tqdm

        bar = tqdm(total=len(rows), initial=len(rows) - len(pending), unit="trial", file=sys.stderr,
                   desc="benchmark")
    n_run = 0
    results = backend.run(run_bench_trial, tasks) if backend is not None else _serial_run(run_bench_trial, tasks)
    with open(jl, "a") as fh:
        try:
            for row, outcome in results:
                rec = {"id": row.id, **asdict(row), "metrics": outcome.metrics, "error": outcome.error,
                       "wall_s": outcome.wall_s}
                fh.write(dumps(rec) + "\n")
                fh.flush()
                done[row.id] = json.loads(dumps(rec))
                n_run += 1
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
            close = getattr(results, "close", None)
            if close is not None:
                close()
    wall = time.perf_counter() - t0
    records = [done[r.id] for r in rows if r.id in done]
    metrics = summarize(plan, records)
    metrics["run"] = {"backend": getattr(backend, "name", "serial"), "workers": getattr(backend, "workers", 1),
                      "trials_run": n_run, "trials_resumed": len(rows) - len(pending), "wall_s": wall}
    files = [TRIALS_JSONL]
    figures = write_plots(out, metrics) if plots else []
    metrics["figures"] = figures
    (out / METRICS_JSON).write_text(dumps(metrics, indent=1) + "\n")
    (out / REPORT_MD).write_text(render_report(metrics))
    files += [METRICS_JSON, REPORT_MD, *figures]
    n_failed = sum(1 for r in records if r.get("error"))
    return BenchmarkResult(out, len(rows), n_run, len(rows) - len(pending), n_failed, wall, metrics, files)


# --- statistics ------------------------------------------------------------------------------------------------
def _cell(controller: BenchController, scenario: BenchScenario, recs: list[dict[str, Any]], trials: int
          ) -> dict[str, Any]:
    base: dict[str, Any] = {"controller": controller.name, "scenario": scenario.name, "world": scenario.world.value}
    if not controller.applies(scenario.world):
        return {**base, "trials": 0, "success_rate": None, "mean_cycle_s": None, "steady_rms_px": None,
                "jerk_m_s3": None, "not_applicable": controller.reason_for(scenario.world)}
    ok = [r["metrics"] for r in recs if r.get("metrics") is not None]
    failed = [r["error"] for r in recs if r.get("error")]
    succ = wilson_interval(sum(bool(m["success"]) for m in ok), len(ok))
    cyc = mean_interval([m["t_reach_s"] for m in ok if m["success"]], floor=0.0)
    rms = mean_interval([m["steady_rms_px"] for m in ok], floor=0.0)
    jerk = mean_interval([m["jerk_m_s3"] for m in ok], floor=0.0)
    reach = [m["t_reach_s"] for m in ok if m["success"] and m["t_reach_s"] is not None]
    extra: dict[str, Any] = {}
    if scenario.mujoco:
        det = wilson_interval(sum(bool(m.get("detached")) for m in ok), len(ok))
        br = mean_interval([m.get("branch_contacts") for m in ok], floor=0.0)
        extra = {"detached_rate": det.value, "detached_ci95": [det.lo, det.hi], "branch_contacts": br.value,
                 "branch_contacts_ci95": [br.lo, br.hi]}
    return {**base, "trials": len(ok), "trials_planned": trials, "trials_failed": len(failed),
            "success_rate": succ.value, "success_ci95": [succ.lo, succ.hi],
            "mean_cycle_s": cyc.value, "cycle_ci95": [cyc.lo, cyc.hi], "max_cycle_s": max(reach) if reach else None,
            "steady_rms_px": rms.value, "steady_rms_ci95": [rms.lo, rms.hi],
            "steady_rms_missing": len(ok) - rms.n, "max_steady_rms_px": max(
                (m["steady_rms_px"] for m in ok if m["steady_rms_px"] is not None), default=None),
            "jerk_m_s3": jerk.value, "jerk_ci95": [jerk.lo, jerk.hi], "errors": failed[:3],
            "not_applicable": None, **extra}


def _lt(a: float | None, b: float | None) -> bool:
    """``a`` strictly better (lower) than ``b``; a missing value is worst."""
    if a is None:
        return False
    return b is None or a < b - 1e-12


def verdicts(results: list[dict[str, Any]], scenario: str) -> dict[str, Any]:
    """Whether ours wins ``scenario`` (module docstring), and where it loses, on what and to whom."""
    rows = [r for r in results if r["scenario"] == scenario and r["trials"] > 0]
    ours = next((r for r in rows if r["controller"] == OURS), None)
    if ours is None:
        return {"scenario": scenario, "ours_runs": False, "wins": None, "losses": []}
    losses = []
    for r in rows:
        if r is ours:
            continue
        if (r["success_rate"] or 0.0) > (ours["success_rate"] or 0.0) + 1e-12:
            losses.append({"metric": "success_rate", "by": r["controller"], "theirs": r["success_rate"],
                           "ours": ours["success_rate"]})
        for key in ("mean_cycle_s", "steady_rms_px"):
            if _lt(r[key], ours[key]):
                losses.append({"metric": key, "by": r["controller"], "theirs": r[key], "ours": ours[key]})
    return {"scenario": scenario, "ours_runs": True, "wins": not losses, "losses": losses}


def field_claim(results: list[dict[str, Any]]) -> dict[str, Any] | None:
    """Issue 10's target in the field case: ours <= 5 px steady RMS (every trial), the fruit reached within 3 s
    (every trial), and better than the seed controllers (:data:`SEED_CONTROLLERS` that ran) on success rate (at
    least as high) and mean cycle time (lower, or they never reached)."""
    rows = {r["controller"]: r for r in results if r["scenario"] == FIELD_CASE.name and r["trials"] > 0}
    ours = rows.get(OURS)
    if ours is None:
        return None
    checks = {
        "steady_rms_le_5px": ours["max_steady_rms_px"] is not None and ours["max_steady_rms_px"] <= TARGET_STEADY_PX
        and ours["steady_rms_missing"] == 0,
        "reached_within_3s": ours["success_rate"] == 1.0 and ours["max_cycle_s"] is not None
        and ours["max_cycle_s"] <= TARGET_REACH_S,
    }
    for c in SEED_CONTROLLERS:
        if c in rows:
            r = rows[c]
            checks[f"success_ge_{c}"] = (ours["success_rate"] or 0.0) >= (r["success_rate"] or 0.0)
            checks[f"cycle_lt_{c}"] = _lt(ours["mean_cycle_s"], r["mean_cycle_s"]) or (
                r["mean_cycle_s"] is None and ours["mean_cycle_s"] is not None)
    return {"scenario": FIELD_CASE.name, "checks": checks, "holds": all(checks.values()),
            "ours": {k: ours[k] for k in ("success_rate", "mean_cycle_s", "max_cycle_s", "steady_rms_px",
                                          "max_steady_rms_px")}}


def summarize(plan: BenchPlan, records: list[dict[str, Any]]) -> dict[str, Any]:
    """``metrics.json``'s content (without the run section and figures)."""
    by: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        by.setdefault((r["controller"], r["scenario"]), []).append(r)
    results = [_cell(c, s, by.get((c.name, s.name), []), plan.trials) for c, s in plan.pairs()]
    scen = {s: BENCH_SCENARIOS[s] for s in plan.scenarios}
    return {
        "plan": {"scenarios": list(plan.scenarios), "controllers": list(plan.controllers), "trials": plan.trials,
                 "base_seed": plan.base_seed},
        "scenarios": {n: {"world": s.world.value, "description": s.description, "levels": s.levels}
                      for n, s in scen.items()},
        "controllers": {n: {"label": BENCH_CONTROLLERS[n].label} for n in plan.controllers},
        "results": results,
        "verdicts": [verdicts(results, s) for s in plan.scenarios],
        "field_case": field_claim(results),
    }


# --- report and figures ------------------------------------------------------------------------------------------
def _f(x: Any, digits: int = 3) -> str:
    if x is None:
        return "—"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def _ci(lo: Any, hi: Any) -> str:
    return "" if lo is None or hi is None else f" [{_f(lo)}, {_f(hi)}]"


def render_report(metrics: Mapping[str, Any]) -> str:
    """``report.md``: the field-case claim, one table per scenario, where ours does not win in words, the figures."""
    plan = metrics["plan"]
    lines = ["# Harvest benchmark", "",
             f"{len(plan['controllers'])} controllers x {len(plan['scenarios'])} scenarios x {plan['trials']} "
             f"seeded trials (seeds {plan['base_seed']}..{plan['base_seed'] + plan['trials'] - 1}, the same for every "
             "controller). Success: the fruit reached (IR condition; tomato: harvested), Wilson 95 % interval. "
             "Cycle: mean time to reach over the successful trials (tomato: the event's simulated time), "
             "Student-t 95 %. Steady: RMS true image error over the last 2 s (tomato: final EIH error). Jerk: RMS "
             "second difference of the commanded velocity / T^2 over the last 2 s.", ""]
    fc = metrics.get("field_case")
    if fc is not None:
        o = fc["ours"]
        lines += [f"## Field case `{fc['scenario']}`", "",
                  f"Ours: success {_f(o['success_rate'])}, mean cycle {_f(o['mean_cycle_s'])} s (max "
                  f"{_f(o['max_cycle_s'])} s), steady RMS {_f(o['steady_rms_px'])} px (max "
                  f"{_f(o['max_steady_rms_px'])} px). Target (<= {TARGET_STEADY_PX:g} px, reached within "
                  f"{TARGET_REACH_S:g} s, better than the seed controllers on success and cycle time): "
                  f"**{'holds' if fc['holds'] else 'does not hold'}**.", ""]
        lines += [f"- {k}: {'yes' if v else '**no**'}" for k, v in fc["checks"].items()] + [""]
    losses = [v for v in metrics["verdicts"] if v["ours_runs"] and not v["wins"]]
    lines += ["## Where ours does not win", ""]
    if not losses:
        lines += ["Ours wins every scenario it runs in (highest success rate, lowest cycle time and steady error).",
                  ""]
    for v in losses:
        words = "; ".join(f"{lo['metric']}: {lo['by']} {_f(lo['theirs'])} vs ours {_f(lo['ours'])}"
                          for lo in v["losses"])
        lines.append(f"- `{v['scenario']}`: {words}.")
    na = [v["scenario"] for v in metrics["verdicts"] if not v["ours_runs"]]
    if na:
        lines += ["", f"Ours does not run in {', '.join(f'`{s}`' for s in na)} (tomato world: "
                      f"{BENCH_CONTROLLERS[OURS].not_applicable})."]
    lines += [""]
    for name in plan["scenarios"]:
        s = metrics["scenarios"][name]
        mj = s["world"] == BenchWorld.MUJOCO.value
        lines += [f"## `{name}`", "", s["description"] + f" ({s['world']}).", "",
                  "| controller | trials | success [95 %] | cycle s [95 %] | steady px [95 %] | jerk m/s^3 |"
                  + (" detached | branch contacts |" if mj else ""),
                  "|---|---|---|---|---|---|" + ("---|---|" if mj else "")]
        if mj:
            lines[-4] = (s["description"] + f" ({s['world']}). Steady and jerk over the last second of the "
                         "approach; detached: the approach pulled the target off its stem (damage); branch "
                         "contacts: physics steps (600 Hz) touching a branch or stem.")
        for r in (r for r in metrics["results"] if r["scenario"] == name):
            label = metrics["controllers"][r["controller"]]["label"]
            if r["not_applicable"]:
                lines.append(f"| {label} | 0 | n/a | n/a | n/a | n/a |" + (" n/a | n/a |" if mj else ""))
                continue
            lines.append(f"| {label} | {r['trials']} | {_f(r['success_rate'])}{_ci(*r['success_ci95'])} | "
                         f"{_f(r['mean_cycle_s'])}{_ci(*r['cycle_ci95'])} | "
                         f"{_f(r['steady_rms_px'])}{_ci(*r['steady_rms_ci95'])} | {_f(r['jerk_m_s3'])} |"
                         + (f" {_f(r.get('detached_rate'))} | {_f(r.get('branch_contacts'))} |" if mj else ""))
        na_rows = [r for r in metrics["results"] if r["scenario"] == name and r["not_applicable"]]
        if na_rows:
            lines += ["", "Not applicable: " + "; ".join(f"{r['controller']} ({r['not_applicable']})"
                                                          for r in na_rows[:1]) +
                      (f" (also {', '.join(r['controller'] for r in na_rows[1:])})" if len(na_rows) > 1 else "")]
        lines.append("")
    figs = metrics.get("figures") or []
    if figs:
        lines += ["## Figures", ""] + [f"![{f}]({f})" for f in figs] + [""]
    return "\n".join(lines)


def write_plots(out: Path, metrics: Mapping[str, Any]) -> list[str]:
    """``success_vs_fault.png`` (success vs sway, drop-out and latency), ``error_vs_camera_rate.png`` and
    ``per_controller.png`` (success rate and steady error of every controller on every scenario)."""
    from harvest_servo.report.plotting import plt, save

    results = [r for r in metrics["results"] if r["trials"] > 0]
    scen = metrics["scenarios"]
    ctrls = list(metrics["plan"]["controllers"])
    files = []

    def series(family: str, key: str) -> dict[str, tuple[list[float], list[float], list[Any]]]:
        out_: dict[str, tuple[list[float], list[float], list[Any]]] = {}
        for c in ctrls:
            pts = sorted((scen[r["scenario"]]["levels"][family], r[key], r) for r in results
                         if r["controller"] == c and family in scen[r["scenario"]]["levels"] and r[key] is not None)
            if len(pts) >= 2:
                out_[c] = ([p[0] for p in pts], [p[1] for p in pts], [p[2] for p in pts])
        return out_

    fams = [f for f in ("sway", "dropout", "latency") if series(f, "success_rate")]
    if fams:
        fig, axes = plt.subplots(1, len(fams), figsize=(5 * len(fams), 4), squeeze=False)
        for ax, fam in zip(axes[0], fams, strict=True):
            for c, (x, y, rs) in series(fam, "success_rate").items():
                lo = [y_ - r["success_ci95"][0] for y_, r in zip(y, rs, strict=True)]
                hi = [r["success_ci95"][1] - y_ for y_, r in zip(y, rs, strict=True)]
                ax.errorbar(x, y, yerr=[lo, hi], marker="o", ms=3, capsize=2, lw=1, label=c)
            ax.set_xlabel(PLOT_FAMILIES[fam])
            ax.set_ylabel("success rate")
            ax.set_ylim(-0.05, 1.05)
        axes[0][0].legend(fontsize=6)
        fig.suptitle("success vs fault level (Wilson 95 %)")
        save(fig, out / "success_vs_fault.png")
        files.append("success_vs_fault.png")
    rate = series("camera_rate", "steady_rms_px")
    if rate:
        fig, ax = plt.subplots(figsize=(6, 4))
        for c, (x, y, _) in rate.items():
            ax.plot(x, y, marker="o", ms=3, lw=1, label=c)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(PLOT_FAMILIES["camera_rate"])
        ax.set_ylabel("steady RMS image error (px)")
        ax.legend(fontsize=6)
        fig.suptitle("steady error vs camera rate (140 mm sway, no latency)")
        save(fig, out / "error_vs_camera_rate.png")
        files.append("error_vs_camera_rate.png")
    names = list(metrics["plan"]["scenarios"])
    if results:
        fig, axes = plt.subplots(2, 1, figsize=(max(6, 0.5 * len(names) + 3), 1.0 * len(ctrls) + 4))
        for ax, key, title in ((axes[0], "success_rate", "success rate"),
                               (axes[1], "steady_rms_px", "log10 steady RMS (px)")):
            M = np.full((len(ctrls), len(names)), np.nan)
            for r in results:
                v = r[key]
                if v is not None:
                    M[ctrls.index(r["controller"]), names.index(r["scenario"])] = (
                        math.log10(max(v, 1e-3)) if key == "steady_rms_px" else v)
            im = ax.imshow(M, aspect="auto", cmap="viridis" if key == "success_rate" else "magma_r")
            ax.set_yticks(range(len(ctrls)), ctrls, fontsize=7)
            ax.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=7)
            ax.set_title(title, fontsize=9)
            fig.colorbar(im, ax=ax)
        fig.suptitle("per controller (blank: not applicable)")
        fig.tight_layout()
        save(fig, out / "per_controller.png")
        files.append("per_controller.png")
    return files


def parse_names(text: str | None, table: Mapping[str, Any], default: Sequence[str]) -> tuple[str, ...]:
    """``a,b,c`` -> names checked against ``table`` (``None``: ``default``); an unknown name raises."""
    if text is None:
        return tuple(default)
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise HarvestServoError(f"no names given; choose from {list(table)}")
    for n in names:
        if n not in table:
            raise HarvestServoError(f"{n!r} is not one of {list(table)}")
    return names


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 8))


__all__ = ["BenchPlan", "BenchRow", "BenchmarkResult", "bench_config", "bench_task", "field_claim", "parse_names",
           "render_report", "run_bench_trial", "run_benchmark", "summarize", "verdicts", "write_plots"]
