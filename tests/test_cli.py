import json

from harvest_servo.cli import main


def test_reproduce_mehta_quick(tmp_path):
    out = tmp_path / "m"
    assert main(["reproduce", "mehta2016", "--out", str(out), "--quick", "--no-progress"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["paper"] == "mehta2016"
    keys = {"controller", "d_c_mm", "gamma_set", "camera_hz", "steady_rms_px", "steady_peak_px",
            "final_depth_error_mm", "t_fov_s", "t_depth_s", "reached"}
    assert m["runs"] and all(keys <= set(r) for r in m["runs"])
    assert {r["gamma_set"] for r in m["runs"]} == {"paper", "bounding"}
    assert {r["controller"] for r in m["runs"]} == {"robust", "nonrobust"}
    for k in ("e_omega_inf_rad", "e_v1_inf_px", "e_v2_inf_mm", "cycle_time_bound_s"):
        assert m["bounds"][k] is not None
    assert [s["figure"] for s in m["robustness"]] == ["B13", "B14", "B15"]
    report = (out / "report.md").read_text()
    assert "matched" in report or "deviating" in report
    for f in m["figures"]:
        assert (out / f).stat().st_size > 1000


def test_analyze_citrus_gains_json(capsys):
    assert main(["analyze", "citrus-gains", "--cycle-time", "3", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["cycle_time_bound_s"] <= 3.0 + 1e-6 and d["k_omega"] > 0


def test_bad_input_gives_exit_code_2(capsys):
    assert main(["analyze", "citrus-gains", "--cycle-time", "-1"]) == 2
    assert "t_max" in capsys.readouterr().err
