"""Safety limits (SI) with finite, conservative defaults, and overflow-safe, direction-preserving saturation.

``TwistLimits``: camera linear speed ``v_max`` (m/s) and angular rate ``w_max`` (rad/s), the deceleration used for
a smooth halt (m/s^2, rad/s^2) and the measurement timeout (s). ``JointLimits``: joint position bounds with a
margin and joint speed bounds, normally built from a robot model (``JointLimits.from_chain``).

Numerics. Norms are ``sqrt(x0^2 + x1^2 + x2^2)`` (bit-identical to ``np.linalg.norm(x, axis=-1)``) except where the
squares overflow (entries above ~1e154): such a row is rescaled by its largest entry first, so a finite 1e300
command saturates to the limit in its own direction instead of to zero or NaN. A saturated vector is scaled to
``limit * (1 - 8 eps)``: its norm is then ``<= limit`` however it is recomputed (every rounding error of a 3-vector
norm is below ``4 eps``), not ``limit`` plus one ulp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_range
from harvest_servo.stages.records import Status

EPS = float(np.finfo(float).eps)
SHRINK = 1.0 - 8.0 * EPS  # a saturated norm lands at limit * SHRINK <= limit after any rounding


@dataclass(frozen=True)
class TwistLimits:
    """Limits on a camera twist command. Defaults suit a harvesting arm near fruit (0.5 m/s, 1 rad/s); every
    limit must be finite (an unlimited robot is not a safe default)."""

    v_max: float = 0.5  # m/s, on ||v||
    w_max: float = 1.0  # rad/s, on ||w||
    v_decel: float = 2.0  # m/s^2, smooth halt
    w_decel: float = 4.0  # rad/s^2, smooth halt
    timeout_s: float = 0.5  # a measurement older than this is stale

    def __post_init__(self) -> None:
        require_range("v_max", self.v_max, 0.0, 100.0, lo_open=True)
        require_range("w_max", self.w_max, 0.0, 100.0, lo_open=True)
        require_range("v_decel", self.v_decel, 0.0, 1e4, lo_open=True)
        require_range("w_decel", self.w_decel, 0.0, 1e4, lo_open=True)
        require_range("timeout_s", self.timeout_s, 0.0, 3600.0, lo_open=True)


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Joint position bounds ``[q_min + margin, q_max - margin]`` (rad or m) and speed bounds
    ``|qdot| <= qdot_max`` (rad/s or m/s, each in ``[1e-9, 1e4]``)."""

    q_min: np.ndarray
    q_max: np.ndarray
    qdot_max: np.ndarray
    margin: float = 0.0

    def __post_init__(self) -> None:
        q_min = np.asarray(self.q_min, float)
        q_max = np.asarray(self.q_max, float)
        qd = np.asarray(self.qdot_max, float)
        if q_min.shape != q_max.shape or q_min.shape != qd.shape or q_min.ndim != 1:
            raise InvalidParameterError("q_min, q_max and qdot_max must be 1-D arrays of equal length")
        require_range("margin", self.margin, 0.0, math.pi)
        if not (np.all(np.isfinite(q_min)) and np.all(np.isfinite(q_max))):
            raise InvalidParameterError("joint position limits q_min, q_max must be finite")
        if not (np.all(np.isfinite(qd)) and np.all(qd >= 1e-9) and np.all(qd <= 1e4)):
            raise InvalidParameterError(f"qdot_max = {qd.tolist()} must be finite and in [1e-9, 1e4] for every joint")
        if np.any(q_min + self.margin >= q_max - self.margin):
            raise InvalidParameterError("q_min + margin must be < q_max - margin for every joint")
        object.__setattr__(self, "q_min", q_min)
        object.__setattr__(self, "q_max", q_max)
        object.__setattr__(self, "qdot_max", qd)

    @staticmethod
    def from_chain(chain: object, margin: float = 0.0) -> JointLimits:
        """From any robot model with ``q_min``, ``q_max`` and ``qdot_max`` arrays."""
        return JointLimits(np.asarray(chain.q_min), np.asarray(chain.q_max),  # type: ignore[attr-defined]
                           np.asarray(chain.qdot_max), margin)  # type: ignore[attr-defined]


def limit_twist(v: np.ndarray, w: np.ndarray, limits: TwistLimits, status: int) -> tuple[np.ndarray, np.ndarray, int]:
    """One robot's camera twist ``(v, w)`` made finite and within ``limits``: a non-finite twist -> zero and
    ``NON_FINITE``; a norm over its limit scaled down (direction preserved) and ``status`` -> ``SATURATED`` when it
    was ``OK``. Returns ``(v, w, status)``."""
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(w))):
        return np.zeros(3), np.zeros(3), int(Status.NON_FINITE)
    nv, nw = float(np.linalg.norm(v)), float(np.linalg.norm(w))
    sat = False
    if nv > limits.v_max:
        v = v * (limits.v_max * (1 - 1e-12) / nv)
        sat = True
    if nw > limits.w_max:
        w = w * (limits.w_max * (1 - 1e-12) / nw)
        sat = True
    if sat and status == int(Status.OK):
        status = int(Status.SATURATED)
    return v, w, status


def row_norms(x: np.ndarray) -> np.ndarray:
    """Euclidean norms along the last axis, overflow-safe.

    Equal to ``np.linalg.norm(x, axis=-1)`` wherever the squares do not overflow; a row of finite entries whose
    squares overflow is recomputed as ``m ||x / m||`` with ``m`` its largest ``|entry|`` (``inf`` only if the norm
    itself exceeds the largest double). A row holding NaN gives NaN, one holding inf (and no NaN) gives inf."""
    x = np.asarray(x, float)
    with np.errstate(over="ignore", invalid="ignore"):
        n = np.sqrt(np.sum(x * x, axis=-1))
        big = np.isinf(n)
        if np.any(big):
            big &= np.all(np.isfinite(x), axis=-1)
            if np.any(big):
                xb = x[big]
                m = np.max(np.abs(xb), axis=-1)
                u = xb / m[..., None]
                n[big] = m * np.sqrt(np.sum(u * u, axis=-1))
    return n


def saturate_norm(x: np.ndarray, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """Scale rows of ``x`` (..., n) whose norm exceeds ``limit`` down to ``limit * SHRINK`` (direction preserved).

    Overflow-safe: a finite row with entries up to the largest double saturates along its own direction. Rows
    holding NaN or inf are returned unchanged and unflagged (the safety stage zeroes them first). Returns the
    (possibly same) array and a boolean mask of the rows that were scaled."""
    x = np.asarray(x, float)
    with np.errstate(over="ignore", invalid="ignore"):
        n = np.sqrt(np.sum(x * x, axis=-1))
        over = n > limit
        if not np.any(over):
            return x, over
        over &= np.all(np.isfinite(x), axis=-1)
        scale = np.where(over, limit * SHRINK / np.where(over, n, 1.0), 1.0)
        y = x * scale[..., None]
        huge = over & np.isinf(n)
        if np.any(huge):
            xb = x[huge]
            u = xb / np.max(np.abs(xb), axis=-1)[..., None]  # entries in [-1, 1], norm in [1, sqrt(n)]
            y[huge] = u * (limit * SHRINK / np.sqrt(np.sum(u * u, axis=-1)))[..., None]
    return y, over


def scale_joint_rates(qdot: np.ndarray, qdot_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Uniform scaling per row ``s qdot`` with ``s = min(1, min_i qdot_max_i / |qdot_i|)`` (direction preserved),
    overflow-safe (``|qdot|`` up to the largest double), the result strictly within ``qdot_max``.

    ``qdot`` (..., n) finite; returns the scaled rates and a boolean mask (...) of the rows that were scaled."""
    qdot = np.asarray(qdot, float)
    if qdot.size == 0:
        return qdot, np.zeros(qdot.shape[:-1], bool)
    with np.errstate(over="ignore"):
        ratio = np.max(np.abs(qdot) / qdot_max, axis=-1)
        over = ratio > 1.0
        if not np.any(over):
            return qdot, over
        q = qdot
        huge = np.isinf(ratio)
        if np.any(huge):  # |qdot| / qdot_max overflowed: divide by the largest |qdot_i| first
            m = np.max(np.abs(qdot), axis=-1, keepdims=True)
            q = np.where(huge[..., None], qdot / np.where(huge[..., None], m, 1.0), qdot)
            ratio = np.max(np.abs(q) / qdot_max, axis=-1)
        scale = np.where(over, SHRINK / np.where(over, ratio, 1.0), 1.0)
        out = np.clip(q * scale[..., None], -qdot_max, qdot_max)
    return out, over
