"""The per-trial inputs of the batched fruit controllers (:mod:`~harvest_servo.control.fruit_ibvs`,
:mod:`~harvest_servo.control.predictive_robust`, :mod:`~harvest_servo.control.dual_camera_citrus`).

:class:`FruitInputs` flattens a :class:`~harvest_servo.stages.records.FruitEstimate` and a
:class:`~harvest_servo.stages.records.RobotState` to one row per trial; :meth:`FruitInputs.trial` picks trial ``b``'s
row, or the single row where one row serves the whole batch (broadcast). :func:`mehta_error_buffers` allocates the
error signals the controllers log (``e_w``, ``e_v1``, ``e_v2`` of Mehta (9), (17), (18)), undefined (NaN) until set.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from harvest_servo.stages.records import FruitEstimate, RobotState


def pick(a: np.ndarray, b: int) -> np.ndarray:
    """Row ``b`` of a per-trial array, or its only row where one row serves every trial."""
    return a[b] if a.shape[0] > 1 else a[0]


class TrialInput(NamedTuple):
    """One trial's inputs: the hand-camera pose ``R``, ``c`` (base frame), the fruit estimate ``position_m``, the
    hand-camera centroid ``image_px`` (px) and depth ``depth_m`` (m), valid where ``image_valid``, and the infrared
    proximity switch."""

    R: np.ndarray
    c: np.ndarray
    position_m: np.ndarray
    image_px: np.ndarray
    depth_m: float
    image_valid: bool
    proximity: bool

    @property
    def pose_finite(self) -> bool:
        return bool(np.all(np.isfinite(self.R)) and np.all(np.isfinite(self.c)))


class FruitInputs:
    """An estimate and a robot state as per-trial rows (see the module docstring); ``timing`` also reads the
    estimate's per-trial ``status`` and capture time ``stamp_s`` (:meth:`status`, :meth:`stamp`)."""

    def __init__(self, estimate: FruitEstimate, robot: RobotState, *, timing: bool = False) -> None:
        self.R = np.asarray(robot.camera_pose.R, float).reshape(-1, 3, 3)
        self.c = np.asarray(robot.camera_pose.t, float).reshape(-1, 3)
        self.position_m = np.asarray(estimate.position_m, float).reshape(-1, 3)
        self.image_px = np.asarray(estimate.image_px, float).reshape(-1, 2)
        self.depth_m = np.asarray(estimate.depth_m, float).reshape(-1)
        self.image_valid = np.asarray(estimate.image_valid, bool).reshape(-1)
        if timing:
            self.est_status = np.asarray(estimate.status).reshape(-1)
            self.stamp_s = np.asarray(estimate.stamp_s, float).reshape(-1)
        self.proximity = np.asarray(robot.proximity, bool).reshape(-1)

    def trial(self, b: int) -> TrialInput:
        return TrialInput(pick(self.R, b), pick(self.c, b), pick(self.position_m, b), pick(self.image_px, b),
                          float(pick(self.depth_m, b)), bool(pick(self.image_valid, b)), bool(pick(self.proximity, b)))

    def status(self, b: int) -> int:
        return int(pick(self.est_status, b))

    def stamp(self, b: int) -> float:
        return float(pick(self.stamp_s, b))


def mehta_error_buffers(batch: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(e_w, e_v1, e_v2)`` for ``batch`` trials: ``e_w`` zero (``(B, 3)``), ``e_v1`` (``(B, 2)``, px) and ``e_v2``
    (``(B,)``, m) NaN."""
    return np.zeros((batch, 3)), np.full((batch, 2), np.nan), np.full(batch, np.nan)


__all__ = ["FruitInputs", "TrialInput", "mehta_error_buffers", "pick"]
