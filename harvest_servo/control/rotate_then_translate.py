"""Rotate-then-translate: the citrus controller of Mehta 2016 Sect. 4 as a composition of two laws.

The rule, per controller tick (vectorised over trials):

1. ``REACHED`` is absorbing: once the infrared proximity switch has fired the command is zero (``HALTED``).
2. If the proximity switch fires (and ``halt_on_proximity``), enter ``REACHED``.
3. ``ROTATE``: ``w_c`` from the rotation law ((12), :mod:`~harvest_servo.control.robust_rotation`) with the fixed
   camera's estimate expressed in the CIH frame, ``v_c = 0``. Switch to ``TRANSLATE`` as soon as the CIH detects
   the fruit at least ``fov_margin_px`` inside its image **and** ``||e_w|| <= rotation_tolerance``. (The seed's
   goal is only to bring the fruit into the field of view; the tolerance keeps the fruit away from the image
   border when translation starts.)
4. ``TRANSLATE``: ``v_c`` from the translation law ((20) + (23), :mod:`~harvest_servo.control.robust_translation`),
   ``w_c = 0`` (the seed: "no orientation change is required during translation control"). Without a valid CIH
   measurement (out of view, behind the camera, NaN, depth outside the working range) the command is zero and the
   status ``TARGET_LOST`` (``INVALID_ESTIMATE`` when a measurement arrived but is unusable: non-finite, or a
   size-based depth outside the estimator's working range); after ``lost_timeout_s`` of continuous loss the controller falls back to ``ROTATE`` to
   re-acquire the fruit with the fixed camera's estimate.
5. An unusable fixed-camera estimate during ``ROTATE`` gives a zero command and ``INVALID_ESTIMATE``.

Limits, staleness and non-finite guards are the safety stage's job (:mod:`harvest_servo.safety`), applied to
every controller's output. Sign conventions: those of the two laws (camera twist in the camera frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from harvest_servo.analysis.rotation_error import rotation_error
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.gains import GainTable, RobustGains
from harvest_servo.control.robust_rotation import rotation_law
from harvest_servo.control.robust_translation import translation_law
from harvest_servo.errors import require_positive, require_range
from harvest_servo.geometry.twist import Twist
from harvest_servo.stages.records import (
    Command,
    CommandKind,
    EstimateStatus,
    FruitEstimate,
    Phase,
    RobotState,
    Status,
)


@dataclass(frozen=True)
class SwitchingConfig:
    """Switching parameters (SI). The seed gives none of these values; see the reproduction's report."""

    z_d: float = 0.15  # desired (maximum) fruit depth in the CIH frame, (7), m
    rotation_tolerance: float = 0.10  # rad, ||e_w|| below which translation may start
    fov_margin_px: float = 10.0
    lost_timeout_s: float = 0.5
    halt_on_proximity: bool = True  # False keeps servoing after the IR switch (steady-state studies)

    def __post_init__(self) -> None:
        require_positive("z_d", self.z_d)
        require_range("rotation_tolerance", self.rotation_tolerance, 0.0, math.pi, lo_open=True)
        require_range("fov_margin_px", self.fov_margin_px, 0.0, 1e4)
        require_range("lost_timeout_s", self.lost_timeout_s, 0.0, 1e6)


class SwitchState(NamedTuple):
    phase: np.ndarray  # int (Phase), shape (B,)
    lost_time: np.ndarray  # s, shape (B,)

    @staticmethod
    def initial(batch: int) -> SwitchState:
        return SwitchState(np.full(batch, int(Phase.ROTATE)), np.zeros(batch))


class RotateThenTranslate:
    """The composed citrus controller (batched over ``B`` trials, ``B = 1`` for one robot).

    ``gains`` is one :class:`RobustGains` (every trial) or a :class:`GainTable` (one gain set per trial; a
    non-robust trial has ``gamma_w = gamma_p = gamma_d = 0``, which removes exactly the robust terms)."""

    def __init__(self, cam: PinholeCamera, gains: RobustGains | GainTable, cfg: SwitchingConfig, batch: int = 1,
                 camera_frame: str = "cih") -> None:
        self.cam, self.gains, self.cfg = cam, gains, cfg
        self.batch = int(batch)
        self.frame = camera_frame
        self.state = SwitchState.initial(self.batch)

    def reset(self) -> None:
        self.state = SwitchState.initial(self.batch)

    @property
    def phase(self) -> np.ndarray:
        return self.state.phase

    def step(self, estimate: FruitEstimate, robot: RobotState, t: float, dt: float) -> Command:
        cam, gains, cfg = self.cam, self.gains, self.cfg
        phase = self.state.phase.copy()
        lost = self.state.lost_time.copy()
        B = phase.shape[0]
        status = np.full(B, int(Status.OK))
        m_hat = np.asarray(estimate.position_m, float).reshape(B, 3)
        p_px = np.asarray(estimate.image_px, float).reshape(B, 2)
        z_hat = np.asarray(estimate.depth_m, float).reshape(B)
        proximity = np.asarray(robot.proximity, bool).reshape(-1) if cfg.halt_on_proximity else np.zeros(B, bool)

        reached = (phase == Phase.REACHED) | proximity
        phase = np.where(reached, int(Phase.REACHED), phase)

        with np.errstate(invalid="ignore"):
            est_ok = np.all(np.isfinite(m_hat), axis=-1) & (np.linalg.norm(m_hat, axis=-1) > 0)
            rot = rotation_error(np.where(est_ok[:, None], m_hat, [0.0, 0.0, 1.0]))
            e_w = rot.e_w
            visible = (np.asarray(estimate.image_valid, bool).reshape(B) & np.all(np.isfinite(p_px), axis=-1)
                       & np.isfinite(z_hat) & (z_hat > 0) & cam.in_image(p_px, cfg.fov_margin_px))
        norm_ew = np.linalg.norm(e_w, axis=-1)

        start_translate = (phase == Phase.ROTATE) & visible & (norm_ew <= cfg.rotation_tolerance) & est_ok
        phase = np.where(start_translate, int(Phase.TRANSLATE), phase)

        w_c = rotation_law(e_w, gains.k_w, gains.gamma_w, gains.eps_w)
        p_use = np.where(visible[:, None], p_px, cam.principal_point)
        z_use = np.where(visible, z_hat, cfg.z_d / gains.alpha)
        tr = translation_law(p_use, z_use, cam, cfg.z_d, gains)

        in_rot = phase == Phase.ROTATE
        in_tr = phase == Phase.TRANSLATE
        v_c = np.where((in_tr & visible)[:, None], tr.v_c, 0.0)
        w_c = np.where(in_rot[:, None] & est_ok[:, None], w_c, 0.0)

        lost_now = in_tr & ~visible
        lost = np.where(lost_now, lost + dt, 0.0)
        est_status = np.broadcast_to(np.asarray(estimate.status).reshape(-1), (B,))
        unusable = (est_status == int(EstimateStatus.OUT_OF_RANGE)) | (est_status == int(EstimateStatus.NON_FINITE))
        status = np.where(lost_now, np.where(unusable, int(Status.INVALID_ESTIMATE), int(Status.TARGET_LOST)), status)
        fallback = lost_now & (lost > cfg.lost_timeout_s)
        phase = np.where(fallback, int(Phase.ROTATE), phase)
        lost = np.where(fallback, 0.0, lost)
        status = np.where(in_rot & ~est_ok, int(Status.INVALID_ESTIMATE), status)

        halted = phase == Phase.REACHED
        v_c = np.where(halted[:, None], 0.0, v_c)
        w_c = np.where(halted[:, None], 0.0, w_c)
        status = np.where(halted, int(Status.HALTED), status)

        self.state = SwitchState(phase, lost)
        errors = {"e_w": e_w, "e_v1": np.where(visible[:, None], tr.e_v1, np.nan),
                  "e_v2": np.where(visible, tr.e_v2, np.nan)}
        return Command(CommandKind.TWIST, status, twist=Twist(v_c, w_c, self.frame), phase=phase.copy(),
                       errors=errors)
