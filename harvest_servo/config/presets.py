"""The shipped presets (YAML text, what ``harvest-servo config show PRESET`` will print) and the conversions from a
validated :class:`~harvest_servo.config.schema.RunConfig` into the library's own frozen SI types.

Presets, with exactly the reproductions' parameters (tests check each conversion against the library's constants):

* ``mehta2016``: Mehta, MacKunis, Burks 2016, Sect. 7: the hand camera (58) (320x240 px), the fixed camera, gains
  (55)-(57) in the seed's units (== ``MEHTA_SIMULATION``), ``z_d`` = 150 mm, the seed's start pose and fruit and
  estimate positions (52), sway (53)-(54) with ``r`` = 400 mm, 1 kHz camera and controller, physics step 1/3000 s,
  8 s, 1 px noise, and the reproduction's switching and (never binding) limits (:class:`Mehta2016Config`).
* ``mehta2016-panda``: the robust controller on the Panda-like arm in the arm comparison's scene (fruit 0.6 m out,
  start 45 deg off it; the seed's scene is out of the arm's reach) with that comparison's gains ((55)-(57) with
  the gammas bounding the 0.4 m stem's sway), physics step 1 ms, 6 s.
* ``wang``: Wang et al.'s tomato robot: the rig's ETH and EIH cameras and their mounting (:class:`CameraRig`), the
  dual-camera IBVS gain 0.2 and 10 iterations per event (:class:`WangSetup`).
* ``visp-4pts``: ViSP's tutorial-ibvs-4pts (:mod:`harvest_servo.scenarios.visp_4pts`): lambda 0.5, current
  interaction, 40 ms sampling, stop at ``||e||^2 < 1e-4``, vpSimulatorCamera's 1 m/s and 90 deg/s limits.

Conversions: millimetres become metres by ``x / 1000`` (exact for the seeds' values), degrees radians by
``numpy.deg2rad``, rates periods by ``1 / rate``; the gains go through :meth:`RobustGains.from_seed_units`.
"""

from __future__ import annotations

import math

import numpy as np

from harvest_servo.analysis.depth_from_size import FruitGeometry
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.config.load import ConfigKeyError, load_config
from harvest_servo.config.schema import CameraSection, PoseSection, RunConfig
from harvest_servo.control.gains import RobustGains
from harvest_servo.control.predictive_robust import PredictiveRobustGains
from harvest_servo.control.rotate_then_translate import SwitchingConfig
from harvest_servo.estimation.sway_predictor import SwayModel
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import project_to_so3
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.scenarios.citrus import CitrusTiming
from harvest_servo.worlds.citrus_world import CitrusScene
from harvest_servo.worlds.fruit_motion import PendulumSway
from harvest_servo.worlds.tomato_rig import CameraRig

MEHTA2016 = """\
# Mehta, MacKunis, Burks 2016, Sect. 7: the robust citrus controller on a free-flying hand camera.
name: mehta2016
world:
  kind: citrus_kinematic
  fruit: {d_ox_mm: 76.0, d_oy_mm: 72.0}            # Valencia-like citrus (our choice; the seed gives none)
  motion: {r_mm: 400.0, amplitude_deg: 10.0, omega_rad_s: 7.0, phase_rad: 0.0}   # (53)-(54)
  fruit_position_mm: [500.0, 400.0, 2500.0]        # (52)
  estimate_position_mm: [510.0, 392.0, 2650.0]     # (52), the fixed camera's estimate
  xi: 1.0
  scene_seed: 0
robot:
  kind: free_flyer
cameras:
  hand:                                            # camera in hand (58)
    intrinsics: {fx: 382.23, fy: 383.80, cx: 162.11, cy: 114.83, width: 320, height: 240}
    extrinsics:                                    # (52): the start pose in the base frame
      frame: base
      rotation: [[0.4698, -0.1955, 0.8608], [0.1710, 0.9769, 0.1285], [-0.8660, 0.0868, 0.4924]]
      translation_mm: [20.0, 60.0, 650.0]
    rate_hz: 1000.0
    latency_ms: 0.0
    pixel_noise_px: 1.0
  fixed:                                           # fixed camera (58); its pose is unused with seed_bias
    intrinsics: {fx: 436.06, fy: 437.19, cx: 155.85, cy: 119.57, width: 320, height: 240}
    rate_hz: 1000.0
    pixel_noise_px: 1.0
perception: {kind: ideal}
estimator:
  fixed_camera_source: seed_bias
  depth_range_m: [0.02, 10.0]
controller:
  kind: robust_citrus
  rate_hz: 1000.0
  gains:                                           # (55)-(57), in the seed's units
    k_omega: 0.5
    gamma_omega: 2.0
    eps_omega: 0.1
    k_p: 2.0
    k_z: 4.0
    eps_p: 5.0
    eps_z_mm2_s: 10.0
    gamma_p_px_s: 25.0
    gamma_d_mm_s: 10.0
    alpha: 1.1
    w_mm_per_s_px2: 0.5
    k_z1_fraction: 0.5
  switching:
    z_d_mm: 150.0                                  # (7)
    rotation_tolerance_rad: 0.1
    fov_margin_px: 10.0
    lost_timeout_s: 0.5
    halt_on_proximity: false                       # keep servoing after the IR switch (steady state measurable)
safety:                                            # the seed has no limit; these never bind (peak 16 m/s)
  v_max_m_s: 50.0
  w_max_rad_s: 50.0
  timeout_s: 1.0
faults: []
seed: 0
duration_s: 8.0
physics_rate_hz: 3000.0                            # physics step 1/3000 s
"""

WANG = """\
# Wang et al.: dual-camera (eye-to-hand + eye-in-hand) IBVS on the SCARA tomato robot.
name: wang
world:
  kind: tomato_kinematic
  scene_seed: 0
robot:
  kind: scara
cameras:
  eth:                                             # depth camera on the lift (RealSense-D455-like)
    intrinsics: {fx: 390.0, fy: 390.0, cx: 320.0, cy: 240.0, width: 640, height: 480}
    extrinsics:
      frame: base
      rotation: [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]   # looking along +y_B, v down
      translation_mm: [-200.0, -280.0, 700.0]
    rate_hz: 30.0
  eih:                                             # webcam on the gripper, image rotated by -90 deg about z
    intrinsics: {fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0, width: 640, height: 480}
    extrinsics:
      frame: end_effector
      rotation: [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
      translation_mm: [0.0, 0.0, -100.0]           # 100 mm behind the gripper reference point
    rate_hz: 30.0
controller:
  kind: dual_camera_ibvs
  ibvs:
    dual_camera_gain: 0.2
    dual_camera_max_iterations: 10
faults: []
seed: 0
"""

VISP_4PTS = """\
# ViSP tutorial-ibvs-4pts: classic IBVS on four points with a free-flying simulated camera.
name: visp-4pts
world:
  kind: visp_free_camera
  visp:
    square_side_mm: 200.0
    start_translation_mm: [150.0, -100.0, 1000.0]
    start_thetau_deg: [10.0, -10.0, 50.0]
    desired_translation_mm: [0.0, 0.0, 750.0]
robot:
  kind: free_flyer
cameras:
  camera:
    rate_hz: 25.0                                  # vpSimulatorCamera::setSamplingTime(0.040)
controller:
  kind: classic_ibvs
  rate_hz: 25.0
  ibvs:
    lambda_: 0.5
    interaction: current
    continuous: false
    mu: 4.0
    threshold: 0.0001
    max_iterations: 1000
safety:                                            # vpSimulatorCamera's limits: 1 m/s, 90 deg/s
  v_max_m_s: 1.0
  w_max_rad_s: 1.5707963267948966
faults: []
seed: 0
duration_s: 40.0
physics_rate_hz: 25.0
"""

MEHTA2016_PANDA = """\
# The citrus controller on a 7-DOF Panda-like arm: the arm comparison's scene of the Mehta 2016 reproduction
# (the seed's Sect. 7 scene is beyond a Panda's reach): fruit 0.6 m out on a 0.4 m stem, start 45 deg off it.
name: mehta2016-panda
world:
  kind: citrus_kinematic
  fruit: {d_ox_mm: 76.0, d_oy_mm: 72.0}
  motion: {r_mm: 400.0, amplitude_deg: 10.0, omega_rad_s: 7.0, phase_rad: 0.0}
  fruit_position_mm: [600.0, 150.0, 500.0]
  estimate_position_mm: [602.2, 148.24, 533.03]    # the seed's (10, -8, 150) mm bias scaled by distance
  xi: 1.0
robot:
  kind: panda
  start_camera:                                    # the camera pose the arm is placed at (IK)
    rotation: [[0.0, -0.117, 0.9931], [1.0, 0.0, 0.0], [0.0, 0.9931, 0.117]]
    translation_mm: [300.0, -150.0, 450.0]
cameras:
  hand:
    intrinsics: {fx: 382.23, fy: 383.80, cx: 162.11, cy: 114.83, width: 320, height: 240}
    extrinsics: {frame: end_effector, translation_mm: [0.0, 0.0, 50.0]}   # 50 mm in front of the flange
    rate_hz: 1000.0
    pixel_noise_px: 1.0
controller:
  kind: robust_citrus
  rate_hz: 1000.0
  gains:                                           # (55)-(57), the gammas bounding this sway (the comparison's)
    gamma_omega: 1.8863549119746064
    gamma_p_px_s: 1550.9882637935452
    gamma_d_mm_s: 537.5613712704688
  switching: {z_d_mm: 150.0, halt_on_proximity: false}
safety: {v_max_m_s: 50.0, w_max_rad_s: 50.0, timeout_s: 1.0}
faults: []
seed: 0
duration_s: 6.0
physics_rate_hz: 1000.0
"""

#: Preset name -> YAML text.
PRESETS: dict[str, str] = {"mehta2016": MEHTA2016, "mehta2016-panda": MEHTA2016_PANDA, "wang": WANG,
                           "visp-4pts": VISP_4PTS}


def preset(name: str) -> RunConfig:
    """The validated preset ``name`` (one of :data:`PRESETS`)."""
    if name not in PRESETS:
        raise ConfigKeyError([("", f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")])
    return load_config(name)


# --- conversions to the library's types (SI) -------------------------------------------------------------------------
def _mm(x: float) -> float:
    return x / 1000.0


def camera_section(cfg: RunConfig, name: str) -> CameraSection:
    """The camera ``name`` of ``cfg``; a missing one raises :class:`ConfigKeyError` naming ``cameras.<name>``."""
    if name not in cfg.cameras:
        raise ConfigKeyError([(f"cameras.{name}", f"this run needs a camera named {name!r}; "
                                                  f"the config has {sorted(cfg.cameras)}")])
    return cfg.cameras[name]


def to_robust_gains(cfg: RunConfig) -> RobustGains:
    """``controller.gains`` (seed units) -> :class:`RobustGains` (SI) via :meth:`RobustGains.from_seed_units`; the
    ``nonrobust_citrus`` controller gets :meth:`RobustGains.non_robust`."""
    g = cfg.controller.gains
    gains = RobustGains.from_seed_units(
        k_w=g.k_omega, gamma_w=g.gamma_omega, eps_w=g.eps_omega, k_p=g.k_p, k_z=g.k_z, eps_p=g.eps_p,
        eps_z_mm2=g.eps_z_mm2_s, gamma_p_px=g.gamma_p_px_s, gamma_d_mm=g.gamma_d_mm_s, alpha=g.alpha,
        w_mm=g.w_mm_per_s_px2, k_z1_fraction=g.k_z1_fraction)
    return gains.non_robust() if cfg.controller.kind == "nonrobust_citrus" else gains


def to_predictive_gains(cfg: RunConfig) -> PredictiveRobustGains:
    """``controller.predictive`` (SI; ``actuation_delay_ms`` and ``fixed_sigma_mm`` converted) with ``alpha`` and
    ``w`` (mm -> m) of ``controller.gains`` and the hand camera's pixel noise -> :class:`PredictiveRobustGains`."""
    p, g = cfg.controller.predictive, cfg.controller.gains
    noise = cfg.cameras["hand"].pixel_noise_px if "hand" in cfg.cameras else 1.0
    return PredictiveRobustGains(
        k_w=p.k_w, gamma_w=p.gamma_w, k_lateral=p.k_lateral, k_depth=p.k_depth, gamma_lateral=p.gamma_lateral_m_s,
        gamma_depth=p.gamma_depth_m_s, robust_fraction=p.robust_fraction, max_loop_gain=p.max_loop_gain,
        alpha=g.alpha, w=_mm(g.w_mm_per_s_px2), v_approach_max=p.v_approach_max_m_s,
        actuation_delay_s=_mm(p.actuation_delay_ms), offset_gain=p.offset_gain, hand_sigma_px=max(noise, 0.1),
        fixed_sigma_m=_mm(p.fixed_sigma_mm), handover_s=p.handover_s, coast_s=p.coast_s)


def to_sway_model(cfg: RunConfig) -> SwayModel:
    """``controller.predictive``'s prior frequency and band -> :class:`SwayModel` (the other fields its defaults)."""
    p = cfg.controller.predictive
    return SwayModel(omega0_rad_s=p.omega0_rad_s, omega_bounds_rad_s=tuple(p.omega_bounds_rad_s))


def to_camera(cfg: RunConfig, name: str) -> PinholeCamera:
    """``cameras.<name>`` intrinsics and distortion -> :class:`PinholeCamera` (px)."""
    c = camera_section(cfg, name)
    i, d = c.intrinsics, c.distortion
    return PinholeCamera(i.fx, i.fy, i.cx, i.cy, i.width, i.height, (d.k1, d.k2, d.p1, d.p2, d.k3))


def pose_of(section: PoseSection) -> SE3:
    """A pose section (rotation rows, translation mm) -> :class:`SE3` (m), the rotation projected onto SO(3)."""
    return SE3(project_to_so3(np.array(section.rotation, float)), np.array(section.translation_mm, float) / 1000.0)


def to_pose(cfg: RunConfig, name: str) -> SE3:
    """``cameras.<name>.extrinsics`` -> :class:`SE3` (m), the rotation projected onto SO(3)."""
    return pose_of(camera_section(cfg, name).extrinsics)


def to_switching(cfg: RunConfig) -> SwitchingConfig:
    """``controller.switching`` -> :class:`SwitchingConfig` (``z_d`` in m)."""
    s = cfg.controller.switching
    return SwitchingConfig(z_d=_mm(s.z_d_mm), rotation_tolerance=s.rotation_tolerance_rad,
                           fov_margin_px=s.fov_margin_px, lost_timeout_s=s.lost_timeout_s,
                           halt_on_proximity=s.halt_on_proximity)


def to_limits(cfg: RunConfig) -> TwistLimits:
    """``safety`` -> :class:`TwistLimits`."""
    s = cfg.safety
    return TwistLimits(v_max=s.v_max_m_s, w_max=s.w_max_rad_s, v_decel=s.v_decel_m_s2, w_decel=s.w_decel_rad_s2,
                       timeout_s=s.timeout_s)


def to_fruit(cfg: RunConfig) -> FruitGeometry:
    """``world.fruit`` (mm) -> :class:`FruitGeometry` (m)."""
    f = cfg.world.fruit
    return FruitGeometry(_mm(f.d_ox_mm), _mm(f.d_oy_mm), f.eccentricity)


def to_sway(cfg: RunConfig) -> PendulumSway:
    """``world.motion`` -> :class:`PendulumSway` (stem m, amplitude rad, omega rad/s, phase rad)."""
    m = cfg.world.motion
    return PendulumSway(_mm(m.r_mm), float(np.deg2rad(m.amplitude_deg)), m.omega_rad_s, m.phase_rad)


def to_citrus_timing(cfg: RunConfig, camera: str = "hand") -> CitrusTiming:
    """Physics step, controller and camera periods, the camera's latency and the duration (s)."""
    c = camera_section(cfg, camera)
    return CitrusTiming(dt=1.0 / cfg.physics_rate_hz, controller_period=1.0 / cfg.controller.rate_hz,
                        camera_period=1.0 / c.rate_hz, latency_s=c.latency_ms / 1000.0, duration_s=cfg.duration_s)


def to_citrus_scene(cfg: RunConfig, camera: str = "hand") -> CitrusScene:
    """One trial's :class:`CitrusScene`: fruit and estimate (m), sway, geometry, ``xi``, the IR switch at ``z_d``
    (as the reproduction) and the hand camera's pixel noise."""
    w = cfg.world
    return CitrusScene(np.array([w.fruit_position_mm], float) / 1000.0,
                       np.array([w.estimate_position_mm], float) / 1000.0, to_sway(cfg), to_fruit(cfg), w.xi,
                       _mm(cfg.controller.switching.z_d_mm), camera_section(cfg, camera).pixel_noise_px)


def to_camera_rig(cfg: RunConfig) -> CameraRig:
    """The Wang rig from ``cameras.eth`` (base frame) and ``cameras.eih`` (end-effector frame: its rotation must be
    about the optical axis z, its translation a setback along -z)."""
    eih = camera_section(cfg, "eih").extrinsics
    R, t = eih.rotation, eih.translation_mm
    if abs(R[2][2] - 1.0) > 1e-9 or abs(t[0]) + abs(t[1]) > 0 or t[2] > 0:
        raise ConfigKeyError([("cameras.eih.extrinsics", "must be a rotation about z and a setback along -z "
                                                         "(translation_mm = [0, 0, -setback])")])
    if eih.frame != "end_effector":
        raise ConfigKeyError([("cameras.eih.extrinsics.frame", f"must be 'end_effector', got {eih.frame!r}")])
    return CameraRig(eth=to_camera(cfg, "eth"), eih=to_camera(cfg, "eih"), eth_pose_nominal=to_pose(cfg, "eth"),
                     eih_rotation_rad=math.atan2(R[1][0], R[0][0]), eih_setback_m=-_mm(t[2]))


def to_visp_kwargs(cfg: RunConfig) -> dict[str, object]:
    """Keyword arguments of :func:`~harvest_servo.scenarios.visp_4pts.run_visp_4pts` (sampling time
    ``1 / controller.rate_hz``); ``lambda_`` is dropped when an adaptive gain is given."""
    b = cfg.controller.ibvs
    kw: dict[str, object] = {"interaction": b.interaction, "max_iterations": b.max_iterations,
                             "continuous": b.continuous, "mu": b.mu, "threshold": b.threshold,
                             "dt": 1.0 / cfg.controller.rate_hz}
    if b.adaptive is not None:
        kw["adaptive"] = tuple(b.adaptive)
    else:
        kw["lambda_"] = b.lambda_
    return kw


__all__ = [
    "MEHTA2016",
    "MEHTA2016_PANDA",
    "PRESETS",
    "VISP_4PTS",
    "WANG",
    "camera_section",
    "pose_of",
    "preset",
    "to_camera",
    "to_camera_rig",
    "to_citrus_scene",
    "to_citrus_timing",
    "to_fruit",
    "to_limits",
    "to_pose",
    "to_predictive_gains",
    "to_robust_gains",
    "to_sway",
    "to_sway_model",
    "to_switching",
    "to_visp_kwargs",
]
