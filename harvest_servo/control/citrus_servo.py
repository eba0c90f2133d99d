"""The citrus controller for one robot, safety included: what a team calls from its own loop.

``CitrusServo.step(m_hat_cih, detection, proximity)`` takes the fixed camera's fruit estimate expressed in the CIH
frame (m), the CIH detection (centroid px, silhouette area px^2, validity) and the infrared switch, and returns a
safe camera twist (camera frame, m/s and rad/s) with its phase and status. Inside: the size-based depth (5)-(6)
with the working-range check, :class:`~harvest_servo.control.rotate_then_translate.RotateThenTranslate` (the
composition of the laws (12) and (20)+(23)) and :class:`~harvest_servo.safety.stage.SafetyStage` (finite default
limits, staleness, non-finite guards). The output is never NaN and never over the limits.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from harvest_servo.analysis.depth_from_size import FruitGeometry, depth_from_area
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.gains import RobustGains
from harvest_servo.control.rotate_then_translate import RotateThenTranslate, SwitchingConfig
from harvest_servo.errors import ConfigurationError, InvalidParameterError, require_positive
from harvest_servo.geometry.se3 import SE3
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.safety.stage import SafetyStage
from harvest_servo.stages.records import Detection, EstimateStatus, FruitEstimate, Phase, RobotState, Status


class ServoCommand(NamedTuple):
    """Camera twist (camera frame) with the phase and status that produced it and the law's errors."""

    v_c: np.ndarray  # m/s
    w_c: np.ndarray  # rad/s
    phase: Phase
    status: Status
    e_w: np.ndarray  # rad, (9)
    e_v1: np.ndarray  # px, (17)
    e_v2: float  # m, (18)


class CitrusServo:
    """Stateful single-robot citrus controller (Mehta 2016 Sect. 4) with the safety stage."""

    def __init__(self, cam: PinholeCamera, gains: RobustGains, fruit: FruitGeometry,
                 switching: SwitchingConfig | None = None, limits: TwistLimits | None = None, *, dt: float,
                 depth_range_m: tuple[float, float] = (0.02, 10.0)) -> None:
        self.cam, self.gains, self.fruit = cam, gains, fruit
        self.switching = switching or SwitchingConfig()
        self.limits = limits or TwistLimits()
        self.dt = require_positive("dt", dt)
        lo, hi = depth_range_m
        if not (0 < lo < hi):
            raise ConfigurationError(f"depth_range_m = {depth_range_m} must satisfy 0 < min < max (m)")
        if not lo <= self.switching.z_d <= hi:
            raise ConfigurationError(f"z_d = {self.switching.z_d:g} m is outside the working range "
                                     f"[{lo:g}, {hi:g}] m (depth_range_m)")
        self.depth_range_m = (float(lo), float(hi))
        self.controller = RotateThenTranslate(cam, gains, self.switching, 1)
        self.safety = SafetyStage(self.limits)
        self.t = 0.0
        self._pose = SE3.identity(1)

    def reset(self) -> None:
        self.controller.reset()
        self.safety.reset()
        self.t = 0.0

    @property
    def phase(self) -> Phase:
        return Phase(int(self.controller.phase[0]))

    def step(self, m_hat_cih: object, detection: Detection, proximity: bool = False) -> ServoCommand:
        """One controller tick (``dt`` after the previous one)."""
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
        est = FruitEstimate(m.reshape(1, 3), "cih", p.reshape(1, 2), z_hat, np.array([valid and in_range]),
                            np.array([int(status)]), self.t if valid else np.nan, a)
        robot = RobotState(self._pose, proximity=np.array([bool(proximity)]), time_s=self.t)
        cmd = self.controller.step(est, robot, self.t, self.dt)
        safe = self.safety.filter(cmd, est, robot, self.t, self.dt)
        self.t += self.dt
        tw = safe.twist
        assert tw is not None
        return ServoCommand(np.asarray(tw.v).reshape(3), np.asarray(tw.w).reshape(3),
                            Phase(int(cmd.phase[0])), Status(int(np.asarray(safe.status).reshape(-1)[0])),
                            cmd.errors["e_w"][0], cmd.errors["e_v1"][0], float(cmd.errors["e_v2"][0]))
