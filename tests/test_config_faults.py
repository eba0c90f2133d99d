"""``faults:`` in the configuration (issue 10): typed sections picked by ``kind``, in the config's units, converted
to the SI fault models; bad values name ``faults[i].field``; a fault that cannot act in the world names
``faults[i].kind``; configured runs with faults run to the end with finite commands, identically for one seed."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_servo.cli import main
from harvest_servo.config.load import ConfigKeyError, from_yaml, load_config, to_yaml
from harvest_servo.config.schema import FAULT_SECTIONS, RunConfig, fault_models
from harvest_servo.faults import (
    ActuatorDeadband,
    ActuatorSaturation,
    CalibrationOffset,
    CameraLatency,
    DepthError,
    DetectionDropout,
    DropoutBursts,
    EncoderNoise,
    FrozenFrames,
    FruitLeavesView,
    Gust,
    PixelOutliers,
    WrongTarget,
)
from harvest_servo.runs.citrus import CITRUS_CAMERA_STAGES, run_citrus_config
from harvest_servo.runs.execute import execute
from harvest_servo.runs.tomato import run_tomato_config

EVERY_CITRUS_FAULT = [
    {"kind": "detection_dropout", "probability": 0.2},
    {"kind": "dropout_bursts", "rate_hz": 2.0, "mean_length_frames": 30},
    {"kind": "pixel_outliers", "probability": 0.02, "magnitude_px": 80.0},
    {"kind": "wrong_target", "probability": 0.02, "offset_px": 50.0},
    {"kind": "depth_error", "bias_fraction": 0.1, "noise_fraction": 0.05},
    {"kind": "camera_latency", "latency_ms": 40.0, "jitter_ms": 20.0},
    {"kind": "frozen_frames", "probability": 0.01, "length_frames": 10, "restamp": True},
    {"kind": "calibration_offset", "rotation_deg": [1.0, -2.0, 0.5], "translation_mm": [10.0, 0.0, -20.0]},
    {"kind": "fruit_leaves_view", "start_s": 0.2, "duration_s": 0.1},
    {"kind": "actuator_deadband", "threshold": 0.005},
    {"kind": "actuator_saturation", "limit": 0.5},
    {"kind": "encoder_noise", "sigma_rad": 0.002, "sigma_mm": 1.0},
    {"kind": "gust", "time_s": 0.3, "impulse_mm_s": [800.0, 0.0, -300.0]},
]


def test_every_kind_has_a_section_and_the_presets_stay_fault_free():
    assert {f["kind"] for f in EVERY_CITRUS_FAULT} == set(FAULT_SECTIONS)
    for name in ("mehta2016", "wang", "visp-4pts"):
        assert load_config(name).faults == ()


def test_sections_convert_to_si_models_on_the_stage_cameras():
    cfg = load_config("mehta2016", {"faults": EVERY_CITRUS_FAULT})
    m = fault_models(cfg, CITRUS_CAMERA_STAGES)
    assert m[0] == DetectionDropout(0.2, camera="cih")
    assert m[1] == DropoutBursts(2.0, 30.0, camera="cih")
    assert m[2] == PixelOutliers(0.02, 80.0, camera="cih")
    assert m[3] == WrongTarget(0.02, 50.0, camera="cih")
    assert m[4] == DepthError(0.1, 0.05, camera="cih")
    assert m[5] == CameraLatency(0.04, 0.02, True, camera="cih")  # ms -> s
    assert m[6] == FrozenFrames(0.01, 10, True, camera="cih")
    off = m[7]
    assert isinstance(off, CalibrationOffset) and off.camera == "fixed"
    np.testing.assert_allclose(off.rotation_rad, np.deg2rad([1.0, -2.0, 0.5]))  # deg -> rad
    np.testing.assert_allclose(off.translation_m, [0.01, 0.0, -0.02])  # mm -> m
    assert m[8] == FruitLeavesView(0.2, 0.1, camera="cih")
    assert m[9] == ActuatorDeadband(0.005) and m[10] == ActuatorSaturation(0.5)
    assert m[11] == EncoderNoise(0.002, 0.001)
    g = m[12]
    assert isinstance(g, Gust) and g.impulse_m_s == (0.8, 0.0, -0.3)
    assert g.omega_rad_s == pytest.approx(np.sqrt(9.81 / 0.4))  # the 400 mm stem's pendulum frequency


def test_faults_round_trip_through_yaml():
    cfg = load_config("mehta2016", {"faults": EVERY_CITRUS_FAULT})
    assert from_yaml(to_yaml(cfg)) == cfg
    assert hash(cfg) == hash(from_yaml(to_yaml(cfg)))


@pytest.mark.parametrize("fault, key, needle", [
    ({"kind": "detection_dropout", "probability": 1.5}, "faults[0].probability", ">= 0 and <= 1, got 1.5"),
    ({"kind": "detection_dropout"}, "faults[0].probability", "missing"),
    ({"kind": "detection_dropout", "probabilty": 0.1, "probability": 0.1}, "faults[0].probabilty",
     "did you mean probability?"),
    ({"kind": "dropout"}, "faults[0].kind", "must be one of"),
    ({"probability": 0.1}, "faults[0].kind", "missing"),
    ({"kind": "camera_latency", "latency_ms": -1.0}, "faults[0].latency_ms", ">= 0 and <= 10000"),
    ({"kind": "calibration_offset", "rotation_deg": [0.0, 0.0, 500.0]}, "faults[0].rotation_deg[2]",
     ">= -180 and <= 180"),
    ({"kind": "calibration_offset", "rotation_deg": [0.0, 0.0]}, "faults[0].rotation_deg", "exactly 3 entries"),
    ({"kind": "frozen_frames", "probability": 0.1, "length_frames": 2.5}, "faults[0].length_frames",
     "an integer"),
    ({"kind": "gust", "time_s": 1.0, "impulse_mm_s": [1.0, 2.0, float("nan")]}, "faults[0].impulse_mm_s[2]",
     "finite"),
    ({"kind": "detection_dropout", "probability": 0.1, "camera": "eih"}, "faults[0].camera", "['hand', 'fixed']"),
    ({"kind": "detection_dropout", "probability": 0.1, "camera": "fixed"}, "faults[0].camera",
     "fixed_camera_source"),
    ({"kind": "calibration_offset", "camera": "hand"}, "faults[0].camera", "['fixed']"),
])
def test_bad_fault_sections_name_the_key_and_the_range(fault, key, needle):
    with pytest.raises(ConfigKeyError) as e:
        load_config("mehta2016", {"faults": [fault]})
    assert e.value.key == key and needle in str(e.value), str(e.value)


def test_a_fault_outside_its_worlds_names_its_kind_and_the_worlds():
    with pytest.raises(ConfigKeyError) as e:
        load_config("wang", {"faults": [{"kind": "gust", "time_s": 1.0, "impulse_mm_s": [1.0, 0.0, 0.0]}]})
    assert e.value.key == "faults[0].kind" and "citrus_kinematic" in str(e.value)
    with pytest.raises(ConfigKeyError) as e:
        load_config("visp-4pts", {"faults": [{"kind": "detection_dropout", "probability": 0.1}]})
    assert e.value.key == "faults[0].kind"
    # a RunConfig built without the loader's checks is refused by the run itself
    cfg = RunConfig.model_validate({**load_config("wang").model_dump(),
                                    "faults": [{"kind": "actuator_saturation", "limit": 1.0}]})
    with pytest.raises(ConfigKeyError, match=r"faults\[0\]\.kind"):
        run_tomato_config(cfg, log=False)


def test_too_many_faults_are_refused():
    with pytest.raises(ConfigKeyError, match="at most 64"):
        load_config("mehta2016", {"faults": [{"kind": "detection_dropout", "probability": 0.1}] * 65})


def test_config_check_exits_2_with_one_line_naming_the_key(tmp_path, capsys):
    f = tmp_path / "c.yaml"
    f.write_text(to_yaml(load_config("mehta2016")).replace(
        "faults: []", "faults:\n- {kind: detection_dropout, probability: 0.7, camera: hand}"))
    assert main(["config", "check", str(f)]) == 0
    capsys.readouterr()
    assert main(["config", "check", str(f), "--set", "faults=[{kind: detection_dropout, probability: 2}]"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "faults[0].probability" in err[0]


def _commands(result):
    cols = next(s for s in result.log.scalars if s.topic == "/control/command").columns
    return np.stack([cols[k] for k in ("v_x", "v_y", "v_z", "w_x", "w_y", "w_z")], -1)


def test_a_citrus_run_with_every_fault_runs_to_the_end_with_finite_bounded_commands():
    over = ["duration_s=0.6", "safety.v_max_m_s=0.5", "safety.w_max_rad_s=1.0"]
    cfg = load_config({**load_config("mehta2016", [*over, "seed=3"]).model_dump(), "faults": EVERY_CITRUS_FAULT})
    r = execute(cfg)
    assert r.metrics["duration_s"] == pytest.approx(0.6)
    assert r.metrics["faults"].split(",")[0] == "detection_dropout"
    u = _commands(r)
    assert np.all(np.isfinite(u))
    assert np.all(np.linalg.norm(u[:, :3], axis=-1) <= 0.5 + 1e-9)
    assert np.all(np.linalg.norm(u[:, 3:], axis=-1) <= 1.0 + 1e-9)
    again = execute(cfg)
    np.testing.assert_array_equal(_commands(again), u)
    assert again.metrics == r.metrics
    other = execute(load_config({**cfg.model_dump(), "seed": 4}))
    assert not np.array_equal(_commands(other), u)


def test_faults_change_the_citrus_run_and_an_empty_list_does_not():
    base = load_config("mehta2016", ["duration_s=0.3"])
    clean = run_citrus_config(base)
    assert run_citrus_config(load_config({**base.model_dump(), "faults": []})).metrics == clean.metrics
    dropped = run_citrus_config(load_config({**base.model_dump(), "faults": [
        {"kind": "fruit_leaves_view", "start_s": 0.0, "duration_s": 10.0}]}))
    seen = lambda res: [bool(d) for d in res.log.detections[0].detections]  # noqa: E731
    assert any(seen(clean)) and not any(seen(dropped))
    # the hand camera never sees the fruit: rotation on the fixed camera's estimate only, no translation
    assert np.all(_commands(dropped)[:, :3] == 0.0) and np.any(_commands(dropped)[:, 3:] != 0.0)


def test_a_tomato_run_with_its_faults_runs_and_the_offset_moves_the_true_eth_pose():
    faults = [{"kind": "detection_dropout", "probability": 0.2}, {"kind": "pixel_outliers", "probability": 0.2},
              {"kind": "wrong_target", "probability": 0.1}, {"kind": "depth_error", "bias_fraction": 0.05},
              {"kind": "frozen_frames", "probability": 0.2, "length_frames": 2},
              {"kind": "calibration_offset", "rotation_deg": [2.0, 0.0, 0.0], "translation_mm": [0.0, 20.0, 0.0]}]
    cfg = load_config("wang", {"faults": faults})
    r = run_tomato_config(cfg, log=True)
    assert r.metrics["faults"] == "detection_dropout,pixel_outliers,wrong_target,depth_error,frozen_frames," \
                                  "calibration_offset"
    assert r.metrics == run_tomato_config(cfg, log=True).metrics
    eth = lambda res: next(tf for tf in res.log.transforms if tf.child.endswith("eth")).pose  # noqa: E731
    clean = run_tomato_config(load_config("wang"), log=True)
    np.testing.assert_allclose(eth(r).t[0] - eth(clean).t[0], [0.0, 0.02, 0.0], atol=1e-12)
