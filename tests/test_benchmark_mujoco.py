"""The benchmark's MuJoCo grove scenarios: a short trial of ours and of the robust law gives finite metrics with the
benchmark's keys and the grove's; the scenarios are absent without ``--mujoco``; n/a reasons in the grove."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest

from harvest_servo.benchmark.controllers import BENCH_CONTROLLERS
from harvest_servo.benchmark.scenarios import (
    BENCH_SCENARIOS,
    DEFAULT_SCENARIOS,
    MUJOCO_SCENARIOS,
    BenchScenario,
    BenchWorld,
)
from harvest_servo.cli import main
from harvest_servo.runs import benchmark as rb
from harvest_servo.worlds.mj.render import gl_backend

needs_gl = pytest.mark.skipif(gl_backend() is None, reason="no OpenGL backend (EGL or OSMesa) can be created here")
KEYS = ("success", "t_reach_s", "steady_rms_px", "jerk_m_s3", "detached", "n_detached", "branch_contacts",
        "leaf_contacts", "ir_fired", "target")


def _short(name: str, duration_s: float = 2.0) -> BenchScenario:
    return dataclasses.replace(BENCH_SCENARIOS[name], duration_s=duration_s)


@needs_gl
@pytest.mark.parametrize("controller", ["ours", "robust_bounding"])
def test_a_short_grove_trial_gives_finite_metrics(controller: str) -> None:
    task = rb.bench_task(controller, _short("grove_wind"), 0)
    assert task.config.robot.kind == "panda" and task.grove == ()
    m = rb.run_bench_trial(task)
    for k in KEYS:
        assert k in m
    assert isinstance(m["success"], bool) and isinstance(m["detached"], bool)
    assert m["steady_rms_px"] is not None and math.isfinite(m["steady_rms_px"]) and m["steady_rms_px"] >= 0.0
    assert m["jerk_m_s3"] is not None and math.isfinite(m["jerk_m_s3"])
    assert m["duration_s"] <= 2.0 + 1e-9
    if m["success"]:  # the IR switch on the intended fruit, before the end
        assert m["ir_fired"] and 0.0 < m["t_reach_s"] <= m["duration_s"] + 1e-9
    else:
        assert m["t_reach_s"] is None
    assert m["branch_contacts"] >= 0 and 0 <= m["n_detached"] <= 6
    assert rb.run_bench_trial(task) == m  # deterministic in the trial's seed


@needs_gl
def test_strong_gusts_change_the_grove_and_the_summary_has_the_grove_keys(tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    assert dict(BENCH_SCENARIOS["grove_gust_strong"].grove)["wind_mean_force_n"] > 0.3
    table = dict(BENCH_SCENARIOS)
    table["grove_wind"] = _short("grove_wind", 1.0)
    monkeypatch.setattr(rb, "BENCH_SCENARIOS", table)
    monkeypatch.setattr("harvest_servo.benchmark.scenarios.BENCH_SCENARIOS", table)
    plan = rb.BenchPlan(("grove_wind",), ("ours", "robust_paper"), trials=1)
    res = rb.run_benchmark(plan, tmp_path / "b", plots=False)
    assert res.n_run == 1 and res.n_failed == 0
    rows = {r["controller"]: r for r in json.loads((tmp_path / "b" / "metrics.json").read_text())["results"]}
    ours = rows["ours"]
    for k in ("success_rate", "steady_rms_px", "jerk_m_s3", "detached_rate", "branch_contacts"):
        assert ours[k] is not None and math.isfinite(ours[k])
    assert ours["world"] == BenchWorld.MUJOCO.value
    assert rows["robust_paper"]["trials"] == 0 and "printed" in rows["robust_paper"]["not_applicable"]
    assert "detached" in (tmp_path / "b" / "report.md").read_text()


def test_the_grove_is_absent_without_mujoco(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert set(MUJOCO_SCENARIOS) == {"grove_wind", "grove_gust_strong"}
    assert not set(MUJOCO_SCENARIOS) & set(DEFAULT_SCENARIOS)
    assert main(["benchmark", "--out", str(tmp_path / "x"), "--scenarios", "grove_wind"]) == 2
    err = capsys.readouterr().err
    assert "--scenarios" in err and "--mujoco" in err and len(err.strip().splitlines()) == 1
    # every citrus variant the grove does not run says why
    for c in BENCH_CONTROLLERS.values():
        r = c.reason_for(BenchWorld.MUJOCO)
        assert (r is None) == c.applies(BenchWorld.MUJOCO)
    assert {c.name for c in BENCH_CONTROLLERS.values() if c.applies(BenchWorld.MUJOCO)} == {
        "ours", "robust_bounding", "nonrobust", "ibvs_current", "pbvs", "dual_camera_ibvs"}
