"""Reproduction (quick mode) and the CLI paths of the Wang et al. experiments."""

import json

import pytest

from harvest_servo.cli import main
from harvest_servo.experiments.registry import get_experiment
from harvest_servo.report.writers import writer_for


def reproduce(out, quick, seed):
    """The quick reproduction written by the registry's writer; returns the saved metrics."""
    exp = get_experiment("wang")
    result = exp.run(exp.config(quick=quick, seed=seed))
    writer_for("wang")(result, out)
    return json.loads((out / "metrics.json").read_text())


def test_cli_analyze_json(capsys):
    assert main(["analyze", "dual-camera-gain", "--f-eth", "390", "--f-eih", "500",
                 "--z-eth", "0.56", "0.68", "--z-eih", "0.16", "0.18", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d) == {"stable", "optimal", "cases"}
    assert d["optimal"] == pytest.approx([0.1835, 0.2507], abs=5e-4)
    assert d["stable"][0] == 0.0 and d["stable"][1] == pytest.approx(0.367, abs=1e-3)


def test_cli_analyze_bad_input_exit_code(capsys):
    """Exit code 2 and one line naming the flag."""
    code = main(["analyze", "dual-camera-gain", "--f-eth", "-3", "--f-eih", "500", "--json"])
    assert code == 2
    err = capsys.readouterr().err
    assert "f_eth_px" in err or "--f-eth" in err


@pytest.fixture(scope="module")
def quick_metrics(tmp_path_factory):
    out = tmp_path_factory.mktemp("wang")
    return out, reproduce(out, quick=True, seed=0)


def test_reproduce_quick_writes_outputs(quick_metrics):
    out, m = quick_metrics
    assert (out / "metrics.json").exists() and (out / "report.md").exists()
    assert all((out / f).exists() for f in m["figures"]) and len(m["figures"]) >= 4
    saved = json.loads((out / "metrics.json").read_text())
    assert saved["campaign"]["n_events"] == m["campaign"]["n_events"]
    report = (out / "report.md").read_text()
    assert "68.4" in report and "0.1835" in report and "matched" in report


def test_reproduce_quick_content(quick_metrics):
    _, m = quick_metrics
    gs = {r["gain"]: r for r in m["gain_study"]}
    assert gs[0.2]["converged"] and gs[0.1]["converged"]
    assert gs[0.1]["iterations"] > gs[0.2]["iterations"]
    assert gs[0.2]["damping"] == "critical" and gs[0.1]["damping"] == "over"
    assert gs[0.5]["damping"] in ("under", "unstable")
    ev = m["events"]
    on, off = ev["iterations_with_compensation"], ev["iterations_without_compensation"]
    assert len(on) == 7 and on[0] == off[0]
    assert sum(on[1:5]) < sum(off[1:5])
    cp = m["campaign"]
    assert 0.0 < cp["success_rate"] < 1.0
    assert set(cp["failures"]) >= {"pedicel_occlusion", "gripper_motion", "gripping_foreign_objects", "hardware"}
    n_fail = sum(cp["failures"].values())
    assert n_fail == round(cp["n_events"] * (1 - cp["success_rate"]))
    assert cp["mean_iterations_first_event"] >= 1.0


def test_cli_reproduce(tmp_path, capsys):
    out = tmp_path / "wang"
    assert main(["reproduce", "wang", "--out", str(out), "--quick", "--seed", "1", "--no-progress"]) == 0
    assert (out / "metrics.json").exists()
    assert "success" in capsys.readouterr().out
