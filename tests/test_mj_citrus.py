"""The citrus controller on the MuJoCo grove: a short closed loop reaches a swinging fruit with the 7-DOF arm, seen
through rendered cameras; determinism; the outputs of ``harvest-servo simulate``."""

import json
from dataclasses import replace

import imageio.v2 as imageio
import numpy as np
import pytest

from harvest_servo.cli import main
from harvest_servo.errors import ConfigurationError
from harvest_servo.runs.simulate_citrus import CitrusSimulation, simulate_citrus
from harvest_servo.worlds.mj.grove import GroveParams
from harvest_servo.worlds.mj.render import gl_backend

pytestmark = pytest.mark.skipif(gl_backend() is None, reason="no OpenGL backend (EGL or OSMesa) can be created here")

GROVE = GroveParams(n_fruit=3, n_leaves=40, seed=0)


@pytest.fixture(scope="module")
def run():
    return simulate_citrus(CitrusSimulation(grove=GROVE, targets=(1,), duration_s=3.0, video=False))


def test_a_short_closed_loop_reaches_a_swinging_fruit(run):
    f = run.fruits[0]
    assert f.reached and 0.3 < f.cycle_s < 3.0
    assert f.extra["final_depth_m"] == pytest.approx(0.15, abs=0.02)  # the IR switch at z_d = 150 mm
    assert f.extra["fruit_swing_mm"] > 5.0  # the fruit really swung on its stem (started 10 deg out)
    assert 0.5 < f.stem_natural_frequency_hz < 3.0
    assert run.sim_time_s < 3.0  # the episode ended at the IR switch
    assert run.real_time_factor is not None and run.real_time_factor > 0


def test_same_seed_same_run(run):
    again = simulate_citrus(CitrusSimulation(grove=GROVE, targets=(1,), duration_s=3.0, video=False))
    assert again.fruits[0].cycle_s == run.fruits[0].cycle_s
    assert again.fruits[0].final_error_px == run.fruits[0].final_error_px


def test_an_approach_from_pixels_reaches_the_fruit():
    r = simulate_citrus(CitrusSimulation(grove=replace(GROVE, n_leaves=20), targets=(1,), duration_s=3.0,
                                         video=False, perception="color"))
    f = r.fruits[0]
    assert f.reached and 0.3 < f.cycle_s < 3.0
    assert f.extra["final_depth_m"] == pytest.approx(0.15, abs=0.02)  # this fruit, not a neighbour, at the switch
    assert f.final_error_px is not None and f.final_error_px < 40.0
    assert r.settings["perception"] == "color"
    with pytest.raises(ConfigurationError, match="perception"):
        CitrusSimulation(perception="depth")


def test_simulate_cli_writes_metrics_video_keyframes_and_the_image_log(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "--world", "citrus", "--out", str(out), "--fruits", "2", "--leaves", "20",
                 "--duration", "0.4", "--perception", "color", "--no-progress"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["world"] == "citrus grove" and m["controller"] == "robust_citrus" and len(m["fruits"]) == 2
    assert {"reached", "cycle_s", "final_error_px", "contacts", "stem_natural_frequency_hz"} <= set(m["fruits"][0])
    assert m["real_time_factor"] > 0 and m["settings"]["perception"] == "color"
    r = imageio.get_reader(out / "cameras.mp4")
    n = r.count_frames()
    assert n >= 20  # 2 episodes of 0.4 s at 30 Hz
    assert tuple(r.get_meta_data()["size"]) == (640, 240)  # two 320x240 cameras side by side
    assert float(np.asarray(r.get_data(n // 2)).std()) > 10  # an image, not a blank frame
    assert list(out.glob("keyframe_cih_*.png")) and list(out.glob("keyframe_fixed_*.png"))
    from harvest_servo.logs.summary import summarize_mcap

    counts = summarize_mcap(out / "run.mcap").counts
    assert counts["/camera_cih/image"] >= 20 and counts["/camera_fixed/image"] >= 20
    assert counts["/tf"] > 0 and counts["/control/errors"] > 0


def test_simulate_cli_refuses_a_controller_of_another_world(tmp_path, capsys):
    assert main(["simulate", "--world", "citrus", "--controller", "dual_camera_ibvs",
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "--controller" in err and err.count("\n") == 1
    assert main(["simulate", "--config", str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "x")]) == 2
    assert "--config" in capsys.readouterr().err
    assert main(["simulate", "--world", "greenhouse", "--perception", "segmentation",
                 "--out", str(tmp_path / "x")]) == 2
    assert "--perception" in capsys.readouterr().err


def test_the_seeds_prescribed_sway_runs_in_the_grove_too():
    r = simulate_citrus(CitrusSimulation(grove=replace(GROVE, prescribed_motion=True), targets=(1,), duration_s=3.0,
                                         video=False))
    f = r.fruits[0]
    assert f.reached
    assert f.extra["fruit_swing_mm"] > 5.0  # (53)-(54): 10 deg on the stem


def test_simulate_mission_writes_the_mission_metrics(tmp_path, capsys):
    out = tmp_path / "mission"
    assert main(["simulate", "--world", "citrus", "--mission", "--perception", "segmentation", "--out", str(out),
                 "--fruits", "2", "--leaves", "20", "--no-video", "--no-progress"]) == 0
    m = json.loads((out / "metrics.json").read_text())["mission"]
    assert m["present"] == 2 and m["attempted"] >= 1 and m["harvested"] >= 1
    assert set(m) >= {"detected", "success_rate", "cycle_s_mean", "cycle_s_p95", "failures"}
    assert "Harvest mission" in (out / "report.md").read_text()
    assert main(["simulate", "--world", "greenhouse", "--mission", "--perception", "segmentation",
                 "--out", str(tmp_path / "g")]) == 2
    assert "--perception" in capsys.readouterr().err
