"""The command line: reproduce (mehta2016 quick), demo, analyze, --version, help texts and progress bars."""

import argparse
import json

import pytest

from harvest_servo import __version__
from harvest_servo.cli import build_parser, main
from harvest_servo.cli.inputs import leaf_parsers, show_progress


def _strict_json(text):
    def bad(c):
        raise AssertionError(f"non-standard JSON constant {c}")
    return json.loads(text, parse_constant=bad)




def test_reproduce_mehta_quick(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["reproduce", "mehta2016", "--out", str(out), "--quick", "--no-progress"]) == 0
    stdout = capsys.readouterr().out
    assert "claims matched" in stdout and "report.md" in stdout
    m = _strict_json((out / "metrics.json").read_text())
    assert m["paper"] == "mehta2016"
    keys = {"controller", "d_c_mm", "gamma_set", "camera_hz", "steady_rms_px", "steady_peak_px",
            "final_depth_error_mm", "t_fov_s", "t_depth_s", "reached"}
    assert m["runs"] and all(keys <= set(r) for r in m["runs"])
    assert {r["gamma_set"] for r in m["runs"]} == {"paper", "bounding"}
    assert {r["controller"] for r in m["runs"]} == {"robust", "nonrobust"}
    for k in ("e_omega_inf_rad", "e_v1_inf_px", "e_v2_inf_mm", "cycle_time_bound_s"):
        assert m["bounds"][k] is not None
    assert [s["figure"] for s in m["robustness"]] == ["B13", "B14", "B15"]
    assert m["claims"] and all(set(c) == {"claim", "paper", "ours", "verdict", "reason", "condition"}
                               for c in m["claims"])
    assert {c["verdict"] for c in m["claims"]} <= {"matched", "deviates", "not applicable"}
    report = (out / "report.md").read_text()
    assert "| claim | condition | paper | ours | verdict | reason |" in report
    assert "**matched**" in report or "**deviates**" in report
    assert "fig_arm_vs_free.png" in m["figures"]
    for f in m["figures"]:
        assert (out / f).stat().st_size > 1000
        assert f"![{f}]({f})" in report
    assert not [p for p in tmp_path.iterdir() if p.name != "m"]  # no staging directory left


def test_demo_prints_the_d_c_its_help_promises(tmp_path, capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--help"])
    top_help = capsys.readouterr().out
    assert "d_c = 139 mm (the seed's 140 mm case)" in top_help
    out = tmp_path / "d"
    assert main(["demo", "--out", str(out), "--no-progress"]) == 0
    stdout = capsys.readouterr().out
    assert "d_c = 139 mm" in stdout.splitlines()[0]
    m = _strict_json((out / "metrics.json").read_text())
    assert round(m["d_c_mm"]) == 139 and len(m["runs"]) == 3
    assert all((out / f).stat().st_size > 1000 for f in m["figures"])
    assert "d_c = 139 mm" in (out / "report.md").read_text()


def test_analyze_citrus_gains_json(capsys):
    assert main(["analyze", "citrus-gains", "--cycle-time", "3", "--json"]) == 0
    d = _strict_json(capsys.readouterr().out)
    assert d["cycle_time_bound_s"] <= 3.0 + 1e-6 and d["k_omega"] > 0 and d["balls_valid"] is True


def test_analyze_citrus_gains_says_when_infeasible(capsys):
    assert main(["analyze", "citrus-gains", "--cycle-time", "1e-9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--cycle-time" in err[0] and "infeasible" in err[0]
    assert main(["analyze", "citrus-gains", "--cycle-time", "3", "--e-omega0", "0.05"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--e-omega0" in err[0] and "inside the rotation ball" in err[0]


def test_analyze_dual_camera_gain_json(capsys):
    assert main(["analyze", "dual-camera-gain", "--json"]) == 0
    d = _strict_json(capsys.readouterr().out)
    assert d["optimal"] == pytest.approx([0.1835, 0.2507], abs=5e-4)


def test_bad_input_gives_exit_code_2(capsys):
    assert main(["analyze", "citrus-gains", "--cycle-time", "-1"]) == 2
    err = capsys.readouterr().err
    assert "--cycle-time" in err and "(0, 3600] s" in err and "Traceback" not in err


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"harvest-servo {__version__}"


def test_every_option_has_help_and_shows_its_default(capsys):
    for prefix, p in leaf_parsers(build_parser()):
        text = p.format_help()
        for a in p._actions:
            if not a.option_strings or isinstance(a, (argparse._HelpAction, argparse._VersionAction)):
                continue
            assert a.help, f"{' '.join(prefix)} {a.option_strings[0]} has no help"
            if not a.required:
                assert "default" in (p._get_formatter()._get_help_string(a) % {"default": a.default}), \
                    f"{' '.join(prefix)} {a.option_strings[0]} does not show its default"
        assert "%(" not in text


def test_long_commands_have_no_progress_and_bars_only_on_a_terminal(monkeypatch):
    for prefix, p in leaf_parsers(build_parser()):
        if prefix[0] in ("demo", "reproduce"):
            assert "--no-progress" in p._option_string_actions, prefix
    ns = argparse.Namespace(no_progress=False)
    monkeypatch.setattr("sys.stderr.isatty", lambda: False)
    assert not show_progress(ns)
    monkeypatch.setattr("sys.stderr.isatty", lambda: True)
    assert show_progress(ns)
    assert not show_progress(argparse.Namespace(no_progress=True))


def test_servo_is_mounted_when_it_imports():
    pytest.importorskip("harvest_servo.cli_servo")
    assert ("servo", "visp-4pts") in {prefix for prefix, _ in leaf_parsers(build_parser())}
