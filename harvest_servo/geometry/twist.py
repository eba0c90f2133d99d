"""A frame-tagged twist: linear and angular velocity of a body, expressed in a named frame.

``Twist(v, w, frame)``: ``v`` (m/s) is the velocity of the origin of ``frame`` and ``w`` (rad/s) the angular
velocity, both in ``frame`` coordinates (a body twist when ``frame`` is the moving body's own frame, e.g. the
camera twist ``[v_c, w_c]`` of Mehta 2016 (12), (20), (23)). Batched over leading dimensions. Changing the frame
of a rigidly attached body uses the adjoint of the seed's (8): ``xi_A = Ad(A_T_B) xi_B``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest_servo.errors import InvalidParameterError
from harvest_servo.geometry.se3 import SE3


@dataclass(frozen=True, eq=False)
class Twist:
    """``v`` (..., 3) m/s, ``w`` (..., 3) rad/s, both in ``frame``."""

    v: np.ndarray
    w: np.ndarray
    frame: str

    @staticmethod
    def zero(frame: str, batch: int | None = None) -> Twist:
        shape = (3,) if batch is None else (batch, 3)
        return Twist(np.zeros(shape), np.zeros(shape), frame)

    @staticmethod
    def from_vector(xi: object, frame: str) -> Twist:
        xi = np.asarray(xi, float)
        if xi.shape[-1] != 6:
            raise InvalidParameterError(f"a twist vector must have 6 entries [v, w]; got shape {xi.shape}")
        return Twist(xi[..., :3].copy(), xi[..., 3:].copy(), frame)

    def vector(self) -> np.ndarray:
        """``[v, w]`` (..., 6)."""
        return np.concatenate([self.v, self.w], -1)

    def is_finite(self) -> np.ndarray:
        return np.all(np.isfinite(self.v), axis=-1) & np.all(np.isfinite(self.w), axis=-1)

    def norms(self) -> tuple[np.ndarray, np.ndarray]:
        """``||v||`` (m/s) and ``||w||`` (rad/s)."""
        return np.linalg.norm(self.v, axis=-1), np.linalg.norm(self.w, axis=-1)

    def expressed_in(self, frame: str, pose: SE3) -> Twist:
        """The same rigid-body motion as a twist of ``frame``, rigidly attached to this twist's frame, with
        ``pose = frame_T_self.frame`` (``Ad(pose)`` applied, the seed's (8))."""
        xi = np.einsum("...ij,...j->...i", pose.adjoint(), self.vector())
        return Twist(xi[..., :3], xi[..., 3:], frame)

    def rotated_into(self, frame: str, R: np.ndarray) -> Twist:
        """The same vectors with coordinates in ``frame`` (``R = frame_R_self.frame``), without moving the
        reference point: used to express a tool twist in the base frame for a geometric Jacobian."""
        R = np.asarray(R, float)
        return Twist(np.einsum("...ij,...j->...i", R, self.v), np.einsum("...ij,...j->...i", R, self.w), frame)

    def __neg__(self) -> Twist:
        return Twist(-self.v, -self.w, self.frame)

    def __add__(self, other: Twist) -> Twist:
        if other.frame != self.frame:
            raise InvalidParameterError(f"cannot add a twist in frame {other.frame!r} to one in {self.frame!r}")
        return Twist(self.v + other.v, self.w + other.w, self.frame)

    def scaled(self, s: float | np.ndarray) -> Twist:
        s = np.asarray(s, float)[..., None] if np.ndim(s) else float(s)
        return Twist(self.v * s, self.w * s, self.frame)

    def __repr__(self) -> str:
        return f"Twist(v={np.round(self.v, 6).tolist()}, w={np.round(self.w, 6).tolist()}, frame={self.frame!r})"
