"""Safety limits (SI) with finite, conservative defaults, and direction-preserving saturation.

``TwistLimits``: camera linear speed ``v_max`` (m/s) and angular rate ``w_max`` (rad/s), the deceleration used for
a smooth halt (m/s^2, rad/s^2) and the measurement timeout (s). ``JointLimits``: joint position bounds with a
margin and joint speed bounds, normally built from a robot model (``JointLimits.from_chain``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_range


@dataclass(frozen=True)
class TwistLimits:
    """Limits on a camera twist command. Defaults suit a harvesting arm near fruit (0.5 m/s, 1 rad/s)."""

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
    """Joint position bounds ``[q_min + margin, q_max - margin]`` and speed bounds ``|qdot| <= qdot_max``."""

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
            raise InvalidParameterError("joint position limits must be finite")
        if not (np.all(np.isfinite(qd)) and np.all(qd > 0)):
            raise InvalidParameterError("qdot_max must be finite and > 0 for every joint; valid range (0, inf)")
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


def saturate_norm(x: np.ndarray, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """Scale rows of ``x`` (..., n) whose norm exceeds ``limit`` down to it (direction preserved).

    Returns the scaled array and a boolean mask of the rows that were scaled."""
    x = np.asarray(x, float)
    n = np.linalg.norm(x, axis=-1)
    over = n > limit
    if not np.any(over):
        return x, over
    scale = np.where(over, limit / np.where(over, n, 1.0), 1.0)
    return x * scale[..., None], over


def scale_joint_rates(qdot: np.ndarray, qdot_max: np.ndarray) -> tuple[np.ndarray, bool]:
    """Uniform scaling ``s qdot`` with ``s = min(1, min_i qdot_max_i / |qdot_i|)`` (direction preserved)."""
    qdot = np.asarray(qdot, float)
    ratio = np.max(np.abs(qdot) / qdot_max) if qdot.size else 0.0
    if ratio <= 1.0:
        return qdot, False
    return qdot / ratio, True
