"""Dual-camera discrete IBVS of Wang, Chu, Huang, Lian, eqs. (1)-(8).

Per event: the ETH depth camera gives the target pixel ``m^F`` and depth ``z_F``; the initial desired pixel is
``m_d^F(0) = m^F`` (+ the cumulative compensation (10), see ``error_compensation``), back-projected by (1) and
mapped to the base by (2); the gripper goes to the standoff point (3) ``x^B = p^B - [0, 0.04, 0]``.
Then, per iteration k, with the EIH pixel ``m^E``:

    (4)  e^E(k)      = m^E - m_r^E                         (px; m_r^E = image centre (320, 240))
    (6)  u           = s J ^F R_E e^E(k)                   (px in the ETH image; J keeps the 2 image rows)
    (5)  m_d^F(k+1)  = m_d^F(k) + u
    (7)  x^F(k+1)    = p_d^F(k+1) = M_F^{-1}(z_F) m_d^F(k+1),  then (2) and (3) to the base frame
    (8)  stop when |e_u| <= 20 px and |e_v| <= 20 px.

Sign convention: ``e`` is measured minus reference; ``u`` has the sign of ``e`` rotated into the ETH image, so a
target seen right of the EIH centre moves the gripper right and the EIH image error shrinks as
``e(k+1) = (I - sM) e(k)`` (17). Gains and their stable/optimal intervals: ``maths.dual_camera_gain``.

Safety: a missing/invalid EIH measurement returns ``IbvsStatus.TARGET_LOST`` and the previous (held) command;
a correction whose next position fails the reachability test returns ``UNREACHABLE`` and the held command;
``|u|`` is clipped to ``max_correction_px``. No NaN is ever emitted. Depth in m, image quantities in px.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import (
    InvalidGainError,
    InvalidMeasurementError,
    InvalidParameterError,
    require_positive,
    require_range,
)
from harvest_servo.geometry.se3 import SE3


class IbvsStatus(Enum):
    MOVE = "move"
    CONVERGED = "converged"
    TARGET_LOST = "target_lost"
    UNREACHABLE = "unreachable"


class IbvsStep(NamedTuple):
    """One iteration: status, iteration index k (1-based), EIH error e (px, None if lost), correction u (px,
    ETH image), and the gripper position command (m, base frame) to send (held on LOST/UNREACHABLE)."""

    status: IbvsStatus
    k: int
    error_px: np.ndarray | None
    u_px: np.ndarray
    command_B: np.ndarray  # noqa: N815 (base-frame suffix)


@dataclass(frozen=True)
class DualCameraIbvsConfig:
    """gain: s of (6); threshold_px: half-width of the box (8); reference_px: m_r^E of (4); standoff_m: (3);
    eih_rotation_rad: angle of ^F R_E about the shared z-axis (the controller's calibration);
    max_correction_px: safety clip of |u| per iteration."""

    gain: float = 0.2
    threshold_px: float = 20.0
    reference_px: tuple[float, float] = (320.0, 240.0)
    standoff_m: float = 0.04
    eih_rotation_rad: float = -math.pi / 2
    max_correction_px: float = 640.0

    def __post_init__(self) -> None:
        require_range("gain", self.gain, 0.0, 10.0, lo_open=True, error=InvalidGainError)
        require_positive("threshold_px", self.threshold_px)
        require_range("standoff_m", self.standoff_m, 0.0, 0.5)
        require_range("eih_rotation_rad", self.eih_rotation_rad, -2 * math.pi, 2 * math.pi)
        require_positive("max_correction_px", self.max_correction_px)


def eth_pixel_to_base(m_px: tuple[float, float], depth_m: float, cam: PinholeCamera, eth_pose: SE3
                      ) -> np.ndarray:
    """(1)-(2): ``p^B = ^B R_F M_F^{-1}(z) m^F + ^B t_F`` (m)."""
    p = np.array(cam.backproject_point(float(m_px[0]), float(m_px[1]), float(depth_m)))
    return eth_pose.apply(p)


class DualCameraIbvs:
    """The discrete law with its per-event state ``m_d^F(k)``, ``z_F`` and the running sum of ``u`` (9)."""

    def __init__(self, config: DualCameraIbvsConfig, eth_camera: PinholeCamera, eth_pose: SE3,
                 reachable: Callable[[np.ndarray], bool] | None = None) -> None:
        self.config = config
        self.cam = eth_camera
        self.eth_pose = eth_pose
        self.reachable = reachable
        c, s = math.cos(config.eih_rotation_rad), math.sin(config.eih_rotation_rad)
        g = config.gain
        # s J ^F R_E restricted to the image rows, as plain floats (the hot path is pure Python).
        self._K = (g * c, -g * s, g * s, g * c)
        R, t = eth_pose.R, eth_pose.t
        self._R = tuple(float(x) for x in R.ravel())
        self._t = tuple(float(x) for x in t)
        self._md = [0.0, 0.0]
        self._z = 0.0
        self._d = [0.0, 0.0]
        self._cmd = np.zeros(3)
        self.k = 0
        self.active = False

    # (1)-(3)
    def _to_base(self, mu: float, mv: float) -> np.ndarray:
        px, py, z = self.cam.backproject_point(mu, mv, self._z)
        R, t = self._R, self._t
        return np.array([R[0] * px + R[1] * py + R[2] * z + t[0],
                         R[3] * px + R[4] * py + R[5] * z + t[1] - self.config.standoff_m,
                         R[6] * px + R[7] * py + R[8] * z + t[2]])

    def start_event(self, m_F_px: np.ndarray, depth_m: float,
                    compensation_px: np.ndarray | None = None) -> np.ndarray:
        """k = 0: ``m_d^F(0) = m^F (+ compensation)`` and the standoff command (3) (m, base frame)."""
        m = np.asarray(m_F_px, float)
        if m.shape != (2,) or not np.all(np.isfinite(m)):
            raise InvalidMeasurementError("m_F_px must be a finite pixel pair (u_F, v_F) in px")
        z = require_range("depth_m", depth_m, 0.05, 10.0, error=InvalidMeasurementError)
        comp = np.zeros(2) if compensation_px is None else np.asarray(compensation_px, float)
        if comp.shape != (2,) or not np.all(np.isfinite(comp)):
            raise InvalidParameterError("compensation_px must be a finite pixel pair (px)")
        self._md = [float(m[0] + comp[0]), float(m[1] + comp[1])]
        self._z = z
        self._d = [0.0, 0.0]
        self.k = 0
        self.active = True
        self._cmd = self._to_base(*self._md)
        return self._cmd.copy()

    @property
    def desired_eth_px(self) -> np.ndarray:
        return np.array(self._md)

    @property
    def dislocation_px(self) -> np.ndarray:
        """(9): ``d(tau) = sum_k s J ^F R_E e^E(k)`` of this event so far (px, ETH image)."""
        return np.array(self._d)

    @property
    def command_B(self) -> np.ndarray:
        return self._cmd.copy()

    def step(self, m_E_px: np.ndarray | None) -> IbvsStep:
        """One iteration of (4)-(8) with the EIH centroid ``m_E_px`` (px) or None when not detected."""
        if not self.active:
            raise InvalidParameterError("step() called before start_event(); call start_event first")
        self.k += 1
        zero = np.zeros(2)
        if m_E_px is None:
            return IbvsStep(IbvsStatus.TARGET_LOST, self.k, None, zero, self._cmd.copy())
        mu, mv = float(m_E_px[0]), float(m_E_px[1])
        if not (math.isfinite(mu) and math.isfinite(mv)):
            return IbvsStep(IbvsStatus.TARGET_LOST, self.k, None, zero, self._cmd.copy())
        cfg = self.config
        eu, ev = mu - cfg.reference_px[0], mv - cfg.reference_px[1]  # (4)
        e = np.array([eu, ev])
        if abs(eu) <= cfg.threshold_px and abs(ev) <= cfg.threshold_px:  # (8)
            return IbvsStep(IbvsStatus.CONVERGED, self.k, e, zero, self._cmd.copy())
        K = self._K
        uu, uv = K[0] * eu + K[1] * ev, K[2] * eu + K[3] * ev  # (6)
        n = math.hypot(uu, uv)
        if n > cfg.max_correction_px:
            uu, uv = uu * cfg.max_correction_px / n, uv * cfg.max_correction_px / n
        md = (self._md[0] + uu, self._md[1] + uv)  # (5)
        cmd = self._to_base(*md)  # (7), (2), (3)
        u = np.array([uu, uv])
        if self.reachable is not None and not self.reachable(cmd):
            return IbvsStep(IbvsStatus.UNREACHABLE, self.k, e, u, self._cmd.copy())
        self._md = list(md)
        self._d[0] += uu
        self._d[1] += uv
        self._cmd = cmd
        return IbvsStep(IbvsStatus.MOVE, self.k, e, u, cmd.copy())
