"""Acceleration limits: per tick the command changes by at most ``a_max dt``, along the direction of the change.

Rule (both seeds command velocities only, Mehta 2016 (12), (20), (23) camera twists and Wang's joint rates; neither
bounds their change: this is MoveIt Servo's ``AccelerationLimitedPlugin`` idea as a plain limiter). With ``x_prev``
the previous *safe* command and ``x`` the new one, the change ``d = x - x_prev`` is scaled uniformly,

* twist: ``||d_v|| <= a_v dt`` (m/s^2) and ``||d_w|| <= a_w dt`` (rad/s^2), each 3-vector on its own;
* joints: ``|d_i| <= qddot_max_i dt`` (rad/s^2 or m/s^2) for every joint, one scale for the whole row,

so the output ``x_prev + s d`` (``0 < s <= 1``) lies on the segment from ``x_prev`` to ``x``: when both are within
the speed limits so is the output (the limits are convex). A limited row is flagged (status ``ACCELERATION_LIMIT``
in the safety stage). The realised change is ``<= a_max dt`` after rounding (the step is shrunk by ``SHRINK``, see
:mod:`harvest_servo.safety.limits`). The safety stage's halts (non-finite input, a singularity or a collision at
its hard stop) are *not* acceleration-limited: a halt is immediate, as in MoveIt Servo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_range
from harvest_servo.safety.limits import SHRINK


@dataclass(frozen=True)
class TwistAccelerationLimits:
    """Bounds on the change of a camera twist: ``v_m_s2`` (m/s^2, on ``||dv/dt||``), ``w_rad_s2`` (rad/s^2)."""

    v_m_s2: float = 2.0
    w_rad_s2: float = 4.0

    def __post_init__(self) -> None:
        require_range("v_m_s2", self.v_m_s2, 0.0, 1e4, lo_open=True)
        require_range("w_rad_s2", self.w_rad_s2, 0.0, 1e4, lo_open=True)


@dataclass(frozen=True, eq=False)
class JointAccelerationLimits:
    """Bounds on the change of joint rates, ``|dqdot_i / dt| <= qddot_max_i`` (rad/s^2 or m/s^2, each in
    ``[1e-9, 1e6]``)."""

    qddot_max: np.ndarray

    def __post_init__(self) -> None:
        a = np.asarray(self.qddot_max, float)
        if a.ndim != 1 or a.size == 0:
            raise InvalidParameterError(f"qddot_max must be a non-empty 1-D array, got shape {a.shape}")
        if not (np.all(np.isfinite(a)) and np.all(a >= 1e-9) and np.all(a <= 1e6)):
            raise InvalidParameterError(f"qddot_max = {a.tolist()} must be finite and in [1e-9, 1e6] per joint")
        object.__setattr__(self, "qddot_max", a)


def limit_change_norm(prev: np.ndarray, target: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``target`` (B, 3) moved from ``prev`` by at most ``step`` in norm (direction of the change kept).

    Both finite. Returns the limited rows and the mask of the rows that were limited."""
    prev = np.asarray(prev, float)
    target = np.asarray(target, float)
    d = target - prev
    with np.errstate(over="ignore"):
        n = np.sqrt(np.sum(d * d, axis=-1))
    over = n > step
    if not np.any(over):
        return target, over
    s = np.where(over, step * SHRINK / np.where(over, n, 1.0), 1.0)
    return np.where(over[..., None], prev + d * s[..., None], target), over


def limit_change_joints(prev: np.ndarray, target: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``target`` (B, n) moved from ``prev`` by ``s d`` with one ``s`` per row such that
    ``|s d_i| <= step_i`` (direction of the change kept). Both finite. Returns the rows and the limited mask."""
    prev = np.asarray(prev, float)
    target = np.asarray(target, float)
    d = target - prev
    with np.errstate(over="ignore"):
        ratio = np.max(np.abs(d) / step, axis=-1)
    over = ratio > 1.0
    if not np.any(over):
        return target, over
    s = np.where(over, SHRINK / np.where(over, ratio, 1.0), 1.0)
    out = prev + np.clip(d * s[..., None], -step, step)
    return np.where(over[..., None], out, target), over
