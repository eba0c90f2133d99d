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
``e(k+1) = (I - sM) e(k)`` (17). Gains and their stable/optimal intervals: ``analysis.dual_camera_gain``.

Safety (every path of :meth:`DualCameraIbvs.step` returns a finite command and an explicit status; none raises
for a measurement or a correction):

* no EIH measurement (None) -> ``TARGET_LOST``; a malformed or non-finite one (NaN, inf, not a pixel pair) ->
  ``INVALID_MEASUREMENT``; both hold the previous command and leave ``m_d^F(k)`` untouched (k still counts);
* ``|u|`` is clipped to ``max_correction_px`` (direction kept); the clip is computed without overflow, so an error
  of 1e306 px gives a correction of exactly ``max_correction_px``;
* a correction whose next position fails the reachability test (or whose position is not finite, or whose test
  raises) -> ``UNREACHABLE`` with the held command; the law's state is untouched, so the next measurement is
  applied from the same ``m_d^F(k)``.

Only :meth:`~DualCameraIbvs.start_event` with an unusable ETH measurement (non-finite pixel, depth outside
[0.05, 10] m, non-finite compensation) and ``step`` before ``start_event`` raise (typed errors). The config is
validated: gain in (0, 10], a finite ``threshold_px`` > 0, ``reference_px`` a finite pixel pair in
[0, 1e5] px, ``standoff_m`` in [0, 0.5] m. Depth in m, image quantities in px.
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
    MOVE = "move"  # a correction (6) was applied: move to the new command
    CONVERGED = "converged"  # the error is inside the box (8): hold
    TARGET_LOST = "target_lost"  # no EIH measurement: hold
    UNREACHABLE = "unreachable"  # the corrected position fails the reachability test: hold
    INVALID_MEASUREMENT = "invalid_measurement"  # a non-finite or malformed EIH measurement: hold

    def __str__(self) -> str:
        return self.name


#: Valid range of each coordinate of ``reference_px`` (px): any pixel of an image up to 100 000 px wide.
REFERENCE_RANGE_PX = (0.0, 1e5)


class IbvsStep(NamedTuple):
    """One iteration: status, iteration index k (1-based), EIH error e (px, None without a usable measurement),
    correction u (px, ETH image; zero unless MOVE or UNREACHABLE), and the gripper position command (m, base frame)
    to send: always finite, the previous one unless MOVE."""

    status: IbvsStatus
    k: int
    error_px: np.ndarray | None
    u_px: np.ndarray
    command_B: np.ndarray  # noqa: N815 (base-frame suffix)


@dataclass(frozen=True)
class DualCameraIbvsConfig:
    """gain: s of (6); threshold_px: half-width of the box (8); reference_px: m_r^E of (4) (px, each coordinate in
    ``REFERENCE_RANGE_PX``); standoff_m: (3); eih_rotation_rad: angle of ^F R_E about the shared z-axis (the
    controller's calibration); max_correction_px: safety clip of |u| per iteration."""

    gain: float = 0.2
    threshold_px: float = 20.0
    reference_px: tuple[float, float] = (320.0, 240.0)
    standoff_m: float = 0.04
    eih_rotation_rad: float = -math.pi / 2
    max_correction_px: float = 640.0

    def __post_init__(self) -> None:
        require_range("gain", self.gain, 0.0, 10.0, lo_open=True, error=InvalidGainError)
        require_positive("threshold_px", self.threshold_px)
        ref = self.reference_px
        if isinstance(ref, str) or not hasattr(ref, "__len__") or len(ref) != 2:
            raise InvalidParameterError(f"reference_px = {ref!r} must be a pixel pair (u_r, v_r) with each "
                                        f"coordinate in [{REFERENCE_RANGE_PX[0]:g}, {REFERENCE_RANGE_PX[1]:g}] px")
        lo, hi = REFERENCE_RANGE_PX
        ref_f = (require_range("reference_px[0]", ref[0], lo, hi), require_range("reference_px[1]", ref[1], lo, hi))
        object.__setattr__(self, "reference_px", ref_f)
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
    def _to_base_xyz(self, mu: float, mv: float) -> tuple[float, float, float]:
        px, py, z = self.cam.backproject_point(mu, mv, self._z)
        R, t = self._R, self._t
        return (R[0] * px + R[1] * py + R[2] * z + t[0],
                R[3] * px + R[4] * py + R[5] * z + t[1] - self.config.standoff_m,
                R[6] * px + R[7] * py + R[8] * z + t[2])

    def _to_base(self, mu: float, mv: float) -> np.ndarray:
        return np.array(self._to_base_xyz(mu, mv))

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
        """One iteration of (4)-(8) with the EIH centroid ``m_E_px`` (px) or None when not detected.

        Never raises for the measurement or the correction and never returns a non-finite command (see the module
        docstring); raises :class:`InvalidParameterError` only when called before :meth:`start_event`."""
        if not self.active:
            raise InvalidParameterError("step() called before start_event(); call start_event first")
        self.k += 1
        zero = np.zeros(2)
        if m_E_px is None:
            return IbvsStep(IbvsStatus.TARGET_LOST, self.k, None, zero, self._cmd.copy())
        m = _pixel_pair(m_E_px)
        if m is None:
            return IbvsStep(IbvsStatus.INVALID_MEASUREMENT, self.k, None, zero, self._cmd.copy())
        mu, mv = m
        cfg = self.config
        eu, ev = mu - cfg.reference_px[0], mv - cfg.reference_px[1]  # (4)
        e = np.array([eu, ev])
        if abs(eu) <= cfg.threshold_px and abs(ev) <= cfg.threshold_px:  # (8)
            return IbvsStep(IbvsStatus.CONVERGED, self.k, e, zero, self._cmd.copy())
        uu, uv = self._correction(eu, ev)  # (6), clipped
        md = (self._md[0] + uu, self._md[1] + uv)  # (5)
        x, y, z = self._to_base_xyz(*md)  # (7), (2), (3)
        cmd = np.array([x, y, z])
        u = np.array([uu, uv])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and self._reachable(cmd)):
            return IbvsStep(IbvsStatus.UNREACHABLE, self.k, e, u, self._cmd.copy())
        self._md = list(md)
        self._d[0] += uu
        self._d[1] += uv
        self._cmd = cmd
        return IbvsStep(IbvsStatus.MOVE, self.k, e, u, cmd.copy())

    def _correction(self, eu: float, ev: float) -> tuple[float, float]:
        """(6) ``u = s J ^F R_E e`` with ``|u|`` clipped to ``max_correction_px``, without overflow for any finite
        error (px)."""
        K = self._K
        cap = self.config.max_correction_px
        uu, uv = K[0] * eu + K[1] * ev, K[2] * eu + K[3] * ev
        if math.isfinite(uu) and math.isfinite(uv):
            n = math.hypot(uu, uv)
            if n <= cap:
                return uu, uv
            if math.isfinite(uu * cap) and math.isfinite(uv * cap):
                return uu * cap / n, uv * cap / n
            f = cap / n
            return uu * f, uv * f
        # (6) overflows: the direction from the scaled error, the length is the cap (|u| is far beyond it)
        scale = max(abs(eu), abs(ev))
        a, b = eu / scale, ev / scale
        pu, pv = K[0] * a + K[1] * b, K[2] * a + K[3] * b
        f = cap / math.hypot(pu, pv)
        return pu * f, pv * f

    def _reachable(self, cmd: np.ndarray) -> bool:
        if self.reachable is None:
            return True
        try:
            return bool(self.reachable(cmd))
        except (ValueError, ArithmeticError):
            return False


def _pixel_pair(m: object) -> tuple[float, float] | None:
    """``(u, v)`` as finite floats, or None for anything else (wrong shape, non-numeric, NaN, inf)."""
    try:
        a = m if isinstance(m, np.ndarray) and m.shape == (2,) else np.asarray(m, dtype=float).reshape(-1)
        if a.shape != (2,):
            return None
        mu, mv = float(a[0]), float(a[1])
    except (TypeError, ValueError):
        return None
    if not (math.isfinite(mu) and math.isfinite(mv)):
        return None
    return mu, mv
