"""Recorder of the citrus world: the controller's signals next to the ground truth, at every ``every``-th
controller tick (decimation keeps memory bounded; the batch runner's default is to record nothing)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from harvest_servo.analysis.image_jacobian import J_v
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import require_range
from harvest_servo.stages.records import Command, JointCommand, RobotState
from harvest_servo.worlds.citrus_world import CitrusWorld


class Trace(NamedTuple):
    """Recorded signals: ``(T,)`` times and ``(T, B, ...)`` arrays."""

    t: np.ndarray
    phase: np.ndarray
    status: np.ndarray
    e_w: np.ndarray  # rad
    e_v1: np.ndarray  # px (from the measurement used, NaN when none)
    e_v2: np.ndarray  # m
    p_true: np.ndarray  # px, noise-free image of the true fruit
    z_true: np.ndarray  # m, true fruit depth in the CIH frame
    lateral_true: np.ndarray  # m, distance of the fruit centre from the optical axis
    area_px2: np.ndarray  # measured silhouette area
    v_c: np.ndarray  # m/s
    w_c: np.ndarray  # rad/s
    cam_t: np.ndarray  # m, CIH position in the base frame
    cam_z_axis: np.ndarray  # optical axis in the base frame
    fruit_b: np.ndarray  # m, true fruit position
    d_p: np.ndarray  # px/s, image velocity of the fruit due to its own motion ((14)'s d_p), noise-free
    v_fz: np.ndarray  # m/s, fruit velocity along the optical axis (d_z / (alpha xi) of (19))


class CitrusTraceRecorder:
    """Collects a :class:`Trace` (``every`` >= 1: record one controller tick in ``every``)."""

    def __init__(self, cam: PinholeCamera, every: int = 1) -> None:
        self.cam = cam
        self.every = int(require_range("every", every, 1, 1e9))
        self._rec: dict[str, list[np.ndarray]] = {k: [] for k in Trace._fields}
        self._n = 0

    def record(self, t: float, world: CitrusWorld, robot: RobotState, estimate: Any, command: Command,
               joint_command: JointCommand) -> None:
        n = self._n
        self._n += 1
        if n % self.every:
            return
        cam = self.cam
        tr = world.truth()
        pose = tr.camera_pose
        R, tpos = pose.R, pose.t
        B = tpos.shape[0]
        X = pose.apply_inverse(tr.fruit_b)
        p_true, _ = cam.project(X)
        v_f = np.einsum("bji,bj->bi", R, tr.fruit_velocity_b)
        with np.errstate(invalid="ignore"):
            d_p = np.einsum("bij,bj->bi", J_v(p_true, cam), v_f) / X[:, 2:3]
        tw = command.twist
        v = tw.v if tw is not None else np.zeros((B, 3))
        w = tw.w if tw is not None else np.zeros((B, 3))
        err = command.errors
        for name, val in (("t", np.array(t)), ("phase", command.phase), ("status", command.status),
                          ("e_w", err["e_w"]), ("e_v1", err["e_v1"]), ("e_v2", err["e_v2"]), ("p_true", p_true),
                          ("z_true", X[:, 2]), ("lateral_true", np.hypot(X[:, 0], X[:, 1])),
                          ("area_px2", estimate.area_px2), ("v_c", v), ("w_c", w), ("cam_t", tpos),
                          ("cam_z_axis", R[:, :, 2]), ("fruit_b", tr.fruit_b), ("d_p", d_p),
                          ("v_fz", v_f[:, 2])):
            self._rec[name].append(np.array(val, copy=True))

    def result(self) -> Trace:
        return Trace(**{k: np.stack(v) for k, v in self._rec.items()})
