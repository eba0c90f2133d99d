"""One configured run of the Wang et al. tomato harvester: one harvest event of the SCARA robot on a random plant.

Built from a validated :class:`~harvest_servo.config.schema.RunConfig`: the camera rig from ``cameras.eth`` and
``cameras.eih`` (:func:`~harvest_servo.config.presets.to_camera_rig`), Wang's gain and iteration cap from
``controller.ibvs`` (``dual_camera_gain``, ``dual_camera_max_iterations``), the default SCARA geometry, dislocation
sources and time model of the reproduction. The plant scene is drawn from ``default_rng([world.scene_seed, seed])``
(scenes without a reachable ripe target are redrawn, at most :data:`MAX_SCENES` times, and counted); the
detectors' noise from ``default_rng(seed)``.

Times are simulated (:func:`~harvest_servo.worlds.tomato_log.entry_times`, the accounting of (11)): the runner's
own clock here counts controller ticks, not seconds. The log holds, at each controller tick (one arm move or
capture), ``/tf`` (base -> gripper, base -> camera_eih; base -> camera_eth static), ``/scene/fruit`` (ripe red,
unripe green, harvested fruit hidden), the calibrations, ``/control/errors`` (the EIH error e(k) of (1), px, at the
time of the k-th observation) and ``/control/status`` (the event phase).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from harvest_servo.config.load import ConfigKeyError, fault_problems
from harvest_servo.config.presets import to_camera, to_camera_rig
from harvest_servo.config.schema import RunConfig, fault_models
from harvest_servo.control.dual_camera_ibvs import DualCameraIbvsConfig
from harvest_servo.control.tomato_event import EventConfig, EventPhase, EventStatus
from harvest_servo.experiments.wang.event import event_result
from harvest_servo.faults.base import Stages
from harvest_servo.faults.camera import CalibrationOffset
from harvest_servo.faults.compose import apply_faults
from harvest_servo.geometry.se3 import SE3
from harvest_servo.logs.runlog import FruitSeries, RunLog, ScalarSeries, StatusSeries, TransformSeries, camera_frame
from harvest_servo.runs.result import RunResult, finite_or_none
from harvest_servo.scenarios.tomato import TomatoPlacement
from harvest_servo.stages.recorder import Recorder, with_tap
from harvest_servo.stages.records import Command, JointCommand, RobotState
from harvest_servo.worlds.tomato_log import CameraRole, Capture, HarvestStage, entry_times
from harvest_servo.worlds.tomato_scene import sample_scene
from harvest_servo.worlds.tomato_world import TomatoWorld

MAX_SCENES = 50
RIPE = (0.85, 0.1, 0.05, 1.0)
UNRIPE = (0.3, 0.7, 0.2, 1.0)


class TomatoLogRecorder:
    """At each controller tick: the number of world-log entries so far, the true gripper and EIH poses, the fruit
    centres and the event phase."""

    def __init__(self, phase_of: Any) -> None:
        self.phase_of = phase_of
        self.n_entries: list[int] = []
        self.gripper: list[tuple[np.ndarray, np.ndarray]] = []
        self.eih: list[tuple[np.ndarray, np.ndarray]] = []
        self.fruit: list[np.ndarray] = []
        self.phase: list[EventPhase] = []
        self.meta: tuple[list[int], np.ndarray, np.ndarray] = ([], np.zeros((0, 3)), np.zeros((0, 4)))

    def record(self, t: float, world: TomatoWorld, robot: RobotState, estimate: Any, command: Command,
               joint_command: JointCommand) -> None:
        tr = world.truth()
        if not self.n_entries:
            toms = tr.scene.tomatoes
            self.meta = ([t_.id for t_ in toms], np.array([[2 * t_.radius] * 3 for t_ in toms]).reshape(-1, 3),
                         np.array([RIPE if t_.ripe else UNRIPE for t_ in toms]).reshape(-1, 4))
        self.n_entries.append(len(tr.log))
        self.gripper.append((np.array(tr.gripper.R), np.array(tr.gripper.position)))
        self.eih.append((np.array(tr.eih_pose.R), np.array(tr.eih_pose.t)))
        self.fruit.append(np.array([t_.centre for t_ in tr.scene.tomatoes]))
        self.phase.append(self.phase_of())

    def result(self) -> None:
        return None


def apply_tomato_faults(placement: TomatoPlacement, cfg: RunConfig) -> None:
    """Wrap ``placement``'s cameras and detectors with ``cfg.faults`` (:mod:`harvest_servo.faults`, seeded by
    ``cfg.seed``); a calibration offset moves the placement's true ETH pose (the Wang dislocation), which the world
    of every event is built with. A fault that cannot act in this world raises :class:`ConfigKeyError` naming
    ``faults[i].kind`` (or ``faults[i].camera``)."""
    if not cfg.faults:
        return
    problems = fault_problems(cfg)
    if problems:
        raise ConfigKeyError(problems)
    faults = list(fault_models(cfg, {}))
    for i, f in enumerate(faults):
        if isinstance(f, CalibrationOffset):
            placement.eth_pose_true = f.true_pose(placement.eth_pose_true)
            faults[i] = None
    stages = apply_faults(Stages(None, None, tuple(placement.cameras), placement.perception, None), faults,
                          cfg.seed)
    placement.cameras = list(stages.cameras)
    placement.perception = dict(stages.perception)


def run_tomato_config(cfg: RunConfig, *, log: bool = True, progress: bool = False,
                      tap: Recorder | None = None) -> RunResult:
    """One harvest event of ``cfg`` (world ``tomato_kinematic``); ``tap`` sees every tick of it (of the sampled
    scenes without a target too)."""
    del progress  # one event takes milliseconds
    rig = to_camera_rig(cfg)
    b = cfg.controller.ibvs
    placement = TomatoPlacement(rig=rig, ibvs=DualCameraIbvsConfig(gain=b.dual_camera_gain,
                                                                   eih_rotation_rad=rig.eih_rotation_rad),
                                event=EventConfig(max_iterations=b.dual_camera_max_iterations))
    apply_tomato_faults(placement, cfg)
    scene_rng = np.random.default_rng([cfg.world.scene_seed, cfg.seed])
    rng = np.random.default_rng(cfg.seed)
    skipped = 0
    while True:
        scene = sample_scene(scene_rng)
        rec = TomatoLogRecorder(lambda: placement.controller.phase) if log else None
        run = placement.run(scene, rng, recorder=with_tap(rec, tap))
        if run.outcome.status is not EventStatus.NO_TARGET or skipped + 1 >= MAX_SCENES:
            break
        skipped += 1
    r = event_result(run)
    final = float(np.linalg.norm(r.errors_px[-1])) if r.errors_px else None
    m: dict[str, Any] = {
        "world": cfg.world.kind, "robot": cfg.robot.kind, "controller": cfg.controller.kind, "seed": cfg.seed,
        "status": r.status.value, "cause": r.cause.value, "success": r.success, "converged": r.converged,
        "iterations": r.iterations, "final_error_px": finite_or_none(final),
        "time_sim_s": round(r.time_sim_s, 6), "t0_sim_s": round(r.t0_sim_s, 6), "time_eq11_s": r.time_eq11_s,
        "leaves_hit": r.leaves_hit, "swallowed_moves": r.swallowed_moves, "scenes_skipped": skipped,
    }
    if cfg.faults:
        m["faults"] = ",".join(f.kind for f in cfg.faults)
    runlog = figures = None
    if rec is not None:
        runlog = tomato_log(cfg, run, rec, placement)
        errors = [np.asarray(e, float) for e in r.errors_px]
        figures = {"errors.png": lambda path: _errors_figure(path, errors)}
    lines = (f"Event: {r.status.value} ({r.cause.value}) after {r.iterations} iterations, simulated time "
             f"{r.time_sim_s:.2f} s; {skipped} scene(s) without a reachable ripe target were redrawn.",)
    return RunResult(cfg, m, runlog, figures or {}, lines)


def tomato_log(cfg: RunConfig, run: Any, rec: TomatoLogRecorder, placement: TomatoPlacement) -> RunLog:
    """The run log of one event (see the module docstring)."""
    log = run.log
    times = entry_times(log, placement.time_model)
    t = np.array([times[n - 1] if n > 0 else 0.0 for n in rec.n_entries])
    t = np.maximum.accumulate(t)
    Rg = np.array([g[0] for g in rec.gripper])
    tg = np.array([g[1] for g in rec.gripper])
    Re = np.array([g[0] for g in rec.eih])
    te = np.array([g[1] for g in rec.eih])
    eth = placement.eth_pose_true
    tf = [TransformSeries("base", "gripper", t, SE3(Rg, tg)),
          TransformSeries("base", camera_frame("eih"), t, SE3(Re, te)),
          TransformSeries("base", camera_frame("eth"), t[:1], SE3(eth.R[None], eth.t[None]), static=True)]
    ids, diameters, colors = rec.meta
    n_fruit = len(ids)
    centres = np.array([f if f.shape[0] == n_fruit else np.full((n_fruit, 3), np.nan) for f in rec.fruit])
    fruit = FruitSeries("base", t, centres, diameters, ids, colors)
    # EIH error e(k) at the time of the k-th EIH observation of stage A
    eih_t = [times[i] for i, e in enumerate(log) if isinstance(e, Capture) and e.role is CameraRole.EIH
             and e.stage is HarvestStage.A]
    errs = list(run.outcome.errors_px)
    k = min(len(eih_t), len(errs))
    te_k = np.array(eih_t[:k], float)
    E = np.array(errs[:k], float).reshape(k, 2)
    scalars = [ScalarSeries("/control/errors", te_k, {"e_u": E[:, 0], "e_v": E[:, 1],
                                                      "e_norm": np.linalg.norm(E, axis=-1)},
                            {"e_u": "px", "e_v": "px", "e_norm": "px"},
                            "EIH image error e(k) of (1) at each observation of stage A")]
    statuses = [StatusSeries("/control/status", t, {"phase": (EventPhase, rec.phase)}, "event phase")]
    cams = {"eth": to_camera(cfg, "eth"), "eih": to_camera(cfg, "eih")}
    return RunLog(cfg.name, tf, cams, scalars, statuses, fruit, (),
                  {"world": cfg.world.kind, "controller": cfg.controller.kind, "robot": cfg.robot.kind,
                   "seed": str(cfg.seed)})


def _errors_figure(path: Path, errors: list[np.ndarray]) -> None:
    from harvest_servo.report.plotting import plt, save

    fig, ax = plt.subplots(figsize=(6, 3.5))
    if errors:
        E = np.array(errors)
        k = np.arange(len(E))
        ax.plot(k, E[:, 0], "o-", label="e_u")
        ax.plot(k, E[:, 1], "s-", label="e_v")
        ax.plot(k, np.linalg.norm(E, axis=-1), "k.-", label="|e|")
        ax.legend(fontsize=7)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("iteration k")
    ax.set_ylabel("EIH error (px)")
    ax.set_title("dual-camera IBVS: EIH image error per iteration")
    save(fig, path)


__all__ = ["TomatoLogRecorder", "apply_tomato_faults", "run_tomato_config", "tomato_log"]
