"""The citrus controller for one robot, safety included: what a team calls from its own loop.

``CitrusServo.step(m_hat_cih, detection, proximity, stamp_s)`` takes the fixed camera's fruit estimate expressed in
the CIH frame (m), the CIH detection (centroid px, silhouette area px^2, validity), the infrared switch and
optionally the detection's capture time (s), and returns a safe camera twist (camera frame, m/s and rad/s) with its
phase and status. Inside: the size-based depth (5)-(6) with the working-range check, the rotate-then-translate
rule with the laws (12) and (20)+(23), and the safety rules (finite default limits, staleness, non-finite guards).
The output is never NaN and never over the limits, and its status is always an explicit :class:`Status`.

Two paths, the same numbers (a hypothesis test checks 1e-9 agreement):

* the default **scalar fast path**: :class:`~harvest_servo.control.rotate_then_translate.ScalarRotateThenTranslate`
  and :class:`~harvest_servo.safety.scalar.ScalarSafety` on plain Python floats (no numpy per tick, ~10 us);
* ``batched=True``: the batched stages of the runner for ``B = 1``,
  :class:`~harvest_servo.control.rotate_then_translate.RotateThenTranslate` and
  :class:`~harvest_servo.safety.stage.SafetyStage` (the reference the fast path is tested against).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from harvest_servo.analysis.depth_from_size import FruitGeometry, depth_from_area
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.gains import RobustGains
from harvest_servo.control.rotate_then_translate import (
    RotateThenTranslate,
    ScalarRotateThenTranslate,
    SwitchingConfig,
)
from harvest_servo.errors import ConfigurationError, InvalidParameterError, require_positive
from harvest_servo.geometry.se3 import SE3
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.safety.scalar import ScalarSafety
from harvest_servo.safety.stage import SafetyStage
from harvest_servo.stages.records import Detection, EstimateStatus, FruitEstimate, Phase, RobotState, Status

_VALID, _NO_MEAS = int(EstimateStatus.VALID), int(EstimateStatus.NO_MEASUREMENT)
_NON_FINITE, _OUT_OF_RANGE = int(EstimateStatus.NON_FINITE), int(EstimateStatus.OUT_OF_RANGE)
_PHASES = {int(p): p for p in Phase}
_STATUSES = {int(s): s for s in Status}


class ServoCommand(NamedTuple):
    """Camera twist (camera frame) with the phase and status that produced it and the law's errors."""

    v_c: np.ndarray  # m/s
    w_c: np.ndarray  # rad/s
    phase: Phase
    status: Status
    e_w: np.ndarray  # rad, (9)
    e_v1: np.ndarray  # px, (17)
    e_v2: float  # m, (18)


def check_z_d_in_range(z_d: float, alpha: float, depth_range_m: tuple[float, float]) -> None:
    """The desired depth ``z_d`` (7) and the size-based depth the translation law converges to, ``z_d / alpha``
    ((18): ``e_v2 = alpha z_hat - z_d = 0``), must both lie in the estimator's working range ``[min, max]`` (m):
    otherwise the estimate goes ``OUT_OF_RANGE`` before the robot reaches the fruit. Raises
    :class:`ConfigurationError` naming ``z_d``."""
    lo, hi = depth_range_m
    if not (0 < lo < hi < math.inf):
        raise ConfigurationError(f"depth_range_m = {depth_range_m} must satisfy 0 < min < max < inf (m)")
    if not lo <= z_d <= hi:
        raise ConfigurationError(f"z_d = {z_d:g} m is outside the working range [{lo:g}, {hi:g}] m (depth_range_m)")
    if not lo <= z_d / alpha:
        raise ConfigurationError(f"z_d = {z_d:g} m gives the depth estimate z_d / alpha = {z_d / alpha:g} m at "
                                 f"convergence, below the working range [{lo:g}, {hi:g}] m (depth_range_m)")


class CitrusServo:
    """Stateful single-robot citrus controller (Mehta 2016 Sect. 4) with the safety rules."""

    def __init__(self, cam: PinholeCamera, gains: RobustGains, fruit: FruitGeometry,
                 switching: SwitchingConfig | None = None, limits: TwistLimits | None = None, *, dt: float,
                 depth_range_m: tuple[float, float] = (0.02, 10.0), batched: bool = False) -> None:
        self.cam, self.gains, self.fruit = cam, gains, fruit
        self.switching = switching or SwitchingConfig()
        self.limits = limits or TwistLimits()
        self.dt = require_positive("dt", dt)
        check_z_d_in_range(self.switching.z_d, gains.alpha, depth_range_m)
        lo, hi = depth_range_m
        self.depth_range_m = (float(lo), float(hi))
        self.batched = bool(batched)
        if self.batched:
            self.controller: RotateThenTranslate | ScalarRotateThenTranslate = RotateThenTranslate(
                cam, gains, self.switching, 1)
            self.safety: SafetyStage | ScalarSafety = SafetyStage(self.limits)
        else:
            self.controller = ScalarRotateThenTranslate(cam, gains, self.switching)
            self.safety = ScalarSafety(self.limits)
        # (5)-(6) constants, in depth_from_area's evaluation order
        s = float(np.sqrt(1.0 - fruit.e**2))
        self._depth = (float(np.pi * s), s, cam.fx * fruit.d_ox, cam.fy * fruit.d_oy)
        self.t = 0.0
        self._pose = SE3.identity(1)

    def reset(self) -> None:
        self.controller.reset()
        self.safety.reset()
        self.t = 0.0

    @property
    def phase(self) -> Phase:
        ph = self.controller.phase
        return Phase(int(ph if isinstance(ph, int) else ph[0]))

    def depth(self, area_px2: float) -> float:
        """(5)-(6): size-based depth (m) of the fruit from its image area (px^2); NaN for ``area <= 0`` or NaN."""
        pi_s, s, fx_dox, fy_doy = self._depth
        if not area_px2 > 0:
            return math.nan
        d_ix = 2.0 * math.sqrt(area_px2 / pi_s)
        d_iy = 2.0 * math.sqrt(area_px2 * s / math.pi)
        num = fx_dox * d_iy + fy_doy * d_ix
        den = 2.0 * d_ix * d_iy
        if den == 0.0:  # numpy semantics of num / 0
            return math.inf if num > 0 else math.nan
        return num / den

    def step(self, m_hat_cih: object, detection: Detection, proximity: bool = False,
             stamp_s: float | None = None) -> ServoCommand:
        """One controller tick (``dt`` after the previous one).

        ``stamp_s``: capture time (s, on this servo's clock ``t``) of the image ``detection`` comes from; ``None``
        means captured now. A stamp older than ``limits.timeout_s`` brings the robot to a smooth halt (``STALE``)."""
        if self.batched:
            return self._step_batched(m_hat_cih, detection, proximity, stamp_s)
        ctrl, safety = self.controller, self.safety
        assert isinstance(ctrl, ScalarRotateThenTranslate) and isinstance(safety, ScalarSafety)
        m = m_hat_cih
        if type(m) is not np.ndarray or m.dtype != np.float64:
            m = np.asarray(m, float)
        p = detection.centroid_px
        if type(p) is not np.ndarray or p.dtype != np.float64:
            p = np.asarray(p, float)
        if m.shape != (3,):
            raise InvalidParameterError(f"m_hat_cih has shape {m.shape}; expected (3,) (m, CIH frame)")
        if p.shape != (2,):
            raise InvalidParameterError(f"detection.centroid_px has shape {p.shape}; expected (2,) (px)")
        m0, m1, m2 = m.tolist()
        px, py = p.tolist()
        area = float(detection.area_px2)
        z_hat = self.depth(area)
        valid = bool(detection.valid)
        isfinite = math.isfinite
        finite = isfinite(px) and isfinite(py) and isfinite(z_hat)
        lo, hi = self.depth_range_m
        in_range = finite and lo <= z_hat <= hi
        est_status = (_NO_MEAS if not valid else _NON_FINITE if not finite else _OUT_OF_RANGE if not in_range
                      else _VALID)
        t, dt = self.t, self.dt
        r = ctrl.step(m0, m1, m2, px, py, z_hat, valid and in_range, est_status, bool(proximity), dt)
        stamp = t if stamp_s is None else float(stamp_s)
        v, w, status = safety.filter(r.v, r.w, r.status, stamp, t, dt)
        self.t = t + dt
        return ServoCommand(np.array(v), np.array(w), _PHASES[r.phase], _STATUSES[status], np.array(r.e_w),
                            np.array(r.e_v1), r.e_v2)

    def _step_batched(self, m_hat_cih: object, detection: Detection, proximity: bool,
                      stamp_s: float | None) -> ServoCommand:
        """The reference path: the batched stages of the runner for ``B = 1``."""
        ctrl, safety = self.controller, self.safety
        assert isinstance(ctrl, RotateThenTranslate) and isinstance(safety, SafetyStage)
        m = np.asarray(m_hat_cih, float)
        p = np.asarray(detection.centroid_px, float)
        if m.shape != (3,):
            raise InvalidParameterError(f"m_hat_cih has shape {m.shape}; expected (3,) (m, CIH frame)")
        if p.shape != (2,):
            raise InvalidParameterError(f"detection.centroid_px has shape {p.shape}; expected (2,) (px)")
        with np.errstate(all="ignore"):
            a = np.array([float(detection.area_px2)])
            z_hat = depth_from_area(a, self.cam, self.fruit, validate=False)
            finite = bool(np.all(np.isfinite(p)) and np.isfinite(z_hat[0]))
            lo, hi = self.depth_range_m
            in_range = finite and lo <= float(z_hat[0]) <= hi
        valid = bool(detection.valid)
        status = (EstimateStatus.NO_MEASUREMENT if not valid else EstimateStatus.NON_FINITE if not finite
                  else EstimateStatus.OUT_OF_RANGE if not in_range else EstimateStatus.VALID)
        stamp = self.t if stamp_s is None else float(stamp_s)
        est = FruitEstimate(m.reshape(1, 3), "cih", p.reshape(1, 2), z_hat, np.array([valid and in_range]),
                            np.array([int(status)]), stamp, a)
        robot = RobotState(self._pose, proximity=np.array([bool(proximity)]), time_s=self.t)
        cmd = ctrl.step(est, robot, self.t, self.dt)
        safe = safety.filter(cmd, est, robot, self.t, self.dt)
        self.t += self.dt
        tw = safe.twist
        assert tw is not None
        return ServoCommand(np.asarray(tw.v).reshape(3), np.asarray(tw.w).reshape(3),
                            Phase(int(cmd.phase[0])), Status(int(np.asarray(safe.status).reshape(-1)[0])),
                            cmd.errors["e_w"][0], cmd.errors["e_v1"][0], float(cmd.errors["e_v2"][0]))
