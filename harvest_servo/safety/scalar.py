"""The safety rules of :class:`~harvest_servo.safety.stage.SafetyStage` for one robot, on plain Python floats.

Same rules, same order, same numbers (to rounding; a hypothesis test checks 1e-9 agreement): non-finite twist ->
zero and ``NON_FINITE``; stale measurement (``t - stamp_s > timeout_s``, a NaN stamp is never stale) -> the previous
safe twist decelerated by ``v_decel dt`` / ``w_decel dt`` along its direction and ``STALE`` (``HALTED`` kept);
``||v|| <= v_max``, ``||w|| <= w_max`` with the direction preserved, overflow-safe, ``SATURATED`` where the
controller said ``OK``. The fast path of :class:`~harvest_servo.control.citrus_servo.CitrusServo` (no numpy per
tick). Twists are camera twists ``(v, w)`` in m/s and rad/s, camera frame (the seed's (12), (20), (23)).
"""

from __future__ import annotations

import math

from harvest_servo.safety.limits import EPS, SHRINK, TwistLimits
from harvest_servo.stages.records import Status

Vec3 = tuple[float, float, float]

_OK, _SAT, _HALTED = int(Status.OK), int(Status.SATURATED), int(Status.HALTED)
_STALE, _NON_FINITE = int(Status.STALE), int(Status.NON_FINITE)
_isfinite = math.isfinite
_sqrt = math.sqrt


def norm3(x: float, y: float, z: float) -> float:
    """``||(x, y, z)||``, overflow-safe (bit-identical to numpy's ``sqrt((x^2 + y^2) + z^2)`` where no square
    overflows). ``inf`` when an entry is infinite, NaN when one is NaN."""
    n = _sqrt((x * x + y * y) + z * z)
    if n == math.inf and _isfinite(x) and _isfinite(y) and _isfinite(z):
        m = max(abs(x), abs(y), abs(z))
        a, b, c = x / m, y / m, z / m
        n = m * _sqrt((a * a + b * b) + c * c)
    return n


def saturate3(x: float, y: float, z: float, limit: float) -> tuple[Vec3, bool]:
    """Finite ``(x, y, z)`` scaled to ``limit * SHRINK`` when its norm exceeds ``limit`` (direction preserved)."""
    n = _sqrt((x * x + y * y) + z * z)
    if not n > limit:
        return (x, y, z), False
    if n == math.inf:  # squares overflowed: scale by the largest entry first
        m = max(abs(x), abs(y), abs(z))
        a, b, c = x / m, y / m, z / m
        s = limit * SHRINK / _sqrt((a * a + b * b) + c * c)
        return (a * s, b * s, c * s), True
    s = limit * SHRINK / n
    return (x * s, y * s, z * s), True


def decelerate3(x: float, y: float, z: float, step: float) -> Vec3:
    """Norm reduced by ``step`` (not below zero), direction preserved; as
    :func:`harvest_servo.safety.stage.decelerate` (the realised change never exceeds ``step``)."""
    n = _sqrt((x * x + y * y) + z * z)
    s = max(step * SHRINK - 4.0 * EPS * n, 0.0)
    if not n > s:
        return (0.0, 0.0, 0.0)
    k = (n - s) / n
    return (x * k, y * k, z * k)


class ScalarSafety:
    """Stateful scalar safety stage for one robot (the previous safe twist is the state of the smooth halt)."""

    def __init__(self, limits: TwistLimits | None = None) -> None:
        self.limits = limits or TwistLimits()
        self.reset()

    def reset(self) -> None:
        self._last_v: Vec3 = (0.0, 0.0, 0.0)
        self._last_w: Vec3 = (0.0, 0.0, 0.0)

    def filter(self, v: Vec3, w: Vec3, status: int, stamp_s: float, t: float, dt: float,
               pose_finite: bool = True) -> tuple[Vec3, Vec3, int]:
        """One tick: ``(v, w, status)`` of the controller -> the safe ``(v, w, status)``.

        ``stamp_s``: capture time (s) of the newest measurement (NaN before any); ``pose_finite``: whether the
        robot state used by the controller was finite."""
        lim = self.limits
        bad = not (pose_finite and _isfinite(v[0]) and _isfinite(v[1]) and _isfinite(v[2])
                   and _isfinite(w[0]) and _isfinite(w[1]) and _isfinite(w[2]))
        if _isfinite(stamp_s) and t - stamp_s > lim.timeout_s:
            lv, lw = self._last_v, self._last_w
            v = decelerate3(lv[0], lv[1], lv[2], lim.v_decel * dt)
            w = decelerate3(lw[0], lw[1], lw[2], lim.w_decel * dt)
            if status != _HALTED:
                status = _STALE
        if bad:
            v = w = (0.0, 0.0, 0.0)
        v, sat_v = saturate3(v[0], v[1], v[2], lim.v_max)
        w, sat_w = saturate3(w[0], w[1], w[2], lim.w_max)
        if status == _OK and (sat_v or sat_w):
            status = _SAT
        if bad:
            status = _NON_FINITE
        self._last_v, self._last_w = v, w
        return v, w, status
