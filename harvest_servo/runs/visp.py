"""One configured run of ViSP's tutorial-ibvs-4pts scene: classic IBVS (or PBVS) on a free-flying camera.

Built from ``world.visp`` (the square's side, the start pose ``cMo`` and the desired pose ``cdMo``; mm and deg in
the file), ``controller.ibvs`` (gain, interaction matrix, continuous sequencing, stop threshold, iteration cap) and
``safety`` (the simulator's translation and rotation limits), with the sampling time ``1 / controller.rate_hz``, on
:func:`~harvest_servo.scenarios.visp_4pts.run_visp_4pts` (ViSP's loop order). The camera ``cameras.camera`` only
turns the normalised features into pixels for the log's detections.

The log: ``/tf`` (base -> camera_camera per iteration, base -> object static), ``/control/errors`` (the feature
error ``e`` component by component and ``||e||^2``), ``/control/command`` (the applied camera twist),
``/control/status``, ``/camera_camera/detections`` (the four points) at ``t = k * dt``.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from harvest_servo.config.presets import camera_section, to_camera, to_visp_kwargs
from harvest_servo.config.schema import RunConfig
from harvest_servo.errors import InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.logs.runlog import DetectionSeries, RunLog, ScalarSeries, StatusSeries, TransformSeries, camera_frame
from harvest_servo.runs.result import RunResult, finite_or_none
from harvest_servo.scenarios.visp_4pts import Visp4ptsResult, run_visp_4pts, visp_homogeneous_matrix
from harvest_servo.stages.recorder import Recorder


class ServoOutcome(Enum):
    """How the ViSP loop ended (per iteration in the log: ``RUNNING`` until the last one)."""

    RUNNING = "running"
    CONVERGED = "converged"
    MAX_ITERATIONS = "max_iterations"
    STOPPED = "stopped"


def _scene(cfg: RunConfig) -> tuple[np.ndarray, SE3, SE3]:
    v = cfg.world.visp
    h = v.square_side_mm / 2000.0
    pts = np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]])
    st = np.array(v.start_translation_mm) / 1000.0
    tu = np.deg2rad(np.array(v.start_thetau_deg))
    cMo = visp_homogeneous_matrix(*st, *tu)
    dt_ = np.array(v.desired_translation_mm) / 1000.0
    cdMo = visp_homogeneous_matrix(*dt_, 0.0, 0.0, 0.0)
    return pts, cMo, cdMo


def run_visp_config(cfg: RunConfig, *, log: bool = True, progress: bool = False,
                    tap: Recorder | None = None) -> RunResult:
    """One servo run of ``cfg`` (world ``visp_free_camera``, controller ``classic_ibvs`` or ``pbvs``). It runs
    ViSP's own loop, not the runner: there is no tick for a ``tap`` to see."""
    del progress
    if tap is not None:
        raise InvalidParameterError("tap: the ViSP world runs its own loop, not the runner; no recorder can be tapped")
    pts, cMo, cdMo = _scene(cfg)
    kw: dict[str, Any] = to_visp_kwargs(cfg)
    res = run_visp_4pts(points_o=pts, cMo=cMo, cdMo=cdMo, max_translation_velocity=cfg.safety.v_max_m_s,
                        max_rotation_velocity=cfg.safety.w_max_rad_s,
                        law="pbvs" if cfg.controller.kind == "pbvs" else "ibvs", **kw)
    final_pose = SE3.from_matrix(res.camera_poses[-1])
    wMo = SE3.from_matrix(res.camera_poses[0]) @ cMo
    cMo_final = final_pose.inverse() @ wMo
    dpos = np.linalg.norm(cMo_final.t - cdMo.t)
    m: dict[str, Any] = {
        "world": cfg.world.kind, "robot": cfg.robot.kind, "controller": cfg.controller.kind, "seed": cfg.seed,
        "iterations": res.iterations, "converged": res.converged, "final_error": finite_or_none(res.final_error),
        "status": res.status, "documented_iterations": res.documented_iterations,
        "n_saturated": res.n_saturated, "final_position_error_mm": float(dpos * 1e3),
        "duration_s": float(res.control_steps * kw["dt"]),
    }
    runlog = visp_log(cfg, res, pts, wMo, kw["dt"]) if log else None
    figures = {"errors.png": lambda path: _errors_figure(path, res, kw["dt"])} if log else {}
    lines = (f"{cfg.controller.kind}: {res.status} after {res.iterations} iterations (ViSP documents "
             f"{res.documented_iterations}), final ||e||^2 = {res.final_error:.3g}.",)
    return RunResult(cfg, m, runlog, figures, lines)


def visp_log(cfg: RunConfig, res: Visp4ptsResult, pts: np.ndarray, wMo: SE3, dt: float) -> RunLog:
    """The run log (see the module docstring)."""
    K = res.control_steps
    t = np.arange(K) * dt
    P = res.camera_poses[:K]
    tf = [TransformSeries("base", camera_frame("camera"), t, SE3(P[:, :3, :3], P[:, :3, 3])),
          TransformSeries("base", "object", t[:1], SE3(wMo.R[None], wMo.t[None]), static=True)]
    E = res.errors
    cols = {f"e_{i + 1}": E[:, i] for i in range(E.shape[1])}
    cols["error_sq"] = res.error_sq
    units = {k: ("1" if cfg.controller.kind == "classic_ibvs" else "m or rad") for k in cols}
    units["error_sq"] = "1"
    V = res.velocities
    cmd = {"v_x": V[:, 0], "v_y": V[:, 1], "v_z": V[:, 2], "w_x": V[:, 3], "w_y": V[:, 4], "w_z": V[:, 5],
           "v_norm": np.linalg.norm(V[:, :3], axis=-1), "w_norm": np.linalg.norm(V[:, 3:], axis=-1),
           "gain": res.gains}
    cunits = {"v_x": "m/s", "v_y": "m/s", "v_z": "m/s", "w_x": "rad/s", "w_y": "rad/s", "w_z": "rad/s",
              "v_norm": "m/s", "w_norm": "rad/s", "gain": "1/s"}
    end = {"converged": ServoOutcome.CONVERGED, "max_iterations": ServoOutcome.MAX_ITERATIONS}.get(
        res.status, ServoOutcome.STOPPED)
    outcome = [ServoOutcome.RUNNING] * (K - 1) + [end]
    scalars = [ScalarSeries("/control/errors", t, cols, units, "feature error e = s - s* and ||e||^2"),
               ScalarSeries("/control/command", t, cmd, cunits, "applied camera twist (after saturation)")]
    statuses = [StatusSeries("/control/status", t, {"outcome": (ServoOutcome, outcome)}, "servo outcome")]
    cams: dict[str, Any] = {}
    dets: list[DetectionSeries] = []
    if "camera" in cfg.cameras:
        camera_section(cfg, "camera")
        cam = to_camera(cfg, "camera")
        cams["camera"] = cam
        lists = []
        for k in range(K):
            c = SE3.from_matrix(P[k]).inverse() @ wMo
            X = c.apply(pts)
            uv, _ = cam.project(X)
            lists.append([(float(u), float(v), 4.0, f"p{i + 1}") for i, (u, v) in enumerate(uv)])
        dets.append(DetectionSeries("camera", t, lists))
    return RunLog(cfg.name, tf, cams, scalars, statuses, None, dets,
                  {"world": cfg.world.kind, "controller": cfg.controller.kind, "seed": str(cfg.seed)})


def _errors_figure(path: Path, res: Visp4ptsResult, dt: float) -> None:
    from harvest_servo.report.plotting import plt, save

    t = np.arange(res.control_steps) * dt
    fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for i in range(res.errors.shape[1]):
        ax[0].plot(t, res.errors[:, i], lw=0.9)
    ax[0].set_ylabel("e = s - s*")
    ax[1].plot(t, res.velocities, lw=0.9)
    ax[1].set_ylabel("camera twist (m/s, rad/s)")
    ax[1].set_xlabel("t (s)")
    fig.suptitle(f"{res.gain}, {res.interaction} interaction: {res.status} after {res.iterations} iterations")
    save(fig, path)


__all__ = ["ServoOutcome", "run_visp_config", "visp_log"]
