"""Recorder of the citrus world: the controller's signals next to the ground truth, at every ``every``-th
controller tick (decimation keeps memory bounded; the batch runner's default is to record nothing).

Memory. A trace holds ``TRACE_BYTES_PER_TRIAL`` bytes per trial per recorded tick (31 float64 / int64 values) plus
the time stamp. With ``capacity`` (the number of controller ticks of the run) the arrays are allocated once, at
their final size, on the first record: no per-tick lists and no stacking copy at the end, so the peak is the
trace itself; :func:`trace_bytes` predicts it and :attr:`CitrusTraceRecorder.nbytes` measures it.
"""

from __future__ import annotations

import math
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


# values per trial of each recorded field (all 8-byte types)
_WIDTH = {"t": 0, "phase": 1, "status": 1, "e_w": 3, "e_v1": 2, "e_v2": 1, "p_true": 2, "z_true": 1,
          "lateral_true": 1, "area_px2": 1, "v_c": 3, "w_c": 3, "cam_t": 3, "cam_z_axis": 3, "fruit_b": 3, "d_p": 2,
          "v_fz": 1}
TRACE_BYTES_PER_TRIAL = 8 * sum(_WIDTH.values())


def recorded_ticks(ticks: int, every: int) -> int:
    """Records kept of ``ticks`` controller ticks when recording one in ``every`` (the first tick always)."""
    return -(-int(ticks) // int(every))


def trace_bytes(batch: int, ticks: int, every: int = 1) -> int:
    """Size (bytes) of the trace of ``batch`` trials over ``ticks`` controller ticks, one in ``every`` recorded."""
    return recorded_ticks(ticks, every) * (batch * TRACE_BYTES_PER_TRIAL + 8)


def every_for_budget(batch: int, ticks: int, budget_bytes: float) -> int:
    """Smallest decimation ``every`` whose trace fits in ``budget_bytes``; 0 when not even one record fits."""
    per = batch * TRACE_BYTES_PER_TRIAL + 8
    if per > budget_bytes:
        return 0
    keep = max(1, int(budget_bytes // per))
    return max(1, math.ceil(ticks / keep))


class CitrusTraceRecorder:
    """Collects a :class:`Trace` (``every`` >= 1: record one controller tick in ``every``; ``capacity``: the number
    of controller ticks expected, to allocate the trace once at its final size)."""

    def __init__(self, cam: PinholeCamera, every: int = 1, capacity: int | None = None) -> None:
        self.cam = cam
        self.every = int(require_range("every", every, 1, 1e9))
        self.capacity = None if capacity is None else recorded_ticks(int(require_range("capacity", capacity, 1)),
                                                                     self.every)
        self._rec: dict[str, list[np.ndarray]] = {k: [] for k in Trace._fields}
        self._arr: dict[str, np.ndarray] | None = None
        self._n = 0  # ticks seen
        self._k = 0  # records kept

    @property
    def nbytes(self) -> int:
        """Bytes held by the recorded arrays (allocated size)."""
        if self._arr is not None:
            return sum(a.nbytes for a in self._arr.values())
        return sum(a.nbytes for v in self._rec.values() for a in v)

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
        X = tr.fruit_in_camera
        p_true, _ = cam.project(X)
        v_f = np.einsum("bji,bj->bi", R, tr.fruit_velocity_b)
        with np.errstate(invalid="ignore"):
            d_p = np.einsum("bij,bj->bi", J_v(p_true, cam), v_f) / X[:, 2:3]
        tw = command.twist
        v = tw.v if tw is not None else np.zeros((B, 3))
        w = tw.w if tw is not None else np.zeros((B, 3))
        err = command.errors
        values = (("t", np.array(t)), ("phase", command.phase), ("status", command.status),
                  ("e_w", err["e_w"]), ("e_v1", err["e_v1"]), ("e_v2", err["e_v2"]), ("p_true", p_true),
                  ("z_true", X[:, 2]), ("lateral_true", np.hypot(X[:, 0], X[:, 1])),
                  ("area_px2", estimate.area_px2), ("v_c", v), ("w_c", w), ("cam_t", tpos),
                  ("cam_z_axis", R[:, :, 2]), ("fruit_b", tr.fruit_b), ("d_p", d_p), ("v_fz", v_f[:, 2]))
        if self.capacity is None:
            for name, val in values:
                self._rec[name].append(np.array(val, copy=True))
            self._k += 1
            return
        k = self._k
        if self._arr is None:
            self._arr = {name: np.empty((self.capacity, *np.shape(val)), np.asarray(val).dtype)
                         for name, val in values}
        elif k >= next(iter(self._arr.values())).shape[0]:  # more ticks than announced: grow
            self._arr = {name: np.concatenate([a, np.empty_like(a)]) for name, a in self._arr.items()}
        for name, val in values:
            self._arr[name][k] = val
        self._k = k + 1

    def result(self) -> Trace:
        if self._arr is not None:
            k = self._k
            return Trace(**{name: a[:k] for name, a in self._arr.items()})
        return Trace(**{k: np.stack(v) for k, v in self._rec.items()})
