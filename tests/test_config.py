"""Run configuration (issue 7, "Configuration"): presets, YAML round trip, overrides, validation messages."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from harvest_servo.cameras.pinhole import MEHTA_CIH, MEHTA_FIXED
from harvest_servo.config import PRESETS, ConfigKeyError, RunConfig, from_yaml, load_config, preset, to_yaml
from harvest_servo.config.load import parse_override
from harvest_servo.config.presets import (
    to_camera,
    to_camera_rig,
    to_citrus_scene,
    to_citrus_timing,
    to_fruit,
    to_limits,
    to_pose,
    to_robust_gains,
    to_sway,
    to_switching,
    to_visp_kwargs,
)
from harvest_servo.control.gains import MEHTA_SIMULATION, RobustGains
from harvest_servo.errors import ConfigurationError
from harvest_servo.experiments.mehta2016.config import SEED_CAM_T, SEED_ESTIMATE, SEED_FRUIT, SEED_R, Mehta2016Config
from harvest_servo.experiments.wang.reproduction import WangSetup
from harvest_servo.scenarios.citrus import CitrusTiming
from harvest_servo.scenarios.visp_4pts import run_visp_4pts, start_pose, visp_homogeneous_matrix
from harvest_servo.worlds.tomato_rig import CameraRig


def _library_objects(cfg: RunConfig) -> dict[str, object]:
    out: dict[str, object] = {"gains": to_robust_gains(cfg), "switching": to_switching(cfg), "limits": to_limits(cfg),
                              "fruit": to_fruit(cfg)}
    for name in cfg.cameras:
        out[f"camera.{name}"] = to_camera(cfg, name)
        pose = to_pose(cfg, name)
        out[f"pose.{name}"] = (pose.R.tolist(), pose.t.tolist())
    return out


# --- round trip ------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(PRESETS))
def test_preset_round_trips_through_yaml_text(name: str) -> None:
    cfg = preset(name)
    text = to_yaml(cfg)
    again = from_yaml(text)
    assert again == cfg
    assert to_yaml(again) == text
    assert _library_objects(again) == _library_objects(cfg)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_preset_round_trips_through_a_file(name: str, tmp_path: Path) -> None:
    path = tmp_path / f"{name}.yaml"
    path.write_text(to_yaml(preset(name)), encoding="utf-8")
    assert load_config(path) == preset(name)
    assert load_config(str(path)) == preset(name)


def test_default_config_is_valid_and_round_trips() -> None:
    cfg = RunConfig()
    assert from_yaml(to_yaml(cfg)) == cfg
    assert load_config({}) == cfg


def test_config_is_frozen() -> None:
    cfg = preset("mehta2016")
    with pytest.raises(Exception, match="frozen"):
        cfg.seed = 3  # type: ignore[misc]


# --- presets equal the library's constants ---------------------------------------------------------------------------
def test_mehta2016_preset_is_the_reproduction() -> None:
    cfg = preset("mehta2016")
    m = Mehta2016Config()
    assert to_robust_gains(cfg) == MEHTA_SIMULATION == m.gains
    assert to_camera(cfg, "hand") == MEHTA_CIH == m.cam
    assert to_camera(cfg, "fixed") == MEHTA_FIXED == m.cam_fixed
    assert to_switching(cfg) == m.switching
    assert to_switching(cfg).z_d == 0.15
    assert to_limits(cfg) == m.limits
    assert to_fruit(cfg) == m.fruit
    pose = to_pose(cfg, "hand")
    assert np.array_equal(pose.R, SEED_R) and np.array_equal(pose.t, SEED_CAM_T)
    assert to_citrus_timing(cfg) == CitrusTiming.at_camera_rate(1000.0, m.duration_s, m.dt)
    assert 1.0 / cfg.physics_rate_hz == m.dt
    sway = to_sway(cfg)
    assert sway.r == 0.4 and sway.amplitude == np.deg2rad(10.0) and sway.omega == 7.0
    scene = to_citrus_scene(cfg)
    assert np.array_equal(scene.fruit_b0, SEED_FRUIT[None]) and np.array_equal(scene.estimate_b0, SEED_ESTIMATE[None])
    assert scene.z_prox == m.z_d and scene.pixel_noise_px == m.pixel_noise_px
    assert cfg.duration_s == m.duration_s and cfg.seed == m.seed


def test_wang_preset_is_the_reproduction() -> None:
    cfg = preset("wang")
    rig, ref = to_camera_rig(cfg), CameraRig()
    assert rig.eth == ref.eth and rig.eih == ref.eih
    assert np.array_equal(rig.eth_pose_nominal.R, ref.eth_pose_nominal.R)
    assert np.array_equal(rig.eth_pose_nominal.t, ref.eth_pose_nominal.t)
    assert rig.eih_rotation_rad == ref.eih_rotation_rad and rig.eih_setback_m == ref.eih_setback_m
    setup = WangSetup()
    assert cfg.controller.ibvs.dual_camera_gain == setup.gain
    assert cfg.controller.ibvs.dual_camera_max_iterations == setup.max_iterations


def test_visp_preset_reproduces_the_documented_191_iterations() -> None:
    cfg = preset("visp-4pts")
    kw = to_visp_kwargs(cfg)
    assert kw["dt"] == 0.04 and kw["lambda_"] == 0.5 and kw["threshold"] == 1e-4
    s = cfg.world.visp
    pose = visp_homogeneous_matrix(*(np.array(s.start_translation_mm) / 1000.0),
                                   *np.deg2rad(s.start_thetau_deg))
    assert np.array_equal(pose.matrix(), start_pose().matrix())
    assert cfg.safety.w_max_rad_s == math.pi / 2
    assert run_visp_4pts(**kw).iterations == 191  # type: ignore[arg-type]


def test_adaptive_gain_override_reaches_visp() -> None:
    cfg = load_config("visp-4pts", ["controller.ibvs.adaptive=[4, 0.4, 30]"])
    kw = to_visp_kwargs(cfg)
    assert "lambda_" not in kw and kw["adaptive"] == (4.0, 0.4, 30.0)


# --- overrides -------------------------------------------------------------------------------------------------------
def test_override_changes_the_library_gains() -> None:
    cfg = load_config("mehta2016", ["controller.gains.k_omega=2", "controller.gains.gamma_d_mm_s=20"])
    g = to_robust_gains(cfg)
    assert g.k_w == 2.0 and g.gamma_d == 20.0 * 1e-3
    assert preset("mehta2016").controller.gains.k_omega == 0.5  # the preset itself is untouched


def test_override_mapping_and_camera_keys() -> None:
    cfg = load_config("mehta2016", {"cameras.hand.rate_hz": 30, "cameras.hand.distortion.k1": -0.1})
    assert cfg.cameras["hand"].rate_hz == 30.0
    assert to_camera(cfg, "hand").distortion == (-0.1, 0.0, 0.0, 0.0, 0.0)
    assert to_citrus_timing(cfg).camera_period == 1.0 / 30.0


def test_override_adds_a_new_camera_with_defaults() -> None:
    cfg = load_config("mehta2016", ["cameras.side.rate_hz=60"])
    assert cfg.cameras["side"].rate_hz == 60.0 and cfg.cameras["side"].intrinsics.width == 320


def test_nonrobust_controller_zeroes_the_robust_terms() -> None:
    g = to_robust_gains(load_config("mehta2016", ["controller.kind=nonrobust_citrus"]))
    assert g == MEHTA_SIMULATION.non_robust()


@pytest.mark.parametrize(("text", "key", "value"), [
    ("a.b=2", "a.b", 2),
    ("a=0.5", "a", 0.5),
    ("a=1e-3", "a", 1e-3),
    ("a=1E3", "a", 1e3),
    ("a=true", "a", True),
    ("a=seed_bias", "a", "seed_bias"),
    ("a=[1, 2, 3]", "a", [1, 2, 3]),
    (" a.b = 7 ", "a.b", 7),
])
def test_parse_override_types_values_as_yaml(text: str, key: str, value: object) -> None:
    k, v = parse_override(text)
    assert k == key and v == value and type(v) is type(value)


@pytest.mark.parametrize("text", ["k_omega", "=2", "a..b=1", ".a=1"])
def test_malformed_override_is_a_config_error(text: str) -> None:
    with pytest.raises(ConfigKeyError, match=r"key\.path=value"):
        parse_override(text)


def test_override_through_a_value_is_rejected() -> None:
    with pytest.raises(ConfigKeyError, match=r"controller\.gains\.k_omega is a value, not a section"):
        load_config("mehta2016", ["controller.gains.k_omega.x=1"])


# --- validation errors name the key path -----------------------------------------------------------------------------
BAD = [
    ("controller.gains.k_omega=-1", "controller.gains.k_omega", "must be > 0 and <= 10000, got -1"),
    ("controller.gains.k_omega=0", "controller.gains.k_omega", "must be > 0"),
    ("controller.gains.alpha=0.5", "controller.gains.alpha", "must be >= 1 and <= 100, got 0.5"),
    ("controller.gains.k_z1_fraction=1", "controller.gains.k_z1_fraction", "must be > 0 and < 1"),
    ("controller.gains.gamma_d_mm_s=-3", "controller.gains.gamma_d_mm_s", ">= 0"),
    ("cameras.hand.intrinsics.fx=nan", "cameras.hand.intrinsics.fx", "must be a finite number > 0"),
    ("cameras.hand.intrinsics.width=0", "cameras.hand.intrinsics.width", "must be >= 1 and <= 100000, got 0"),
    ("cameras.hand.intrinsics.width=3.5", "cameras.hand.intrinsics.width", "must be an integer"),
    ("cameras.hand.intrinsics.cx=400", "cameras.hand.intrinsics", "principal point"),
    ("cameras.hand.rate_hz=-30", "cameras.hand.rate_hz", "must be > 0"),
    ("cameras.hand.latency_ms=inf", "cameras.hand.latency_ms", "finite"),
    ("cameras.hand.pixel_noise_px=1e308", "cameras.hand.pixel_noise_px", "<= 1000, got 1e+308"),
    ("cameras.hand.distortion.k1=1e5", "cameras.hand.distortion.k1", ">= -1000 and <= 1000"),
    ("cameras.hand.extrinsics.rotation=[[1,0,0],[0,1,0],[0,1,0]]", "cameras.hand.extrinsics.rotation", "orthonormal"),
    ("cameras.hand.extrinsics.rotation=[[1,0,0],[0,1,0],[0,0,-1]]", "cameras.hand.extrinsics.rotation", "det"),
    ("cameras.hand.extrinsics.translation_mm=[0,0,1e9]", "cameras.hand.extrinsics.translation_mm.2", "<= 100000"),
    ("cameras.hand.extrinsics.frame=tool", "cameras.hand.extrinsics.frame", "must be one of"),
    ("world.kind=mars", "world.kind", "'citrus_kinematic'"),
    ("world.fruit.d_oy_mm=100", "world.fruit", "must not exceed d_ox_mm"),
    ("world.fruit.d_ox_mm=-76", "world.fruit.d_ox_mm", "must be > 0"),
    ("world.motion.amplitude_deg=120", "world.motion.amplitude_deg", "<= 90"),
    ("world.motion.r_mm=-inf", "world.motion.r_mm", "finite"),
    ("world.fruit_position_mm=[1, 2]", "world.fruit_position_mm", "exactly 3 entries"),
    ("world.fruit_position_mm=[1, 2, 3, 4]", "world.fruit_position_mm", "exactly 3 entries, got [1, 2, 3, 4]"),
    ("world.fruit=3", "world.fruit", "must be a section"),
    ("estimator.depth_range_m=[2, 1]", "estimator.depth_range_m", "min < max"),
    ("estimator.depth_range_m=[0, 1]", "estimator.depth_range_m.0", "must be > 0"),
    ("estimator.fixed_camera_source=magic", "estimator.fixed_camera_source", "'seed_bias'"),
    ("controller.kind=pid", "controller.kind", "'robust_citrus'"),
    ("controller.switching.z_d_mm=0", "controller.switching.z_d_mm", "must be > 0"),
    ("controller.switching.halt_on_proximity=maybe", "controller.switching.halt_on_proximity", "true or false"),
    ("controller.ibvs.adaptive=[4, 0.4, -30]", "controller.ibvs.adaptive.2", "must be > 0"),
    ("safety.v_max_m_s=1e308", "safety.v_max_m_s", "must be > 0 and <= 100, got 1e+308"),
    ("safety.w_max_rad_s=nan", "safety.w_max_rad_s", "finite"),
    ("safety.timeout_s=0", "safety.timeout_s", "must be > 0"),
    ("robot.kind=ur5", "robot.kind", "'scara'"),
    ("perception.kind=onnx", "perception.kind", "'ideal'"),
    ("faults=[{kind: dropout}]", "faults[0].kind", "must be one of ['actuator_deadband'"),
    ("faults=[{kind: detection_dropout, probability: 1.5}]", "faults[0].probability", "<= 1"),
    ("seed=-1", "seed", "must be >= 0 and <= 9223372036854775807, got -1"),
    ("seed=true", "seed", "must be an integer"),
    ("duration_s=inf", "duration_s", "finite"),
    ("duration_s=1e308", "duration_s", "<= 86400"),
    ("physics_rate_hz=0", "physics_rate_hz", "must be > 0"),
    ("world.fruit.eccentricity=1.5", "world.fruit.eccentricity", "must be >= 0 and < 1, got 1.5"),
    ("cameras.hand.rate_hz=700", "cameras.hand.rate_hz", "integer multiple of the physics step"),
    ("controller.rate_hz=7000", "controller.rate_hz", "integer multiple of the physics step"),
    ("controller.switching.z_d_mm=15", "controller.switching.z_d_mm", "must lie in estimator.depth_range_m"),
    ("estimator.depth_range_m=[0.5, 10]", "controller.switching.z_d_mm", "must lie in estimator.depth_range_m"),
]


@pytest.mark.parametrize(("override", "key", "fragment"), BAD)
def test_every_validation_error_names_its_key_path(override: str, key: str, fragment: str) -> None:
    with pytest.raises(ConfigKeyError) as info:
        load_config("mehta2016", [override])
    err = info.value
    assert isinstance(err, ConfigurationError) and isinstance(err, ValueError)
    assert err.key == key
    assert str(err).startswith(f"{key}: ")
    assert fragment in str(err)


def test_the_issue_example_message() -> None:
    with pytest.raises(ConfigKeyError) as info:
        load_config("mehta2016", ["controller.gains.k_omega=-1"])
    assert str(info.value) == "controller.gains.k_omega: must be > 0 and <= 10000, got -1"


def test_all_problems_are_reported_at_once() -> None:
    with pytest.raises(ConfigKeyError) as info:
        load_config("mehta2016", ["controller.gains.k_omega=-1", "safety.v_max_m_s=nan", "seed=-2"])
    assert set(info.value.keys) == {"controller.gains.k_omega", "safety.v_max_m_s", "seed"}
    assert len(str(info.value).splitlines()) == 3


# --- unknown keys ----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("override", "message"), [
    ("controller.gains.k_omgea=2", "controller.gains.k_omgea: unknown key; did you mean k_omega?"),
    ("controler.kind=pbvs", "controler: unknown key; did you mean controller?"),
    ("cameras.hand.intrinsic.fx=400", "cameras.hand.intrinsic: unknown key; did you mean intrinsics?"),
    ("safety.vmax_m_s=1", "safety.vmax_m_s: unknown key; did you mean v_max_m_s?"),
    ("world.motion.omega=3", "world.motion.omega: unknown key; did you mean omega_rad_s?"),
    ("estimator.depth_range=[1, 2]", "estimator.depth_range: unknown key; did you mean depth_range_m?"),
])
def test_unknown_key_names_the_closest_valid_one(override: str, message: str) -> None:
    with pytest.raises(ConfigKeyError) as info:
        load_config("mehta2016", [override])
    assert str(info.value) == message


def test_unknown_key_without_a_close_name_lists_the_valid_ones() -> None:
    valid = r"collision_decelerate_m, .*\btimeout_s, .*, w_max_rad_s$"
    with pytest.raises(ConfigKeyError, match=r"safety\.zzzz: unknown key; valid keys: " + valid):
        load_config({"safety": {"zzzz": 1}})


def test_unknown_key_in_a_yaml_file(tmp_path: Path) -> None:
    path = tmp_path / "run.yaml"
    path.write_text("controller:\n  gains:\n    k_omgea: 2\n", encoding="utf-8")
    with pytest.raises(ConfigKeyError, match="did you mean k_omega"):
        load_config(path)


# --- sources ---------------------------------------------------------------------------------------------------------
def test_bad_sources_are_config_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigKeyError, match="neither a preset"):
        load_config("no-such-preset-or-file")
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [1, 2\n", encoding="utf-8")
    with pytest.raises(ConfigKeyError, match="not valid YAML"):
        load_config(bad)
    bad.write_text("- 1\n- 2\n", encoding="utf-8")
    with pytest.raises(ConfigKeyError, match="must be a mapping"):
        load_config(bad)
    with pytest.raises(ConfigKeyError, match="unknown preset"):
        preset("mehta")


def test_missing_camera_names_its_key() -> None:
    with pytest.raises(ConfigKeyError) as info:
        to_camera(preset("visp-4pts"), "hand")
    assert info.value.key == "cameras.hand"


def test_library_gains_from_seed_units_match_the_converter() -> None:
    cfg = load_config("mehta2016", ["controller.gains.w_mm_per_s_px2=1.5", "controller.gains.eps_z_mm2_s=20"])
    g = to_robust_gains(cfg)
    ref = RobustGains.from_seed_units(k_w=0.5, gamma_w=2.0, eps_w=0.1, k_p=2.0, k_z=4.0, eps_p=5.0, eps_z_mm2=20.0,
                                      gamma_p_px=25.0, gamma_d_mm=10.0, alpha=1.1, w_mm=1.5)
    assert g == ref
