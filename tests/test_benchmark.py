"""The harvest benchmark: statistics, a small run's metrics.json, determinism, the field-case claim, the CLI's
error path."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from harvest_servo.benchmark.scenarios import BENCH_SCENARIOS, BenchScenario
from harvest_servo.benchmark.stats import mean_interval, wilson_interval
from harvest_servo.cli import main
from harvest_servo.runs import benchmark as rb
from harvest_servo.scenarios.field_case import FIELD_CASE


def test_wilson_interval_known_values() -> None:
    # Wilson (1927) / Newcombe (1998) table: 0 of 10 -> [0, 0.2775]; 5 of 10 -> [0.2366, 0.7634]
    iv = wilson_interval(0, 10)
    assert iv.lo == 0.0 and iv.hi == pytest.approx(0.2775, abs=1e-4)
    iv = wilson_interval(5, 10)
    assert iv.lo == pytest.approx(0.2366, abs=1e-4) and iv.hi == pytest.approx(0.7634, abs=1e-4)
    iv = wilson_interval(10, 10)
    assert iv.hi == 1.0 and iv.lo == pytest.approx(0.7225, abs=1e-4)
    assert wilson_interval(0, 0).value is None


def test_mean_interval_contains_the_mean() -> None:
    iv = mean_interval([1.0, 2.0, 4.0, None, math.nan])
    assert iv.n == 3 and iv.value == pytest.approx(7 / 3) and iv.lo < iv.value < iv.hi
    # t_{0.975, 2} = 4.303: half width 4.303 * s / sqrt(3)
    s = math.sqrt(((1 - 7 / 3) ** 2 + (2 - 7 / 3) ** 2 + (4 - 7 / 3) ** 2) / 2)
    assert iv.hi - iv.value == pytest.approx(4.3027 * s / math.sqrt(3), rel=1e-4)
    assert mean_interval([3.0]).lo == 3.0 and mean_interval([]).value is None
    assert mean_interval([0.1, 5.0], floor=0.0).lo == 0.0


def _short(name: str) -> BenchScenario:
    """The scenario ``name`` cut to 2 s (the test's budget)."""
    import dataclasses

    s = BENCH_SCENARIOS[name]
    return dataclasses.replace(s, case=dataclasses.replace(s.case, duration_s=2.0)) if s.case else s


@pytest.fixture
def small(monkeypatch: pytest.MonkeyPatch) -> None:
    table = dict(BENCH_SCENARIOS)
    table["still"] = _short("still")
    monkeypatch.setattr(rb, "BENCH_SCENARIOS", table)
    monkeypatch.setattr("harvest_servo.benchmark.scenarios.BENCH_SCENARIOS", table)


def test_small_benchmark_writes_metrics(tmp_path: Path, small: None) -> None:
    plan = rb.BenchPlan(("still", "tomato_still"), ("ours", "dual_camera_ibvs"), trials=2)
    res = rb.run_benchmark(plan, tmp_path / "b", plots=False)
    data = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert len(data["results"]) == 4
    for r in data["results"]:
        for k in ("controller", "scenario", "trials", "success_rate", "mean_cycle_s", "steady_rms_px", "jerk_m_s3"):
            assert k in r
            v = r[k]
            assert v is None or isinstance(v, str) or math.isfinite(v)
        applies = r["controller"] == "dual_camera_ibvs" or r["scenario"] == "still"
        assert (r["trials"] == 2) == applies and (r["not_applicable"] is None) == applies
    assert (tmp_path / "b" / "report.md").read_text().count("n/a") >= 2
    assert res.n_run == 6
    # same seeds -> identical metrics; a resume runs nothing
    again = rb.run_benchmark(plan, tmp_path / "c", plots=False)
    assert again.metrics["results"] == res.metrics["results"]
    resumed = rb.run_benchmark(plan, tmp_path / "c", resume=True, plots=False)
    assert resumed.n_run == 0 and resumed.metrics["results"] == res.metrics["results"]


def test_field_case_ours_beats_the_seed_controllers() -> None:
    seeds = (0, 1)
    out = {}
    for c in ("ours", "robust_paper", "nonrobust"):
        runs = [rb.run_bench_trial(rb.bench_config(c, FIELD_CASE.name, s)) for s in seeds]
        out[c] = (sum(r["success"] for r in runs) / len(runs), max(r["steady_rms_px"] or math.inf for r in runs),
                  min(r["steady_rms_px"] or math.inf for r in runs))
    rate, worst, _ = out["ours"]
    assert rate == 1.0 and worst <= 5.0
    for c in ("robust_paper", "nonrobust"):
        assert rate >= out[c][0] and worst < out[c][2]


def test_cli_unknown_scenario_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["benchmark", "--out", str(tmp_path / "x"), "--scenarios", "still,nope"]) == 2
    err = capsys.readouterr().err
    assert "--scenarios" in err and "nope" in err and len(err.strip().splitlines()) == 1
    assert main(["benchmark", "--out", str(tmp_path / "x"), "--controllers", "zzz"]) == 2
    assert "--controllers" in capsys.readouterr().err
