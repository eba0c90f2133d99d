"""Gain analysis of the dual-camera discrete IBVS: Wang, Chu, Huang, Lian, eqs. (17)-(20).

Sign convention (the seed's): the EIH image error is ``e = m^E - m_r^E`` (px, (4)); the law (6) adds
``u = s J ^F R_E e`` to the desired ETH image point, the gripper follows (7), and the error evolves by (17)

    e(k+1) = (I - s M) e(k),    M := M_E  ^F R_E^T  M_F^{-1}  ^F R_E        (2x2 upper-left blocks)

where ``M_F(z) = diag(fx_F, fy_F) / z_F`` and ``M_E(z) = diag(fx_E, fy_E) / z_E`` map a Euclidean displacement
(m) at depth z to an image displacement (px). With square pixels the rotation commutes and
``M = (f_E z_F) / (f_F z_E) I``, the seed's ``M = M_E M_F^{-1}``. In general ``M = (z_F / z_E) M_0`` with the
depth-free ``M_0 = diag(f_E) R^T diag(1/f_F) R``, so every bound below scales with ``z_E / z_F`` and the
extremes over a depth box lie at its corners (z_F max with z_E min, and z_F min with z_E max).

Lyapunov function (18): ``V = ||e||^2``. Its difference, derived properly from (17), is

    dV = e^T [ (I - sM)^T (I - sM) - I ] e = e^T ( s^2 M^T M - s (M + M^T) ) e          (19, corrected)

The seed prints ``s (M^T M - M - M^T)``, i.e. drops one factor ``s`` on ``M^T M``; with that typo dV is linear in
s and no optimum exists. With the corrected form, dV < 0 for all e != 0 (for s > 0) iff
``s M^T M - (M + M^T)`` is negative definite, i.e.

    0 < s < s_max = lambda_min( M + M^T , M^T M )      (generalised eigenvalue; needs M + M^T > 0)

which equals the seed's (20) ``max eig(M + M^T) / max eig(M^T M)`` when M is a multiple of I (both are 2/m),
and is never larger than it otherwise. The *optimal* gain minimises the worst-case ratio
``max_e V(k+1)/V(k) = ||I - sM||_2^2`` (the most negative eigenvalue of the corrected Q); for ``M = m I`` it is
the dead-beat gain ``s = 1/m``. Over the depth box the optimal gains form the interval
``[s_opt(M_max), s_opt(M_min)]`` (the seed's Fig. 4 and its [0.1835, 0.2507]).

Pure functions; gains are dimensionless, focal lengths in px, depths in m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.linalg import eigh
from scipy.optimize import minimize_scalar

from harvest_servo.errors import InvalidParameterError, require_positive, require_range

#: Depth ranges of the seed's Sect. IV-E (m): EIH depth z_E and ETH depth z_F.
PAPER_Z_EIH_RANGE_M = (0.16, 0.18)
PAPER_Z_ETH_RANGE_M = (0.56, 0.68)
#: The seed's optimal gain interval (Fig. 4).
PAPER_OPTIMAL_INTERVAL = (0.1835, 0.2507)
#: Our focal-length choice (px at 640x480): D455-like ETH stream and a ~65 deg HFOV webcam. The seed gives none.
DEFAULT_F_ETH_PX = 390.0
DEFAULT_F_EIH_PX = 500.0


def rot2(theta_rad: float) -> np.ndarray:
    """Upper-left 2x2 block of ``R_z(theta)`` (the seed's ``^F R_E``)."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return np.array([[c, -s], [s, c]])


def intrinsic_block(fx_px: float, fy_px: float, z_m: float) -> np.ndarray:
    """Upper-left 2x2 block of ``M(z)`` in (1): ``diag(fx, fy) / z`` (px per m)."""
    require_positive("fx_px", fx_px)
    require_positive("fy_px", fy_px)
    require_positive("z_m", z_m)
    return np.diag([fx_px / z_m, fy_px / z_m])


def loop_matrix(
    f_eth_px: float,
    f_eih_px: float,
    z_eth_m: float,
    z_eih_m: float,
    *,
    theta_rad: float = 0.0,
    fy_eth_px: float | None = None,
    fy_eih_px: float | None = None,
) -> np.ndarray:
    """``M = M_E R^T M_F^{-1} R`` (2x2, dimensionless) of (17); ``theta_rad`` is the angle of ``^F R_E`` about z."""
    ME = intrinsic_block(f_eih_px, f_eih_px if fy_eih_px is None else fy_eih_px, z_eih_m)
    MF = intrinsic_block(f_eth_px, f_eth_px if fy_eth_px is None else fy_eth_px, z_eth_m)
    R = rot2(require_range("theta_rad", theta_rad, -4 * math.pi, 4 * math.pi))
    return ME @ R.T @ np.linalg.inv(MF) @ R


def lyapunov_difference_matrix(M: np.ndarray, s: float) -> np.ndarray:
    """Corrected (19): ``Q(s) = s^2 M^T M - s (M + M^T)`` so that ``dV = e^T Q e``."""
    M = np.asarray(M, float)
    return s * s * (M.T @ M) - s * (M + M.T)


def seed_q_matrix(M: np.ndarray, s: float) -> np.ndarray:
    """The seed's printed (19), ``s (M^T M - M - M^T)`` (kept only to show the typo's effect)."""
    M = np.asarray(M, float)
    return s * (M.T @ M - M - M.T)


def stable_gain_upper(M: np.ndarray) -> float:
    """Supremum of the gains ``s > 0`` for which ``dV < 0`` for every ``e != 0`` (corrected (19)-(20)).

    ``s_max = lambda_min(M + M^T, M^T M)``; 0.0 when ``M + M^T`` is not positive definite (no such gain)."""
    M = np.asarray(M, float)
    B = M + M.T
    A = M.T @ M
    if np.linalg.eigvalsh(B)[0] <= 0.0 or np.linalg.eigvalsh(A)[0] <= 0.0:
        return 0.0
    return float(eigh(B, A, eigvals_only=True)[0])


def spectral_gain_upper(M: np.ndarray) -> float:
    """Supremum of gains with spectral radius ``rho(I - sM) < 1`` (asymptotic stability of (17)).

    For eigenvalues ``lambda`` of M: ``|1 - s lambda| < 1  <=>  0 < s < 2 Re(lambda) / |lambda|^2``."""
    lam = np.linalg.eigvals(np.asarray(M, float))
    if np.any(lam.real <= 0):
        return 0.0
    return float(np.min(2.0 * lam.real / np.abs(lam) ** 2))


def seed_eq20_upper(M: np.ndarray) -> float:
    """The seed's (20) as printed: ``max eig(M + M^T) / max eig(M^T M)``."""
    M = np.asarray(M, float)
    return float(np.linalg.eigvalsh(M + M.T)[-1] / np.linalg.eigvalsh(M.T @ M)[-1])


def contraction(M: np.ndarray, s: float) -> float:
    """Worst-case one-step ratio ``||I - sM||_2`` (so ``V(k+1) <= contraction^2 V(k)``)."""
    return float(np.linalg.norm(np.eye(2) - s * np.asarray(M, float), 2))


def optimal_gain(M: np.ndarray) -> float:
    """Gain minimising ``||I - sM||_2`` (most negative worst-case dV); ``1/m`` when ``M = m I``."""
    M = np.asarray(M, float)
    m = M[0, 0]
    if abs(M[0, 1]) + abs(M[1, 0]) < 1e-12 * abs(m) and abs(M[1, 1] - m) < 1e-12 * abs(m) and m > 0:
        return 1.0 / m
    hi = stable_gain_upper(M)
    if hi <= 0.0:
        raise InvalidParameterError("M + M^T must be positive definite for an optimal gain to exist")
    res = minimize_scalar(lambda s: contraction(M, s), bounds=(0.0, hi), method="bounded",
                          options={"xatol": 1e-10})
    return float(res.x)


@dataclass(frozen=True)
class GainCase:
    """One corner of the depth box: depths (m), loop matrix, and its gain bounds."""

    z_eth_m: float
    z_eih_m: float
    m_scale: float  # largest singular value of M (= f_E z_F / (f_F z_E) with square pixels)
    stable_upper: float
    spectral_upper: float
    seed_eq20_upper: float
    optimal: float
    label: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "z_eth_m": self.z_eth_m,
            "z_eih_m": self.z_eih_m,
            "m": self.m_scale,
            "stable_upper": self.stable_upper,
            "spectral_upper": self.spectral_upper,
            "seed_eq20_upper": self.seed_eq20_upper,
            "optimal": self.optimal,
        }


@dataclass(frozen=True)
class DualCameraGainAnalysis:
    """Result of :func:`analyze_dual_camera_gain`. ``stable`` is the open interval (lo, hi) of gains that make
    dV < 0 at every depth of the box; ``optimal`` spans the per-depth optimal gains."""

    stable: tuple[float, float]
    optimal: tuple[float, float]
    cases: tuple[GainCase, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        return {
            "stable": [self.stable[0], self.stable[1]],
            "optimal": [self.optimal[0], self.optimal[1]],
            "cases": [c.to_dict() for c in self.cases],
        }


def _check_range(name: str, rng: tuple[float, float] | list[float]) -> tuple[float, float]:
    if len(rng) != 2:
        raise InvalidParameterError(f"{name} must be a pair (min, max) in metres; got {rng!r}")
    lo = require_range(f"{name}[0]", rng[0], 0.0, 100.0, lo_open=True)
    hi = require_range(f"{name}[1]", rng[1], lo, 100.0)
    return lo, hi


def analyze_dual_camera_gain(
    f_eth_px: float,
    f_eih_px: float,
    z_eth_range_m: tuple[float, float] | list[float] = PAPER_Z_ETH_RANGE_M,
    z_eih_range_m: tuple[float, float] | list[float] = PAPER_Z_EIH_RANGE_M,
    *,
    theta_rad: float = 0.0,
    fy_eth_px: float | None = None,
    fy_eih_px: float | None = None,
) -> DualCameraGainAnalysis:
    """Stable and optimal gain intervals of (17)-(20) over the depth box (the seed's Fig. 4).

    Cases are the four corners; "case 1" is (z_F max, z_E min) and "case 2" is (z_F min, z_E max), the two
    extremes. (The seed's Fig. 4 caption prints case 2 as z_F = 0.18, z_E = 0.56, swapping the two depths.)
    """
    require_positive("f_eth_px", f_eth_px)
    require_positive("f_eih_px", f_eih_px)
    zf = _check_range("z_eth_range_m", z_eth_range_m)
    ze = _check_range("z_eih_range_m", z_eih_range_m)
    corners = [
        (zf[1], ze[0], "case 1 (z_F max, z_E min)"),
        (zf[0], ze[1], "case 2 (z_F min, z_E max)"),
        (zf[0], ze[0], "corner (z_F min, z_E min)"),
        (zf[1], ze[1], "corner (z_F max, z_E max)"),
    ]
    cases = []
    for z_f, z_e, label in corners:
        M = loop_matrix(f_eth_px, f_eih_px, z_f, z_e, theta_rad=theta_rad, fy_eth_px=fy_eth_px,
                        fy_eih_px=fy_eih_px)
        up = stable_gain_upper(M)
        cases.append(GainCase(z_f, z_e, float(np.linalg.norm(M, 2)), up, spectral_gain_upper(M),
                              seed_eq20_upper(M), optimal_gain(M) if up > 0 else float("nan"), label))
    uppers = [c.stable_upper for c in cases]
    opts = [c.optimal for c in cases if c.stable_upper > 0]
    if min(uppers) <= 0 or not opts:
        raise InvalidParameterError("theta_rad gives M + M^T not positive definite: no stabilising gain exists "
                                    "(valid |theta_rad| must keep the ETH/EIH axes within 90 deg)")
    return DualCameraGainAnalysis((0.0, min(uppers)), (min(opts), max(opts)), tuple(cases))
