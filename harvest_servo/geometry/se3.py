"""Rigid transforms and the twist transform of Mehta et al. 2016, eq. (8).

A pose ``(R, t)`` of frame B expressed in frame A maps B-coordinates to A-coordinates: ``x_A = R x_B + t``.
Twists are ``[v, w]`` (linear first), each expressed in its own body frame.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from harvest_servo.errors import InvalidParameterError
from harvest_servo.geometry.so3 import is_rotation, sinc, skew


class Pose(NamedTuple):
    """Pose of a child frame in a parent frame: ``x_parent = R @ x_child + t`` (metres)."""

    R: np.ndarray
    t: np.ndarray

    @staticmethod
    def identity() -> Pose:
        return Pose(np.eye(3), np.zeros(3))

    @staticmethod
    def checked(R: np.ndarray, t: np.ndarray, name: str = "pose") -> Pose:
        R = np.asarray(R, float)
        t = np.asarray(t, float)
        if R.shape != (3, 3) or not is_rotation(R, tol=1e-6):
            raise InvalidParameterError(f"{name}.R must be a 3x3 rotation matrix (R R^T = I, det R = +1)")
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise InvalidParameterError(f"{name}.t must be a finite 3-vector (metres)")
        return Pose(R, t)

    def inverse(self) -> Pose:
        return Pose(self.R.T, -self.R.T @ self.t)

    def compose(self, other: Pose) -> Pose:
        """``self * other``: pose of other's child in self's parent."""
        return Pose(self.R @ other.R, self.R @ other.t + self.t)

    def apply(self, x: np.ndarray) -> np.ndarray:
        """Map points (``(..., 3)``) from the child to the parent frame."""
        return np.asarray(x, float) @ self.R.T + self.t

    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.R
        T[:3, 3] = self.t
        return T


def twist_transform(R_e: np.ndarray, t_e: np.ndarray) -> np.ndarray:
    """Mehta 2016 eq. (8): the 6x6 matrix mapping the end-effector twist ``[v_r, w_r]`` to the camera twist.

    ``[v_c; w_c] = [[R_e, [t_e]x R_e], [0, R_e]] [v_r; w_r]``

    ``R_e, t_e`` are the pose of the end-effector frame expressed in the camera-in-hand frame (the constant
    hand-eye calibration, ``x_cam = R_e x_ee + t_e``); both twists are expressed in their own frames.
    This is the adjoint ``Ad(cam_T_ee)``.
    """
    R_e = np.asarray(R_e, float)
    t_e = np.asarray(t_e, float)
    W = np.zeros((*R_e.shape[:-2], 6, 6))
    W[..., :3, :3] = R_e
    W[..., :3, 3:] = skew(t_e) @ R_e
    W[..., 3:, 3:] = R_e
    return W


def inverse_twist_transform(R_e: np.ndarray, t_e: np.ndarray) -> np.ndarray:
    """Inverse of (8): camera twist -> end-effector twist (``Ad(ee_T_cam)``)."""
    R_e = np.asarray(R_e, float)
    t_e = np.asarray(t_e, float)
    Rt = np.swapaxes(R_e, -1, -2)
    W = np.zeros((*R_e.shape[:-2], 6, 6))
    W[..., :3, :3] = Rt
    W[..., :3, 3:] = -Rt @ skew(t_e)
    W[..., 3:, 3:] = Rt
    return W


def integrate_body_twist(R: np.ndarray, t: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Exact pose after holding the body twist ``[v, w]`` (body frame, m/s and rad/s) for ``dt`` seconds.

    ``(R, t)`` is the pose of the body in the world; batched over a leading dimension. Uses the SE(3)
    exponential, so a constant twist held over a controller period is integrated without error:
    ``dR = I + A K + B K^2`` and ``dt_body = (I + B K + C K^2) rho`` with ``K = [phi]x``, ``phi = w dt``,
    ``rho = v dt``, ``A = sin th / th``, ``B = (1 - cos th)/th^2``, ``C = (th - sin th)/th^3``, using
    ``K^2 = phi phi^T - th^2 I`` (no 3x3 products needed).
    """
    phi = np.asarray(w, float) * dt
    rho = np.asarray(v, float) * dt
    th2 = np.sum(phi * phi, axis=-1)
    th = np.sqrt(th2)
    A = sinc(th)
    Bc = 0.5 * sinc(th / 2.0) ** 2
    small = th < 1e-3
    C = np.where(small, 1.0 / 6.0 - th2 / 120.0, (th - np.sin(th)) / np.where(small, 1.0, th) ** 3)
    px, py, pz = phi[..., 0], phi[..., 1], phi[..., 2]
    dR = Bc[..., None, None] * (phi[..., :, None] * phi[..., None, :])
    diag = 1.0 - Bc * th2
    dR[..., 0, 0] += diag
    dR[..., 1, 1] += diag
    dR[..., 2, 2] += diag
    dR[..., 0, 1] -= A * pz
    dR[..., 0, 2] += A * py
    dR[..., 1, 0] += A * pz
    dR[..., 1, 2] -= A * px
    dR[..., 2, 0] -= A * py
    dR[..., 2, 1] += A * px
    cr = np.stack([py * rho[..., 2] - pz * rho[..., 1], pz * rho[..., 0] - px * rho[..., 2],
                   px * rho[..., 1] - py * rho[..., 0]], -1)
    pr = np.sum(phi * rho, axis=-1)
    dt_body = rho + Bc[..., None] * cr + C[..., None] * (phi * pr[..., None] - th2[..., None] * rho)
    t_new = t + np.einsum("...ij,...j->...i", R, dt_body)
    return R @ dR, t_new

