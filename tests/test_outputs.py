"""Outputs: atomic directories (a run replaces earlier results only at its end; an interrupted or failed run leaves
them whole and removes its staging directory), strict JSON, a writer for every registered experiment, and
``reproduce`` subcommands generated from the registry."""

import argparse
import json
import math
import os
import signal
import stat
import subprocess
import sys
import time

import pytest

from harvest_servo.cli import build_parser, main
from harvest_servo.experiments import registry
from harvest_servo.experiments.contract import Claim, ReproductionResult, Verdict
from harvest_servo.report import writers
from harvest_servo.report.markdown import claims_from_json
from harvest_servo.report.output_dir import AtomicOutputDir


def _strict_json(text):
    def bad(c):
        raise AssertionError(f"non-standard JSON constant {c}")
    return json.loads(text, parse_constant=bad)


def _previous_results(d):
    d.mkdir(parents=True)
    (d / "metrics.json").write_text('{"old": true}')
    (d / "report.md").write_text("# old report\n")
    (d / "fig.png").write_bytes(b"old png")
    return {p.name: p.read_bytes() for p in d.iterdir()}


def _left_over(parent, name):
    return [p.name for p in parent.iterdir() if p.name.startswith(f".{name}.")]


# -- AtomicOutputDir --------------------------------------------------------------------------------------------

def test_atomic_dir_replaces_previous_results_at_the_end(tmp_path):
    target = tmp_path / "res"
    _previous_results(target)
    with AtomicOutputDir(target) as tmp:
        assert tmp.parent == tmp_path and tmp != target
        (tmp / "metrics.json").write_text('{"new": true}')
        assert (target / "metrics.json").read_text() == '{"old": true}'  # untouched until the end
    assert sorted(p.name for p in target.iterdir()) == ["metrics.json"]  # stale files of the old run are gone
    assert (target / "metrics.json").read_text() == '{"new": true}'
    assert not _left_over(tmp_path, "res")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o777 & ~umask  # not mkdtemp's private 0700


@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError, OSError])
def test_atomic_dir_interrupted_leaves_previous_results_whole(tmp_path, exc):
    target = tmp_path / "res"
    before = _previous_results(target)
    with pytest.raises(exc), AtomicOutputDir(target) as tmp:
        (tmp / "metrics.json").write_text("half")
        raise exc("stop")
    assert {p.name: p.read_bytes() for p in target.iterdir()} == before
    assert not _left_over(tmp_path, "res")


def test_atomic_dir_creates_parents_and_removes_them_on_failure(tmp_path):
    target = tmp_path / "a" / "b" / "res"
    with pytest.raises(KeyboardInterrupt), AtomicOutputDir(target):
        raise KeyboardInterrupt
    assert not (tmp_path / "a").exists()
    with AtomicOutputDir(target) as tmp:
        (tmp / "x").write_text("1")
    assert (target / "x").read_text() == "1"


def test_atomic_dir_refuses_a_file(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(NotADirectoryError):
        AtomicOutputDir(f).open()


# -- the command line writes atomically and handles Ctrl-C ------------------------------------------------------

def test_interrupted_reproduce_keeps_previous_results(tmp_path, monkeypatch, capsys):
    """Ctrl-C mid-run: exit 130, one line, the earlier results whole, no staging directory left."""
    out = tmp_path / "m"
    before = _previous_results(out)
    exp = registry.get_experiment("mehta2016")

    def interrupted_run(cfg, progress=False):
        raise KeyboardInterrupt

    monkeypatch.setattr(exp, "run", interrupted_run)
    assert main(["reproduce", "mehta2016", "--out", str(out), "--quick", "--no-progress"]) == 130
    err = capsys.readouterr().err
    assert err.strip().splitlines() == ["harvest-servo: interrupted"]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not _left_over(tmp_path, "m")


def _fake_result(name="wang"):
    return ReproductionResult(name, {"seed": 0, "x": float("nan"), "y": [1.0, float("inf")], "z": -math.inf},
                              [Claim("a claim with ||pipes||", "1", "2", Verdict.DEVIATES, "why", "cond")], None)


def test_interrupt_while_writing_keeps_previous_results(tmp_path, monkeypatch, capsys):
    """Ctrl-C (or an error) after the writer has written some files: the earlier results stay whole."""
    out = tmp_path / "w"
    before = _previous_results(out)
    monkeypatch.setattr(registry.get_experiment("wang"), "run", lambda cfg, progress=False: _fake_result())
    for exc, code in ((KeyboardInterrupt, 130), (RuntimeError, 1)):
        def half_writer(result, out_dir, exc=exc):
            (out_dir / "metrics.json").write_text("half")
            raise exc("mid-write")

        monkeypatch.setitem(writers.WRITERS, "wang", half_writer)
        assert main(["reproduce", "wang", "--out", str(out), "--no-progress"]) == code
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
        assert not _left_over(tmp_path, "w")


def test_successful_reproduce_replaces_previous_results(tmp_path, monkeypatch, capsys):
    out = tmp_path / "w"
    _previous_results(out)
    monkeypatch.setattr(registry.get_experiment("wang"), "run", lambda cfg, progress=False: _fake_result())
    monkeypatch.setitem(writers.WRITERS, "wang", writers.write_generic)
    assert main(["reproduce", "wang", "--out", str(out), "--no-progress"]) == 0
    assert "0/1 claims matched" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "report.md"]
    assert not _left_over(tmp_path, "w")


# -- strict JSON ------------------------------------------------------------------------------------------------

def test_metrics_json_has_no_nan_or_infinity(tmp_path):
    writers.write_generic(_fake_result(), tmp_path)
    text = (tmp_path / "metrics.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    m = _strict_json(text)
    assert m["x"] is None and m["y"] == [1.0, None] and m["z"] is None and m["figures"] == []
    assert claims_from_json(m["claims"]) == _fake_result().claims
    report = (tmp_path / "report.md").read_text()
    assert "**deviates**" in report and "\\|\\|pipes\\|\\|" in report  # pipes escaped inside the table


def test_dump_json_refuses_what_jsonable_cannot_clean(tmp_path):
    writers.dump_json(tmp_path / "a.json", {"a": float("nan"), "b": (1, 2)})
    assert _strict_json((tmp_path / "a.json").read_text()) == {"a": None, "b": [1, 2]}


def test_wang_quick_writes_strict_json_and_figures(tmp_path, capsys):
    out = tmp_path / "w"
    assert main(["reproduce", "wang", "--out", str(out), "--quick", "--no-progress"]) == 0
    m = _strict_json((out / "metrics.json").read_text())
    assert len(m["figures"]) == 4 and all((out / f).stat().st_size > 1000 for f in m["figures"])
    assert m["claims"] and "comparison" not in m
    report = (out / "report.md").read_text()
    assert "| claim | condition | paper | ours | verdict | reason |" in report and "0.1835" in report
    assert "success" in capsys.readouterr().out


# -- the registry drives the writers and the command line ---------------------------------------------------------

def test_every_registered_experiment_has_a_writer():
    assert set(registry.names()) <= set(writers.WRITERS)


def _reproduce_parsers(parser):
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    rep = sub.choices["reproduce"]
    return next(a for a in rep._actions if isinstance(a, argparse._SubParsersAction)).choices


def _reproduce_choices(parser):
    return set(_reproduce_parsers(parser))


def test_reproduce_subcommands_come_from_the_registry(monkeypatch, tmp_path, capsys):
    assert _reproduce_choices(build_parser()) == set(registry.names())

    class Toy:
        name, title, seed_file = "toy2025", "A toy paper", "toy.txt"

        def config(self, *, quick=False, seed=0):
            return {"quick": quick, "seed": seed}

        def run(self, config, *, progress=False):
            return ReproductionResult("toy2025", {"seed": config["seed"], "v": float("inf")},
                                      [Claim("c", "1", "1", Verdict.MATCHED)], config)

    real = registry.experiments_by_name()
    monkeypatch.setattr(registry, "experiments_by_name", lambda: {**real, "toy2025": Toy()})
    assert _reproduce_choices(build_parser()) == {*real, "toy2025"}
    out = tmp_path / "toy"
    assert main(["reproduce", "toy2025", "--out", str(out), "--seed", "7", "--no-progress"]) == 0
    assert "toy2025: 1/1 claims matched" in capsys.readouterr().out
    m = _strict_json((out / "metrics.json").read_text())
    assert m["seed"] == 7 and m["v"] is None
    leaves = {n: p for n, p in _reproduce_parsers(build_parser()).items()}
    assert "--no-arm" in leaves["mehta2016"]._option_string_actions  # option hooks are per experiment
    assert "--no-arm" not in leaves["toy2025"]._option_string_actions


def test_ctrl_c_in_a_real_process(tmp_path):
    """SIGINT to a running ``harvest-servo reproduce``: exit 130, one line, earlier results whole, no staging."""
    out = tmp_path / "m"
    before = _previous_results(out)
    proc = subprocess.Popen([sys.executable, "-m", "harvest_servo.cli", "reproduce", "mehta2016", "--quick",
                             "--no-arm", "--out", str(out), "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not _left_over(tmp_path, "m") and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)  # wait until the run has started writing into its staging directory
    assert proc.poll() is None, "the run ended before it could be interrupted"
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines() == ["harvest-servo: interrupted"]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not _left_over(tmp_path, "m")
