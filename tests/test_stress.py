"""The stress run (issue 10): counts, determinism, streaming, resume after an interruption, crash records, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from harvest_servo.cli import main
from harvest_servo.config.load import load_config
from harvest_servo.config.schema import FAULT_SECTIONS
from harvest_servo.geometry.twist import Twist
from harvest_servo.runner import Runner
from harvest_servo.runs.execute import COMPATIBLE, execute
from harvest_servo.stages.records import Command, CommandKind, JointCommand, RobotState, Status
from harvest_servo.sweeps import stress
from harvest_servo.sweeps.stress import (
    CommandCounter,
    StressDirError,
    StressSpec,
    StressSpecError,
    deterministic,
    draw_config,
    run_stress,
    stress_trial,
    summarize_trials,
)

SHORT = StressSpec(seed=3, duration_s=(0.3, 0.3))
ALL = StressSpec(seed=5, worlds=("citrus", "citrus_panda", "tomato"), duration_s=(0.2, 0.4))
KEYS = ("trials", "crashes", "nan_commands", "over_limit_commands", "halts", "aborts", "successes", "by_fault",
        "peak_rss_mb", "wall_s", "trials_per_s")


def _rows(out: Path) -> list[dict]:
    rows = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    return sorted(({k: v for k, v in r.items() if k != "wall_s"} for r in rows), key=lambda r: r["index"])


def test_short_run_has_no_crash_nan_or_over_limit_command(tmp_path):
    res = run_stress(SHORT, 40, tmp_path / "s")
    m = res.metrics
    for k in KEYS:
        assert k in m
    assert m["trials"] == 40 and m["complete"]
    assert (m["crashes"], m["nan_commands"], m["over_limit_commands"]) == (0, 0, 0)
    assert m["commands"] > 40  # every tick of every trial was checked
    assert m["halts"] + m["aborts"] + m["successes"] + m["timeouts"] == 40
    assert sum(g["trials"] for g in m["by_world"].values()) == 40
    on_disk = json.loads((tmp_path / "s" / "metrics.json").read_text())
    assert deterministic(on_disk) == deterministic(m)
    assert "faults" not in on_disk["by_fault"] and set(on_disk["by_fault"]) <= {*FAULT_SECTIONS, "none"}
    report = (tmp_path / "s" / "report.md").read_text()
    assert "| crashes | 0 | 0 |" in report and "By fault kind" in report
    assert (tmp_path / "s" / "plot_success_by_fault.png").stat().st_size > 1000


def test_same_seed_same_metrics_and_trials_across_worlds(tmp_path):
    a = run_stress(ALL, 24, tmp_path / "a")
    b = run_stress(ALL, 24, tmp_path / "b")
    assert deterministic(a.metrics) == deterministic(b.metrics)
    assert _rows(tmp_path / "a") == _rows(tmp_path / "b")
    assert set(a.metrics["by_world"]) == {"citrus", "citrus_panda", "tomato"}
    run_stress(StressSpec(seed=6, worlds=ALL.worlds, duration_s=ALL.duration_s), 24, tmp_path / "c")
    assert _rows(tmp_path / "c") != _rows(tmp_path / "a")


def test_interrupted_then_resumed_equals_uninterrupted(tmp_path):
    whole = run_stress(SHORT, 30, tmp_path / "whole")
    part = run_stress(SHORT, 30, tmp_path / "part", stop_after=11)  # a run stopped after 11 trials
    assert not part.complete and part.metrics["trials"] == 11
    assert "**incomplete**" in (tmp_path / "part" / "report.md").read_text()
    with pytest.raises(StressDirError, match="--resume"):
        run_stress(SHORT, 30, tmp_path / "part")
    # a kill in the middle of a line: the cut line is dropped and that trial runs again
    path = tmp_path / "part" / "trials.jsonl"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 40])
    done = run_stress(SHORT, 30, tmp_path / "part", resume=True)
    assert done.complete and done.metrics["trials_resumed"] == 10 and done.metrics["trials_run"] == 20
    assert deterministic(done.metrics) == deterministic(whole.metrics)
    assert _rows(tmp_path / "part") == _rows(tmp_path / "whole")


def test_resume_refuses_a_missing_run_or_another_spec(tmp_path):
    with pytest.raises(StressDirError, match="--resume"):
        run_stress(SHORT, 5, tmp_path / "none", resume=True)
    run_stress(SHORT, 5, tmp_path / "s", stop_after=2)
    with pytest.raises(stress.SweepDirError, match="different sweep"):
        run_stress(StressSpec(seed=4, duration_s=(0.3, 0.3)), 5, tmp_path / "s", resume=True)


def test_the_runner_streams_trials_to_disk_and_keeps_none(tmp_path):
    out = tmp_path / "s"
    seen: list[int] = []

    def trial(cfg):
        # when a trial starts, every trial before it is already a line on disk
        path = out / "trials.jsonl"
        seen.append(sum(1 for _ in open(path, "rb")) if path.exists() else 0)
        return stress_trial(cfg)

    res = run_stress(SHORT, 12, out, trial=trial)
    assert seen == list(range(12))
    # the summary is a function of trials.jsonl alone (read back line by line, not kept in memory)
    recs = sorted((json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()),
                  key=lambda r: r["index"])
    assert summarize_trials(iter(recs)) == {k: res.metrics[k] for k in summarize_trials(iter(recs))}
    # the driver's per-trial state is the store's index: a bit and an offset per trial
    store = stress.TrialStore(out, stress.StressPlan(SHORT, 12))
    assert store.done.nbytes + store.offsets.nbytes == 12 * 9


def test_a_crash_is_recorded_with_its_config_and_the_run_goes_on(tmp_path, monkeypatch):
    real = stress.execute

    def flaky(cfg, **kw):
        if cfg.name.endswith("-2") or cfg.name.endswith("-5"):
            raise ZeroDivisionError("boom in the law")
        return real(cfg, **kw)

    monkeypatch.setattr(stress, "execute", flaky)
    res = run_stress(SHORT, 8, tmp_path / "s")
    m = res.metrics
    assert m["crashes"] == 2 and m["trials"] == 8
    assert [c["trial"] for c in m["crash_list"]] == [2, 5]
    c = m["crash_list"][0]
    assert c["type"] == "ZeroDivisionError" and c["message"] == "boom in the law"
    assert c["where"].endswith("in flaky")
    cfg = load_config(tmp_path / "s" / "crash_2.yaml")  # a runnable configuration of the crashed trial
    assert cfg == draw_config(SHORT, 2)
    report = (tmp_path / "s" / "report.md").read_text()
    assert "--only-trial 2" in report and "crash_2.yaml" in report


def test_generated_configs_are_valid_deterministic_and_independent_of_n():
    for i in range(150):
        cfg = draw_config(ALL, i)
        assert cfg == draw_config(ALL, i)
        label = stress.world_label(cfg)
        kind = cfg.world.kind
        assert cfg.controller.kind in COMPATIBLE[kind][1]
        kinds = [f.kind for f in cfg.faults]
        assert len(kinds) <= 3 and len(set(kinds)) == len(kinds)
        assert all(kind in FAULT_SECTIONS[k].worlds for k in kinds)
        assert cfg.seed == stress.run_seed(ALL, i)
        if label != "tomato":
            assert 0.2 <= cfg.duration_s <= 0.4 and 30.0 <= cfg.cameras["hand"].rate_hz <= 1000.0
    assert stress.StressPlan(ALL, 10).config(stress.StressPlan(ALL, 10).row(7)) == draw_config(ALL, 7)
    assert draw_config(ALL, 3) != draw_config(ALL, 4)
    with pytest.raises(StressSpecError, match="--worlds"):
        StressSpec(worlds=("mars",))
    with pytest.raises(StressSpecError, match="--duration"):
        StressSpec(duration_s=(2.0, 1.0))


def _cmd(v, w):
    tw = Twist(np.array([v], float), np.array([w], float), "camera")
    return Command(CommandKind.TWIST, np.array([int(Status.OK)]), twist=tw)


def test_command_counter_counts_nan_and_over_limit_commands():
    state = RobotState(camera_pose=None)  # type: ignore[arg-type]
    c = CommandCounter(v_max=0.5, w_max=1.0, twist_joints=True)
    c.record(0.0, None, state, None, _cmd([0.3, 0.4, 0.0], [0.0, 0.0, 1.0]),
             JointCommand(velocity=np.array([[0.3, 0.4, 0.0, 0.0, 0.0, 1.0]])))  # exactly at the limits
    c.record(0.1, None, state, None, _cmd([0.5, 0.1, 0.0], [0.0, 0.0, 0.0]), JointCommand())
    c.record(0.2, None, state, None, _cmd([np.nan, 0.0, 0.0], [0.0, 0.0, 0.0]), JointCommand())
    assert (c.ticks, c.nan_commands, c.over_limit_commands, c.first_bad_t) == (3, 1, 1, 0.1)
    arm = CommandCounter(v_max=1.0, w_max=1.0, qdot_max=np.array([1.0, 2.0]))
    arm.record(0.0, None, state, None, _cmd([0, 0, 0], [0, 0, 0]), JointCommand(velocity=np.array([0.5, 2.5])))
    scara = CommandCounter(v_max=1.0, w_max=1.0, q_bounds=(np.zeros(2), np.ones(2)))
    scara.record(0.0, None, state, None, Command(CommandKind.SETPOINT, np.array([3])),
                 JointCommand(position=np.array([0.5, 1.5])))
    assert arm.over_limit_commands == 1 and scara.over_limit_commands == 1 and scara.count(Status.HALTED) == 1


def test_the_tap_sees_every_tick_and_changes_nothing():
    original = Runner.run
    cfg = load_config("mehta2016", ["duration_s=0.1", "physics_rate_hz=1000", "controller.rate_hz=100",
                                    "cameras.hand.rate_hz=100", "cameras.fixed.rate_hz=100"])
    rec = stress_trial(cfg)
    assert rec["ticks"] == 11 and rec["outcome"] == "timed_out" and rec["max_w_rad_s"] > 0
    assert Runner.run is original  # the tap goes through the run's recorder, nothing is patched
    tap = CommandCounter(1.0, 1.0)
    assert execute(cfg, log=False, tap=tap).metrics == execute(cfg, log=False).metrics
    assert tap.ticks == 11


def test_cli_stress_runs_and_refuses_bad_input(tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["stress", "--trials", "6", "--duration", "0.3", "0.3", "--out", str(out), "--workers", "1",
                 "--seed", "3"]) == 0
    text = capsys.readouterr().out
    assert "stress: 6 trials: 0 crashes, 0 NaN commands, 0 over-limit commands" in text
    assert main(["stress", "--trials", "6", "--duration", "0.3", "0.3", "--out", str(out), "--workers", "1",
                 "--seed", "3", "--resume"]) == 0
    assert "ran 0 (6 resumed)" in capsys.readouterr().out
    for argv, flag in [(["--trials", "0"], "--trials"), (["--trials", "-5"], "--trials"), ([], "--trials"),
                       (["--trials", "3", "--worlds", "citrus,mars"], "--worlds"),
                       (["--trials", "3", "--duration", "2", "1"], "--duration"),
                       (["--trials", "3"], "--out")]:
        extra = [] if flag == "--out" else ["--out", str(tmp_path / "new")]
        assert main(["stress", *argv, *extra]) == 2, argv
        err = capsys.readouterr().err.strip()
        assert flag in err and "\n" not in err, (argv, err)
    assert main(["stress", "--trials", "6", "--duration", "0.3", "0.3", "--out", str(out), "--seed", "3"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["stress", "--trials", "3", "--out", str(tmp_path / "empty"), "--resume"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["stress", "--only-trial", "4", "--seed", "3", "--duration", "0.3", "0.3"]) == 0
    shown = capsys.readouterr().out
    assert "name: stress-3-4" in shown and '"outcome"' in shown
