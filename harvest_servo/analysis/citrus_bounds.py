"""Lyapunov ultimate bounds, finite-time bounds and gain design of Mehta, MacKunis, Burks 2016 (Sects. 5-6).

The Lyapunov functions are ``V = e^T e / 2``, so the bounding constants of (27), (37), (43) are
``lambda_1 = lambda_2 = ... = 1/2`` unless given. ``xi = z_hat / z`` is the depth ratio (``alpha xi >= 1``).

* (32)/(33): ``||e_w(t)|| <= (l2/l1 ||e_w0||^2 - eps_w l2/(k_w l1))^(1/2) exp(-k_w t/(2 l2)) + e_w_inf``,
  ``e_w_inf = (eps_w l2 / (k_w l1))^(1/2)``  (rad)
* (40)/(41): ``e_v1_inf = (eps_p l4 / (alpha xi k_p l3))^(1/2)``  (px)
* (47):      ``e_v2_inf = (l6/(alpha xi k_z1 l5) (alpha xi w^2 zeta'^2 / (4 k_z2) + eps_z))^(1/2)``  (m), where
  ``zeta' = zeta'_3 + zeta'_5`` bounds ``||e_v1||^2`` (px^2) on the interval considered
* (48):      ``delta = (w^2 zeta'^2 l6 / (4 k_z1 k_z2 l5) + eps_z l6 / (alpha xi k_z1 l5))^(1/2)``  (m)
* (51):      ``t_e_v2 < t0 + l6 (log c - log b) / (alpha xi k_z1)`` with ``c = V3(e_v2(0))``, ``b = r_b^2/2``; the same
  argument on (30) gives ``t_e_w < l2 (log g - log f) / k_w`` with ``g = V1(e_w(0))``, ``f = r_f^2/2``.

Deviation noted: (49)-(51) drop the constant term of (45); the comparison lemma applied to
``V_dot <= -a V + C`` gives the slower ``t = log((V0 - C/a)/(b - C/a)) / a`` (valid for ``b > C/a``), which we
also provide (``rigorous=True``) and use for gain design.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from scipy.optimize import brentq

from harvest_servo.errors import InfeasibleDesignError, require_positive, require_range


def rotation_ultimate_bound(k_w: float, eps_w: float, lam1: float = 0.5, lam2: float = 0.5) -> float:
    """(33): ``e_w_inf`` (rad)."""
    return math.sqrt(eps_w * lam2 / (k_w * lam1))


def rotation_error_envelope(t: np.ndarray, e_w0: float, k_w: float, eps_w: float, lam1: float = 0.5,
                            lam2: float = 0.5) -> np.ndarray:
    """(32): the bound on ``||e_w(t)||`` (rad) for ``t >= t0 = 0``. A negative bracket is clipped at zero."""
    a = max(lam2 * e_w0**2 / lam1 - eps_w * lam2 / (k_w * lam1), 0.0)
    return np.sqrt(a) * np.exp(-k_w / (2 * lam2) * np.asarray(t, float)) + rotation_ultimate_bound(
        k_w, eps_w, lam1, lam2)


def image_ultimate_bound(k_p: float, eps_p: float, alpha: float, xi: float = 1.0, lam3: float = 0.5,
                         lam4: float = 0.5) -> float:
    """(41): ``e_v1_inf`` (px)."""
    return math.sqrt(eps_p * lam4 / (alpha * xi * k_p * lam3))


def image_error_envelope(t: np.ndarray, e_v10: float, k_p: float, eps_p: float, alpha: float, xi: float = 1.0,
                         lam3: float = 0.5, lam4: float = 0.5) -> np.ndarray:
    """(40): the bound on ``||e_v1(t)||`` (px)."""
    ax = alpha * xi
    a = max(lam4 * e_v10**2 / lam3 - eps_p * lam4 / (ax * k_p * lam3), 0.0)
    return np.sqrt(a) * np.exp(-ax * k_p / (2 * lam4) * np.asarray(t, float)) + image_ultimate_bound(
        k_p, eps_p, alpha, xi, lam3, lam4)


def depth_ultimate_bound(k_z1: float, k_z2: float, eps_z: float, w: float, zeta_sq: float, alpha: float,
                         xi: float = 1.0, lam5: float = 0.5, lam6: float = 0.5) -> float:
    """(47): ``e_v2_inf`` (m); ``zeta_sq = zeta'_3 + zeta'_5`` (px^2) bounds ``||e_v1||^2``."""
    ax = alpha * xi
    return math.sqrt(lam6 / (ax * k_z1 * lam5) * (ax * w**2 * zeta_sq**2 / (4 * k_z2) + eps_z))


def depth_delta(k_z1: float, k_z2: float, eps_z: float, w: float, zeta_sq: float, alpha: float, xi: float = 1.0,
                lam5: float = 0.5, lam6: float = 0.5) -> float:
    """(48): ``V3_dot < 0`` whenever ``|e_v2| > delta`` (m)."""
    return math.sqrt(w**2 * zeta_sq**2 * lam6 / (4 * k_z1 * k_z2 * lam5)
                     + eps_z * lam6 / (alpha * xi * k_z1 * lam5))


def finite_time(V0: float, b: float, rate: float, constant: float = 0.0, *, rigorous: bool = False) -> float:
    """Time for ``V`` to fall from ``V0`` to ``b`` under ``V_dot <= -rate V + constant``.

    ``rigorous=False``: the seed's (51) form ``log(V0/b)/rate`` (the constant is ignored, as in (49)-(50)).
    ``rigorous=True``: the comparison-lemma time ``log((V0 - C/rate)/(b - C/rate))/rate``; ``inf`` if
    ``b <= C/rate`` (the ball is smaller than the ultimate bound). Zero if ``V0 <= b``.
    """
    require_positive("rate", rate)
    require_positive("b", b)
    require_range("V0", V0, 0.0)
    if V0 <= b:
        return 0.0
    if not rigorous:
        return math.log(V0 / b) / rate
    v_inf = constant / rate
    if b <= v_inf:
        return math.inf
    return math.log((V0 - v_inf) / (b - v_inf)) / rate


def rotation_time_bound(e_w0: float, r_f: float, k_w: float, eps_w: float, lam2: float = 0.5, *,
                        rigorous: bool = False) -> float:
    """``t_e_w``: time for ``||e_w||`` to enter ``B_f = {||e_w|| <= r_f}`` (s), from (30)."""
    return finite_time(0.5 * e_w0**2, 0.5 * r_f**2, k_w / lam2, eps_w, rigorous=rigorous)


def depth_time_bound(e_v20: float, r_b: float, k_z1: float, k_z2: float, eps_z: float, w: float, zeta_sq: float,
                     alpha: float, xi: float = 1.0, lam6: float = 0.5, *, rigorous: bool = False) -> float:
    """(51): ``t_e_v2 - t0`` for ``|e_v2|`` to enter ``B_b = {|e_v2| <= r_b}`` (s), from (45)."""
    ax = alpha * xi
    C = ax * w**2 * zeta_sq**2 / (4 * k_z2) + eps_z
    return finite_time(0.5 * e_v20**2, 0.5 * r_b**2, ax * k_z1 / lam6, C, rigorous=rigorous)


class CycleTimeBound(NamedTuple):
    t_rotation_s: float
    t_depth_s: float
    total_s: float
    e_w_inf_rad: float
    delta_m: float
    valid: bool  # the balls are larger than the ultimate bounds (r_f > e_w_inf, r_b > delta)


def cycle_time_bound(e_w0: float, e_v20: float, r_f: float, r_b: float, k_w: float, eps_w: float, k_z1: float,
                     k_z2: float, eps_z: float, w: float, zeta_sq: float, alpha: float, xi: float = 1.0, *,
                     rigorous: bool = False) -> CycleTimeBound:
    """Sect. 6: the maximum pick-cycle time ``t_e_w + t_e_v2`` for the given gains and allowable balls."""
    for name, v in (("r_f", r_f), ("r_b", r_b), ("k_w", k_w), ("k_z1", k_z1), ("k_z2", k_z2)):
        require_positive(name, v)
    tr = rotation_time_bound(e_w0, r_f, k_w, eps_w, rigorous=rigorous)
    td = depth_time_bound(e_v20, r_b, k_z1, k_z2, eps_z, w, zeta_sq, alpha, xi, rigorous=rigorous)
    ew_inf = rotation_ultimate_bound(k_w, eps_w)
    dl = depth_delta(k_z1, k_z2, eps_z, w, zeta_sq, alpha, xi)
    return CycleTimeBound(tr, td, tr + td, ew_inf, dl, bool(r_f > ew_inf and r_b > dl))


class GainDesign(NamedTuple):
    k_w: float
    k_z: float
    k_z1: float
    k_z2: float
    t_rotation_s: float
    t_depth_s: float
    bound: CycleTimeBound


def design_gains_for_cycle_time(t_max: float, e_w0: float, e_v20: float, r_f: float, r_b: float, eps_w: float,
                                eps_z: float, w: float, zeta_sq: float, alpha: float, xi: float = 1.0,
                                rotation_share: float = 0.3, k_z1_fraction: float = 0.5,
                                rigorous: bool = True) -> GainDesign:
    """The inverse of Sect. 6 (possible per the seed, not given there): gains ``k_w`` and ``k_z`` such that the
    cycle-time bound ``t_e_w + t_e_v2`` equals ``t_max`` (s) for the requested balls ``r_f`` (rad) and ``r_b`` (m).

    The time budget is split ``rotation_share : 1 - rotation_share``; each gain is the smallest one meeting its
    share (bisection on the rigorous bound, or the closed form of (51) when ``rigorous=False``). With the rigorous
    bound a finite time implies that the ball exceeds the ultimate bound ((33), (48)).

    Raises :class:`~harvest_servo.errors.InvalidParameterError` for an argument outside its range and
    :class:`~harvest_servo.errors.InfeasibleDesignError` (naming the requirement) when no gain up to
    ``MAX_DESIGN_GAIN`` meets a share of the time, or when, with the rigorous bound, the design does not
    constrain a gain because the initial error already lies inside its ball (the bound then holds for any gain,
    and the ball is not kept).
    """
    require_positive("t_max", t_max)
    require_range("e_w0", e_w0, 0.0)
    require_range("e_v20", e_v20)
    require_positive("r_f", r_f)
    require_positive("r_b", r_b)
    require_positive("eps_w", eps_w)
    require_range("eps_z", eps_z, 0.0)
    require_range("w", w, 0.0)
    require_range("zeta_sq", zeta_sq, 0.0)
    require_positive("alpha", alpha)
    require_positive("xi", xi)
    require_range("rotation_share", rotation_share, 0.0, 1.0, lo_open=True, hi_open=True)
    require_range("k_z1_fraction", k_z1_fraction, 0.0, 1.0, lo_open=True, hi_open=True)
    t_rot, t_dep = rotation_share * t_max, (1 - rotation_share) * t_max

    def rot_time(k: float) -> float:
        return rotation_time_bound(e_w0, r_f, k, eps_w, rigorous=rigorous)

    def dep_time(kz: float) -> float:
        return depth_time_bound(e_v20, r_b, kz * k_z1_fraction, kz * (1 - k_z1_fraction), eps_z, w, zeta_sq,
                                alpha, xi, rigorous=rigorous)

    k_w = _smallest_gain(rot_time, t_rot, t_max, f"the pointing error into the rotation ball ({r_f:g} rad)")
    k_z = _smallest_gain(dep_time, t_dep, t_max, f"the depth error into the depth ball ({r_b:g} m)")
    bound = cycle_time_bound(e_w0, e_v20, r_f, r_b, k_w, eps_w, k_z * k_z1_fraction, k_z * (1 - k_z1_fraction),
                             eps_z, w, zeta_sq, alpha, xi, rigorous=rigorous)
    if rigorous and not bound.valid:
        if r_f <= bound.e_w_inf_rad:
            raise InfeasibleDesignError(
                "e_w0", e_w0, f"the initial pointing error is already inside the rotation ball ({r_f:g} rad), so "
                "the cycle time does not constrain the rotation gain; give a smaller ball or a larger error")
        raise InfeasibleDesignError(
            "e_v20", e_v20, f"the initial depth error is already inside the depth ball ({r_b:g} m), so the cycle "
            "time does not constrain the depth gain; give a smaller ball or a larger error")
    return GainDesign(k_w, k_z, k_z * k_z1_fraction, k_z * (1 - k_z1_fraction), bound.t_rotation_s,
                      bound.t_depth_s, bound)


#: The largest gain :func:`design_gains_for_cycle_time` searches (1/s); its time bounds saturate at 1e12 s.
MAX_DESIGN_GAIN = 1e9
_TIME_CAP_S = 1e12


def _smallest_gain(time_of_gain: Callable[[float], float], t_req: float, t_max: float, what: str) -> float:
    """The smallest gain whose time bound (non-increasing in the gain) is at most ``t_req``."""

    def g(k: float) -> float:
        return (min(time_of_gain(k), _TIME_CAP_S) - t_req)

    lo, hi = 1e-6, 1.0
    while g(hi) > 0:
        hi *= 2.0
        if hi > MAX_DESIGN_GAIN:
            raise InfeasibleDesignError(
                "t_max", t_max, f"no gain up to {MAX_DESIGN_GAIN:g} brings {what} within {t_req:g} s (its share of "
                "the cycle time); ask for a longer cycle time or a larger ball")
    if g(lo) <= 0:
        if time_of_gain(lo) > t_req:  # only the saturated search meets t_req: it is beyond what the bound resolves
            raise InfeasibleDesignError(
                "t_max", t_max, f"a share of {t_req:g} s is beyond the {_TIME_CAP_S:g} s the design resolves for "
                f"{what}")
        return lo
    return float(brentq(g, lo, hi, xtol=1e-10, rtol=1e-10))
