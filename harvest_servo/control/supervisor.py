"""Rotation-then-translation supervisor for the citrus controller (Mehta 2016 Sect. 4) with safety rules.

The rule, per controller tick:

1. ``REACHED`` is absorbing: once the infrared proximity switch has fired the command is zero (``HALTED``).
2. If the proximity switch fires, enter ``REACHED``.
3. ``ROTATE``: command ``w_c`` from (12) using the fixed camera's estimate expressed in the CIH frame, ``v_c = 0``.
   Switch to ``TRANSLATE`` as soon as the CIH detects the fruit at least ``fov_margin_px`` inside its image
   **and** ``||e_w|| <= rotation_tolerance``. (The seed's goal is only to bring the fruit into the field of view;
   the tolerance keeps the fruit away from the image border when translation starts.)
4. ``TRANSLATE``: ``v_c`` from (20) + (23), ``w_c = 0`` (the seed: "no orientation change is required during
   translation control"). Without a valid CIH measurement (out of view, behind the camera, NaN) the command is
   zero and the status ``TARGET_LOST``; after ``lost_timeout_s`` of continuous loss the supervisor falls back to
   ``ROTATE`` to re-acquire the fruit with the fixed camera's estimate.
5. Optional direction-preserving saturation of ``||v_c||`` and ``||w_c||`` (status ``SATURATED``).
6. Any non-finite command is replaced by zero (status ``INVALID_ESTIMATE``): the output is never NaN.

:func:`supervise` is vectorised over trials (used by the batch simulator); :class:`Supervisor` wraps it for one
robot with typed records.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from harvest_servo.control.gains import RobustGains
from harvest_servo.control.records import CihDetection, Phase, ServoCommand, Status
from harvest_servo.control.robust_rotation import rotation_law
from harvest_servo.control.robust_translation import translation_law
from harvest_servo.errors import InvalidParameterError, require_positive, require_range
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.analysis.depth_from_size import FruitGeometry, depth_from_area
from harvest_servo.analysis.rotation_error import rotation_error


@dataclass(frozen=True)
class SupervisorConfig:
    """Switching and safety parameters (SI). The seed gives none of these values; see the report."""

    z_d: float = 0.15  # desired (maximum) fruit depth in the CIH frame, (7), m
    rotation_tolerance: float = 0.10  # rad, ||e_w|| below which translation may start
    fov_margin_px: float = 10.0
    lost_timeout_s: float = 0.5
    v_max: float = math.inf  # m/s, direction-preserving limit on ||v_c||
    w_max: float = math.inf  # rad/s
    robust: bool = True

    def __post_init__(self) -> None:
        require_positive("z_d", self.z_d)
        require_range("rotation_tolerance", self.rotation_tolerance, 0.0, math.pi, lo_open=True)
        require_range("fov_margin_px", self.fov_margin_px, 0.0)
        require_range("lost_timeout_s", self.lost_timeout_s, 0.0)
        require_range("v_max", self.v_max, 0.0, lo_open=True)
        require_range("w_max", self.w_max, 0.0, lo_open=True)


class SupervisorState(NamedTuple):
    phase: np.ndarray  # int (Phase), shape (B,)
    lost_time: np.ndarray  # s, shape (B,)

    @staticmethod
    def initial(batch: int) -> SupervisorState:
        return SupervisorState(np.full(batch, int(Phase.ROTATE)), np.zeros(batch))


class SupervisorOutput(NamedTuple):
    state: SupervisorState
    v_c: np.ndarray  # (B, 3)
    w_c: np.ndarray  # (B, 3)
    status: np.ndarray  # (B,) int (Status)
    e_w: np.ndarray  # (B, 3)
    e_v1: np.ndarray  # (B, 2), NaN where not measured
    e_v2: np.ndarray  # (B,), NaN where not measured


def _saturate(x: np.ndarray, limit: float) -> tuple[np.ndarray, np.ndarray]:
    if math.isinf(limit):
        return x, np.zeros(x.shape[0], bool)
    n = np.linalg.norm(x, axis=-1)
    over = n > limit
    scale = np.where(over, limit / np.where(over, n, 1.0), 1.0)
    return x * scale[:, None], over


def supervise(state: SupervisorState, m_hat_cih: np.ndarray, p_px: np.ndarray, z_hat: np.ndarray,
              detected: np.ndarray, proximity: np.ndarray, dt: float, cam: PinholeCamera, gains: RobustGains,
              cfg: SupervisorConfig) -> SupervisorOutput:
    """One controller tick for a batch of ``B`` robots (see the module docstring for the rule).

    ``m_hat_cih`` (B, 3) m; ``p_px`` (B, 2) px; ``z_hat`` (B,) m (CIH depth from fruit size); ``detected`` (B,)
    detector validity; ``proximity`` (B,) IR switch; ``dt`` the controller period (s).
    """
    phase = state.phase.copy()
    lost = state.lost_time.copy()
    B = phase.shape[0]
    status = np.full(B, int(Status.OK))

    reached = (phase == Phase.REACHED) | proximity
    phase = np.where(reached, int(Phase.REACHED), phase)

    with np.errstate(invalid="ignore"):
        est_ok = np.all(np.isfinite(m_hat_cih), axis=-1) & (np.linalg.norm(m_hat_cih, axis=-1) > 0)
        rot = rotation_error(np.where(est_ok[:, None], m_hat_cih, [0.0, 0.0, 1.0]))
        e_w = rot.e_w
        visible = (detected & np.all(np.isfinite(p_px), axis=-1) & np.isfinite(z_hat) & (z_hat > 0)
                   & cam.in_image(p_px, cfg.fov_margin_px))
    norm_ew = np.linalg.norm(e_w, axis=-1)

    start_translate = (phase == Phase.ROTATE) & visible & (norm_ew <= cfg.rotation_tolerance) & est_ok
    phase = np.where(start_translate, int(Phase.TRANSLATE), phase)

    w_c = rotation_law(e_w, gains.k_w, gains.gamma_w, gains.eps_w, cfg.robust)
    p_use = np.where(visible[:, None], p_px, cam.principal_point)
    z_use = np.where(visible, z_hat, cfg.z_d / gains.alpha)
    tr = translation_law(p_use, z_use, cam.fx, cam.fy, cam.u0, cam.v0, cfg.z_d, gains, cfg.robust)

    in_rot = phase == Phase.ROTATE
    in_tr = phase == Phase.TRANSLATE
    v_c = np.where((in_tr & visible)[:, None], tr.v_c, 0.0)
    w_c = np.where(in_rot[:, None] & est_ok[:, None], w_c, 0.0)

    lost_now = in_tr & ~visible
    lost = np.where(lost_now, lost + dt, 0.0)
    status = np.where(lost_now, int(Status.TARGET_LOST), status)
    fallback = lost_now & (lost > cfg.lost_timeout_s)
    phase = np.where(fallback, int(Phase.ROTATE), phase)
    lost = np.where(fallback, 0.0, lost)
    status = np.where(in_rot & ~est_ok, int(Status.INVALID_ESTIMATE), status)

    v_c, sat_v = _saturate(v_c, cfg.v_max)
    w_c, sat_w = _saturate(w_c, cfg.w_max)
    status = np.where((status == Status.OK) & (sat_v | sat_w), int(Status.SATURATED), status)

    bad = ~(np.all(np.isfinite(v_c), axis=-1) & np.all(np.isfinite(w_c), axis=-1))
    v_c = np.where(bad[:, None], 0.0, v_c)
    w_c = np.where(bad[:, None], 0.0, w_c)
    status = np.where(bad, int(Status.INVALID_ESTIMATE), status)

    halted = phase == Phase.REACHED
    v_c = np.where(halted[:, None], 0.0, v_c)
    w_c = np.where(halted[:, None], 0.0, w_c)
    status = np.where(halted, int(Status.HALTED), status)

    e_v1 = np.where(visible[:, None], tr.e_v1, np.nan)
    e_v2 = np.where(visible, tr.e_v2, np.nan)
    return SupervisorOutput(SupervisorState(phase, lost), v_c, w_c, status, e_w, e_v1, e_v2)


class Supervisor:
    """Stateful single-robot supervisor: feed it one tick of measurements, get a :class:`ServoCommand`.

    >>> sup = Supervisor(MEHTA_CIH, MEHTA_SIMULATION, CITRUS, SupervisorConfig(), dt=0.001)  # doctest: +SKIP
    >>> cmd = sup.step(m_hat_cih, CihDetection(p_px, area_px2, valid=True), proximity=False)  # doctest: +SKIP
    """

    def __init__(self, cam: PinholeCamera, gains: RobustGains, fruit: FruitGeometry, cfg: SupervisorConfig,
                 dt: float) -> None:
        self.cam, self.gains, self.fruit, self.cfg = cam, gains, fruit, cfg
        self.dt = require_positive("dt", dt)
        self.state = SupervisorState.initial(1)

    def reset(self) -> None:
        self.state = SupervisorState.initial(1)

    @property
    def phase(self) -> Phase:
        return Phase(int(self.state.phase[0]))

    def step(self, m_hat_cih: np.ndarray, detection: CihDetection, proximity: bool = False) -> ServoCommand:
        if np.shape(m_hat_cih) != (3,):
            raise InvalidParameterError(f"m_hat_cih has shape {np.shape(m_hat_cih)}; expected (3,)")
        if np.shape(detection.p_px) != (2,):
            raise InvalidParameterError(f"detection.p_px has shape {np.shape(detection.p_px)}; expected (2,)")
        m = np.asarray(m_hat_cih, float).reshape(1, 3)
        p = np.asarray(detection.p_px, float).reshape(1, 2)
        with np.errstate(all="ignore"):
            a = float(detection.area_px2)
            z_hat = depth_from_area(np.array([a]), self.cam.fx, self.cam.fy, self.fruit, validate=False)
        out = supervise(self.state, m, p, z_hat, np.array([bool(detection.valid)]), np.array([bool(proximity)]),
                        self.dt, self.cam, self.gains, self.cfg)
        self.state = out.state
        return ServoCommand(out.v_c[0], out.w_c[0], Phase(int(out.state.phase[0])), Status(int(out.status[0])),
                            out.e_w[0], out.e_v1[0], float(out.e_v2[0]))
