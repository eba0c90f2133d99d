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
   size-based depth outside the estimator's working range); after ``lost_timeout_s`` of continuous loss the
   controller falls back to ``ROTATE`` to re-acquire the fruit with the fixed camera's estimate.
5. An unusable fixed-camera estimate (NaN, inf or zero) during ``ROTATE`` gives a zero command and
   ``INVALID_ESTIMATE``.

Limits, staleness and non-finite guards are the safety stage's job (:mod:`harvest_servo.safety`), applied to
every controller's output. Sign conventions: those of the two laws (camera twist in the camera frame; the rotation
error (9) ``e_w = u theta`` with ``u = m' x z / |m' x z|``, ``e_w_dot = L_w w_c + d_w``; ``v_cz > 0`` towards a
fruit in front of the camera).

Two implementations of the same rule, the same numbers:

* :class:`RotateThenTranslate`, batched over ``B`` trials, column-wise numpy (no ``(B, 3)`` reductions; the
  error in the evaluation order of :func:`~harvest_servo.analysis.rotation_error.rotation_error`, the laws through
  their component forms :func:`~harvest_servo.control.robust_rotation.rotation_law_planar` and
  :func:`~harvest_servo.control.robust_translation.translation_law_components`, bit-identical to the vector laws);
* :class:`ScalarRotateThenTranslate`, one robot on plain Python floats (``math``), the fast path of
  :class:`~harvest_servo.control.citrus_servo.CitrusServo`; it agrees with the batched one to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.gains import GainTable, RobustGains
from harvest_servo.control.robust_rotation import rotation_law_planar
from harvest_servo.control.robust_translation import translation_law_components
from harvest_servo.errors import InvalidGainError, require_positive, require_range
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

_ROTATE, _TRANSLATE, _REACHED = int(Phase.ROTATE), int(Phase.TRANSLATE), int(Phase.REACHED)
_OK, _LOST, _INVALID, _HALTED = int(Status.OK), int(Status.TARGET_LOST), int(Status.INVALID_ESTIMATE), int(
    Status.HALTED)
_OUT_OF_RANGE, _EST_NON_FINITE = int(EstimateStatus.OUT_OF_RANGE), int(EstimateStatus.NON_FINITE)
_AXIS_EPS = 1e-12  # (9): the axis is undefined when |m_xy| <= 1e-12 |m_z| (as rotation_error)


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
        g = gains
        self._z_blind = cfg.z_d / g.alpha  # depth used where the CIH sees nothing (the command is zeroed there)

    def reset(self) -> None:
        self.state = SwitchState.initial(self.batch)

    @property
    def phase(self) -> np.ndarray:
        return self.state.phase

    def step(self, estimate: FruitEstimate, robot: RobotState, t: float, dt: float) -> Command:
        cam, cfg = self.cam, self.cfg
        phase = self.state.phase
        lost = self.state.lost_time
        B = phase.shape[0]
        m_hat = np.asarray(estimate.position_m, float).reshape(B, 3)
        p_px = np.asarray(estimate.image_px, float).reshape(B, 2)
        z_hat = np.asarray(estimate.depth_m, float).reshape(B)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            # 1.-2. the proximity switch (REACHED is absorbing)
            reached = phase == _REACHED
            if cfg.halt_on_proximity:
                reached |= np.asarray(robot.proximity, bool).reshape(-1)
            if reached.any():
                phase = np.where(reached, _REACHED, phase)

            # (9): the fixed camera's estimate must be finite and non-zero (||m|| > 0 <=> ||m||^2 > 0)
            m0, m1, m2 = m_hat[:, 0], m_hat[:, 1], m_hat[:, 2]
            fin = np.isfinite(m_hat)
            est_ok = fin[:, 0] & fin[:, 1] & fin[:, 2] & ((m0 * m0 + m1 * m1) + m2 * m2 > 0)
            all_ok = bool(est_ok.all())
            if not all_ok:
                m0, m1, m2 = np.where(est_ok, m0, 0.0), np.where(est_ok, m1, 0.0), np.where(est_ok, m2, 1.0)
            s = np.hypot(m0, m1)
            theta = np.arctan2(s, m2)
            axis_ok = s > _AXIS_EPS * np.abs(m2)
            if axis_ok.all():
                e0 = (m1 / s) * theta
                e1 = (-m0 / s) * theta
            else:  # on the axis (theta = 0, u = 0) or straight behind (theta = pi, u = x)
                s1 = np.where(axis_ok, s, 1.0)
                behind = ~axis_ok & (m2 < 0)
                theta = np.where(behind, np.pi, np.where(axis_ok, theta, 0.0))
                e0 = np.where(behind, 1.0, np.where(axis_ok, m1 / s1, 0.0)) * theta
                e1 = np.where(axis_ok, -m0 / s1, 0.0) * theta
            e_w = np.empty((B, 3))
            e_w[:, 0] = e0
            e_w[:, 1] = e1
            e_w[:, 2] = 0.0
            norm_ew = np.sqrt(e0 * e0 + e1 * e1)  # e_w[2] = 0 exactly

            # CIH measurement usable (in front, finite, inside the image by the margin)
            margin = cfg.fov_margin_px
            px, py = p_px[:, 0], p_px[:, 1]
            visible = (np.asarray(estimate.image_valid, bool).reshape(B) & (z_hat > 0) & np.isfinite(z_hat)
                       & (px >= margin) & (px <= cam.width - margin) & (py >= margin) & (py <= cam.height - margin))
            all_visible = bool(visible.all())

            rotating = phase == _ROTATE
            start = rotating & visible & (norm_ew <= cfg.rotation_tolerance)
            if not all_ok:
                start &= est_ok
            if start.any():
                phase = np.where(start, _TRANSLATE, phase)
                rotating = phase == _ROTATE
            translating = phase == _TRANSLATE

            # (12): w_c = -k_w e_w - e_w gamma_w^2 / (||e_w|| gamma_w + eps_w), while rotating
            w_c = np.zeros((B, 3))
            mask_w = rotating if all_ok else rotating & est_ok
            if mask_w.any():
                g = self.gains
                w0, w1 = rotation_law_planar(e0, e1, norm_ew, g.k_w, g.gamma_w, g.eps_w)
                if mask_w.all():
                    w_c[:, 0], w_c[:, 1] = w0, w1
                else:
                    w_c[:, 0], w_c[:, 1] = np.where(mask_w, w0, 0.0), np.where(mask_w, w1, 0.0)

            # (17), (18), (20), (23) on the measurement, while translating with the fruit in view (rows without a
            # usable measurement are computed on whatever they hold and discarded)
            ex, ey = px - cam.u0, py - cam.v0
            e_v2 = self.gains.alpha * z_hat - cfg.z_d
            v_c = np.zeros((B, 3))
            move = translating if all_visible else translating & visible
            if move.any():
                vx, vy, vcz, _ = translation_law_components(ex, ey, z_hat, cam, cfg.z_d, self.gains)
                if move.all():
                    v_c[:, 0], v_c[:, 1], v_c[:, 2] = vx, vy, vcz
                else:
                    v_c[:, 0], v_c[:, 1], v_c[:, 2] = (np.where(move, vx, 0.0), np.where(move, vy, 0.0),
                                                       np.where(move, vcz, 0.0))

            status = np.zeros(B, int)  # Status.OK
            lost_now = translating & ~visible
            if lost_now.any():
                lost = np.where(lost_now, lost + dt, 0.0)
                est_status = np.broadcast_to(np.asarray(estimate.status).reshape(-1), (B,))
                unusable = (est_status == _OUT_OF_RANGE) | (est_status == _EST_NON_FINITE)
                status = np.where(lost_now, np.where(unusable, _INVALID, _LOST), status)
                fallback = lost_now & (lost > cfg.lost_timeout_s)
                if fallback.any():
                    phase = np.where(fallback, _ROTATE, phase)
                    lost = np.where(fallback, 0.0, lost)
            elif lost.any():
                lost = np.zeros(B)
            if not all_ok:
                status = np.where(rotating & ~est_ok, _INVALID, status)

            halted = phase == _REACHED
            if halted.any():
                v_c[halted] = 0.0
                w_c[halted] = 0.0
                status = np.where(halted, _HALTED, status)

            e_v1 = np.empty((B, 2))
            if all_visible:
                e_v1[:, 0], e_v1[:, 1] = ex, ey
            else:
                e_v1[:, 0], e_v1[:, 1] = np.where(visible, ex, np.nan), np.where(visible, ey, np.nan)
                e_v2 = np.where(visible, e_v2, np.nan)
        self.state = SwitchState(phase, lost)
        errors = {"e_w": e_w, "e_v1": e_v1, "e_v2": e_v2}
        return Command(CommandKind.TWIST, status, twist=Twist(v_c, w_c, self.frame), phase=phase.copy(),
                       errors=errors)


class ScalarStep(NamedTuple):
    """One tick of :class:`ScalarRotateThenTranslate` (plain floats): camera twist (m/s, rad/s), status and phase
    (int values of :class:`Status`, :class:`Phase`), and the errors (9) (rad), (17) (px), (18) (m) (NaN where
    the CIH has no usable measurement)."""

    v: tuple[float, float, float]
    w: tuple[float, float, float]
    status: int
    phase: int
    e_w: tuple[float, float, float]
    e_v1: tuple[float, float]
    e_v2: float


class ScalarRotateThenTranslate:
    """:class:`RotateThenTranslate` for one robot on plain Python floats (the same rule and laws, no numpy).

    ``step(m0, m1, m2, px, py, z_hat, image_valid, estimate_status, proximity, dt)``: the fixed camera's estimate in
    the CIH frame (m), the CIH centroid (px) and size-based depth (m), whether that measurement is valid, its
    :class:`EstimateStatus` value, the infrared switch, and the controller period (s)."""

    def __init__(self, cam: PinholeCamera, gains: RobustGains, cfg: SwitchingConfig) -> None:
        if not isinstance(gains, RobustGains):
            raise InvalidGainError(f"gains must be one RobustGains for a single robot, got {type(gains).__name__} "
                                   "(use RotateThenTranslate for a GainTable of trials)")
        self.cam, self.gains, self.cfg = cam, gains, cfg
        g = gains
        m = cfg.fov_margin_px
        self._box = (m, cam.width - m, m, cam.height - m)
        self._z_blind = cfg.z_d / g.alpha
        self.reset()

    def reset(self) -> None:
        self.phase = _ROTATE
        self.lost_time = 0.0

    def step(self, m0: float, m1: float, m2: float, px: float, py: float, z_hat: float, image_valid: bool,
             estimate_status: int, proximity: bool, dt: float) -> ScalarStep:
        isfinite = math.isfinite
        cfg, cam = self.cfg, self.cam
        g = self.gains
        phase = self.phase
        if phase == _REACHED or (proximity and cfg.halt_on_proximity):
            phase = _REACHED
        # (9)
        est_ok = isfinite(m0) and isfinite(m1) and isfinite(m2) and math.sqrt((m0 * m0 + m1 * m1) + m2 * m2) > 0
        if not est_ok:
            m0, m1, m2 = 0.0, 0.0, 1.0
        s = math.hypot(m0, m1)
        theta = math.atan2(s, m2)
        if s > _AXIS_EPS * abs(m2):
            e0, e1 = (m1 / s) * theta, (-m0 / s) * theta
        elif m2 < 0:
            theta = math.pi
            e0, e1 = theta, 0.0
        else:
            theta, e0, e1 = 0.0, 0.0, 0.0
        norm_ew = math.sqrt(e0 * e0 + e1 * e1)
        lo_u, hi_u, lo_v, hi_v = self._box
        visible = (image_valid and z_hat > 0 and isfinite(z_hat) and lo_u <= px <= hi_u and lo_v <= py <= hi_v)
        if phase == _ROTATE and visible and est_ok and norm_ew <= cfg.rotation_tolerance:
            phase = _TRANSLATE
        rotating, translating = phase == _ROTATE, phase == _TRANSLATE
        # (12)
        if rotating and est_ok:
            w0, w1 = rotation_law_planar(e0, e1, norm_ew, g.k_w, g.gamma_w, g.eps_w)
            w = (w0, w1, 0.0)
        else:
            w = (0.0, 0.0, 0.0)
        # (17), (18), (20), (23)
        if visible:
            ex, ey, z_use = px - cam.u0, py - cam.v0, z_hat
        else:
            ex, ey, z_use = 0.0, 0.0, self._z_blind
        if translating and visible:
            vx, vy, vcz, e_v2 = translation_law_components(ex, ey, z_use, cam, cfg.z_d, g, math.sqrt)
            v = (vx, vy, vcz)
        else:
            e_v2 = g.alpha * z_use - cfg.z_d
            v = (0.0, 0.0, 0.0)
        status = _OK
        lost = self.lost_time
        if translating and not visible:
            lost += dt
            unusable = estimate_status == _OUT_OF_RANGE or estimate_status == _EST_NON_FINITE
            status = _INVALID if unusable else _LOST
            if lost > cfg.lost_timeout_s:
                phase, lost = _ROTATE, 0.0
        else:
            lost = 0.0
        if rotating and not est_ok:
            status = _INVALID
        if phase == _REACHED:
            v = w = (0.0, 0.0, 0.0)
            status = _HALTED
        self.phase, self.lost_time = phase, lost
        if visible:
            e_v1: tuple[float, float] = (ex, ey)
        else:
            e_v1, e_v2 = (math.nan, math.nan), math.nan
        return ScalarStep(v, w, status, phase, (e0, e1, 0.0), e_v1, e_v2)
