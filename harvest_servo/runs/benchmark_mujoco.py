"""The benchmark's MuJoCo grove trials (``harvest-servo benchmark --mujoco``): one controller's approach of the Panda
to a seeded target fruit of the MuJoCo grove, under the grove's wind gusts, seen through the rendered segmentation.

A trial (:class:`MjBenchTrial`, built by :func:`mujoco_trial` from the benchmark's configuration of the controller
on the ``mehta2016-panda`` preset) runs one episode of :mod:`harvest_servo.runs.simulate_citrus` (its estimator,
safety stage, cameras at 30 Hz, physics at 600 Hz, the IR switch ending the episode) with the controller that
``controller.kind`` names, built as :mod:`harvest_servo.runs.citrus` builds it (:func:`mujoco_law`; the robust and
non-robust laws are the approach's own rotate-then-translate). The grove is the default one (layout seed 0) with the
scenario's :class:`~harvest_servo.worlds.mj.grove.GroveParams` overrides; the trial's ``seed`` draws the wind gusts
(``wind_seed``), the stems' initial swing directions and the target fruit (:func:`target_for`).

Metrics (the kinematic trial's keys and the grove's): ``success`` -- the IR switch fired on the intended fruit (at
the halting tick the hand camera's optical axis passes through the target, lateral offset below its semi-axis
``a``, and its centre is within :data:`ON_TARGET_DEPTH_M` of ``z_d``); ``t_reach_s`` that tick's time (``None``
without success); ``steady_rms_px`` the RMS of the true image error of the target over the last
:data:`STEADY_WINDOW_S` of the episode (``None`` if the target was behind the camera then); ``jerk_m_s3`` the RMS
second difference of the commanded velocity / ``T^2`` over the same window; ``ir_fired`` (on any object);
``detached`` whether the target was pulled off its stem during the approach and ``n_detached`` how many fruit were
(the grove's :class:`~harvest_servo.worlds.mj.grove.DetachmentMonitor`, 25 N held 10 ms; the gusts' forces, about
1 N, are far below it, so a detachment is the approach's: damage); ``branch_contacts``, ``leaf_contacts``,
``fruit_contacts``: physics steps (600 Hz) with the robot touching a branch / stem, a leaf, a fruit.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from harvest_servo.config.schema import RunConfig
from harvest_servo.errors import ConfigurationError

#: The window of the steady metrics (s): the last second of the episode.
STEADY_WINDOW_S = 1.0
#: How far (m) the target's centre may be from ``z_d`` at the IR switch for the switch to count as on the target.
ON_TARGET_DEPTH_M = 0.04
CAMERA_HZ = 30.0
PERCEPTION = "segmentation"
#: The controller kinds the grove runs; the robust and non-robust laws are the approach's own.
MUJOCO_KINDS = ("robust_citrus", "nonrobust_citrus", "predictive_robust", "fruit_ibvs", "fruit_pbvs",
                "dual_camera_citrus")


@dataclass(frozen=True)
class MjBenchTrial:
    """One MuJoCo trial: the controller's ``config``, the ``scenario``'s name, its ``grove`` overrides (GroveParams
    field -> value), the episode's ``duration_s`` (s), the trial's ``seed``, the detector and the camera rate
    (Hz)."""

    config: RunConfig
    scenario: str
    grove: tuple[tuple[str, Any], ...]
    duration_s: float
    seed: int
    perception: str = PERCEPTION
    camera_hz: float = CAMERA_HZ


def mujoco_trial(cfg: RunConfig, scenario: Any, seed: int) -> MjBenchTrial:
    """The trial of ``cfg`` (the controller's configuration) on the MuJoCo ``scenario`` (a
    :class:`~harvest_servo.benchmark.scenarios.BenchScenario`) with ``seed``."""
    if cfg.controller.kind not in MUJOCO_KINDS:
        raise ConfigurationError(f"controller.kind = {cfg.controller.kind!r} does not run in the MuJoCo grove; "
                                 f"choose from {list(MUJOCO_KINDS)}")
    return MjBenchTrial(cfg, scenario.name, tuple(scenario.grove), float(scenario.duration_s), int(seed))


def target_for(seed: int, n_fruit: int) -> int:
    """The seeded target fruit of trial ``seed`` among ``n_fruit``."""
    return int(np.random.default_rng([int(seed), 0x7A1]).integers(n_fruit))


def approach_limits(cfg: RunConfig) -> Any:
    """The twist bounds of the approach's safety stage (the configuration's, at most 0.5 m/s and 1 rad/s)."""
    from harvest_servo.safety.limits import TwistLimits

    lim = cfg.safety
    return TwistLimits(v_max=min(lim.v_max_m_s, 0.5), w_max=min(lim.w_max_rad_s, 1.0), timeout_s=lim.timeout_s)


def mujoco_law(setup: Any, cfg: RunConfig) -> Any:
    """The controller ``cfg.controller.kind`` names for the grove's approach (``setup``: the
    :class:`~harvest_servo.worlds.mj.citrus_world.MjCitrusSetup`), halting at the IR switch; ``None`` for the
    robust and non-robust laws (the approach's own rotate-then-translate with the configuration's gains)."""
    from harvest_servo.config.presets import to_switching
    from harvest_servo.runs.citrus import citrus_controller

    kind = cfg.controller.kind
    if kind in ("robust_citrus", "nonrobust_citrus"):
        return None
    if kind not in MUJOCO_KINDS:
        raise ConfigurationError(f"controller.kind = {kind!r} does not run in the MuJoCo grove; choose from "
                                 f"{list(MUJOCO_KINDS)}")
    switching = replace(to_switching(cfg), halt_on_proximity=True)
    # the ETH role of the dual-camera IBVS is the grove's fixed camera
    return citrus_controller(cfg, setup.hand_camera, switching, 1, approach_limits(cfg),
                             eth_camera=setup.fixed_camera)


def _factory(cfg: RunConfig) -> Any:
    return None if cfg.controller.kind in ("robust_citrus", "nonrobust_citrus") else mujoco_law


def run_mujoco_trial(trial: MjBenchTrial) -> dict[str, Any]:
    """One MuJoCo trial's metrics (module docstring); deterministic in ``trial``."""
    from harvest_servo.robots.panda import panda
    from harvest_servo.runs.field_case import steady_jerk
    from harvest_servo.runs.simulate_citrus import START_CAMERA, CitrusSimulation, approach_cameras, run_episode
    from harvest_servo.stages.records import Status
    from harvest_servo.worlds.arm_world import place_arm_for_camera
    from harvest_servo.worlds.mj.arm import PANDA_CAM_IN_FLANGE
    from harvest_servo.worlds.mj.citrus_world import MjCitrusSetup, MjCitrusWorld
    from harvest_servo.worlds.mj.grove import GroveParams

    cfg = trial.config
    names = {f.name for f in dataclasses.fields(GroveParams)}
    for k, _ in trial.grove:
        if k not in names or k == "wind_seed":
            raise ConfigurationError(f"grove override {k!r} is not a GroveParams field one may set here")
    grove = GroveParams(**{**dict(trial.grove), "wind_seed": trial.seed})
    target = target_for(trial.seed, grove.n_fruit)
    sim = CitrusSimulation(grove=grove, targets=(target,), duration_s=trial.duration_s, camera_hz=trial.camera_hz,
                           config=cfg, video=False, wind=True, seed=trial.seed, perception=trial.perception,
                           controller=_factory(cfg))
    z_d = cfg.controller.switching.z_d_mm / 1000.0
    setup = MjCitrusSetup(grove=sim.grove, hand_camera=sim.hand_camera, fixed_camera=sim.fixed_camera,
                          physics_dt=1.0 / sim.physics_hz, z_prox=z_d)
    q0 = place_arm_for_camera(panda(), PANDA_CAM_IN_FLANGE, START_CAMERA)
    world = MjCitrusWorld(setup, target, q0, wind=sim.wind)
    cams = approach_cameras(sim, setup)
    try:
        _, rec, _, world = run_episode(sim, setup, world, cams, target, q0, cfg)
    finally:
        for c in cams:
            c.close()
    rows = rec.rows
    t = np.array([r["t"] for r in rows], float)
    halt = next((r for r in rows if r["status"] is Status.HALTED), None)
    a = float(world.grove.fruit[target].semi_axes_m[0])
    success = False
    if halt is not None:
        x = halt["x"]
        success = bool(np.hypot(x[0], x[1]) < a and abs(x[2] - z_d) <= ON_TARGET_DEPTH_M)
    pp = setup.hand_camera.principal_point
    window = t >= t[-1] - STEADY_WINDOW_S - 1e-9
    err = np.array([np.linalg.norm(r["p_true"] - pp) for r in rows])[window]
    rms = float(np.sqrt(np.mean(err ** 2))) if np.all(np.isfinite(err)) else None
    v = np.array([r["v"] for r in rows], float)
    jerk = steady_jerk(t, v, STEADY_WINDOW_S)
    contacts = rows[-1]["contacts"]
    detached = np.asarray(world.truth().detached, bool)

    def touching(kind: str) -> int:
        return int(sum(n for k, n in contacts.items() if k.endswith("-" + kind)))

    return {"success": success, "t_reach_s": float(halt["t"]) if success and halt is not None else None,
            "steady_rms_px": rms, "jerk_m_s3": jerk if np.isfinite(jerk) else None,
            "max_speed_m_s": float(np.max(np.linalg.norm(v, axis=1))), "t_fov_s": None,
            "ir_fired": halt is not None, "target": target, "detached": bool(detached[target]),
            "n_detached": int(detached.sum()), "branch_contacts": touching("branch"),
            "leaf_contacts": touching("leaf"), "fruit_contacts": touching("fruit"), "duration_s": float(t[-1])}


__all__ = ["MUJOCO_KINDS", "ON_TARGET_DEPTH_M", "STEADY_WINDOW_S", "MjBenchTrial", "approach_limits", "mujoco_law",
           "mujoco_trial", "run_mujoco_trial", "target_for"]
