"""Rigid transforms: the one SE(3) type of the library, its exponential, and the twist transform of Mehta et al.
2016, eq. (8).

A pose ``SE3(R, t)`` of frame B expressed in frame A maps B-coordinates to A-coordinates: ``x_A = R x_B + t``
(we write it ``A_T_B``). Composition ``A_T_B @ B_T_C = A_T_C``. Twists are ``[v, w]`` (linear first), each
expressed in its own body frame (see :class:`harvest_servo.geometry.twist.Twist` for the frame-tagged type).
Every operation is batched over leading dimensions (``R (..., 3, 3)``, ``t (..., 3)``); the batch simulator
holds one ``SE3`` for all its trials.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest_servo.errors import InvalidParameterError
from harvest_servo.geometry.so3 import exp_so3, is_rotation, log_so3, sinc, skew


@dataclass(frozen=True, eq=False)
class SE3:
    """SE3 of a child frame in a parent frame: ``x_parent = R @ x_child + t`` (metres). Batched."""

    R: np.ndarray
    t: np.ndarray

    @staticmethod
    def identity(batch: int | None = None) -> SE3:
        if batch is None:
            return SE3(np.eye(3), np.zeros(3))
        return SE3(np.repeat(np.eye(3)[None], batch, 0), np.zeros((batch, 3)))

    @staticmethod
    def checked(R: object, t: object, name: str = "pose") -> SE3:
        """Validated single pose: ``R`` a rotation matrix, ``t`` a finite 3-vector (m)."""
        R = np.asarray(R, float)
        t = np.asarray(t, float)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)) or not is_rotation(R, tol=1e-6):
            raise InvalidParameterError(f"{name}.R must be a 3x3 rotation matrix (R R^T = I, det R = +1)")
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise InvalidParameterError(f"{name}.t must be a finite 3-vector (metres)")
        return SE3(R, t)

    @staticmethod
    def from_matrix(T: object) -> SE3:
        T = np.asarray(T, float)
        if T.shape[-2:] != (4, 4):
            raise InvalidParameterError(f"a homogeneous transform must have shape (..., 4, 4); got {T.shape}")
        return SE3(T[..., :3, :3].copy(), T[..., :3, 3].copy())

    @staticmethod
    def from_translation(t: object) -> SE3:
        t = np.asarray(t, float)
        return SE3(np.broadcast_to(np.eye(3), (*t.shape[:-1], 3, 3)).copy(), t.copy())

    @staticmethod
    def exp(xi: object) -> SE3:
        """Exponential of the twist coordinates ``xi = [rho, phi]`` (linear first): the pose reached by holding
        the body twist ``xi`` for one unit of time from the identity."""
        xi = np.asarray(xi, float)
        R, t = integrate_body_twist(np.broadcast_to(np.eye(3), (*xi.shape[:-1], 3, 3)),
                                    np.zeros((*xi.shape[:-1], 3)), xi[..., :3], xi[..., 3:], 1.0)
        return SE3(R, t)

    def log(self) -> np.ndarray:
        """Twist coordinates ``[rho, phi]`` with ``SE3.exp(self.log()) == self`` (single poses)."""
        phi = log_so3(self.R)
        th = float(np.linalg.norm(phi))
        K = skew(phi)
        if th < 1e-8:
            V_inv = np.eye(3) - 0.5 * K
        else:
            half = th / 2.0
            V_inv = np.eye(3) - 0.5 * K + (1.0 - half * np.cos(half) / np.sin(half)) / th**2 * (K @ K)
        return np.concatenate([V_inv @ self.t, phi])

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return tuple(np.shape(self.t)[:-1])

    def __getitem__(self, idx: object) -> SE3:
        return SE3(self.R[idx], self.t[idx])

    def inverse(self) -> SE3:
        Rt = np.swapaxes(self.R, -1, -2)
        if np.ndim(self.R) == 2:
            return SE3(Rt, -Rt @ self.t)
        return SE3(Rt, -np.einsum("...ij,...j->...i", Rt, self.t))

    def compose(self, other: SE3) -> SE3:
        """``self @ other``: pose of other's child in self's parent."""
        if np.ndim(self.R) == 2 and np.ndim(other.t) == 1:
            return SE3(self.R @ other.R, self.R @ other.t + self.t)
        return SE3(self.R @ other.R, np.einsum("...ij,...j->...i", self.R, other.t) + self.t)

    def __matmul__(self, other: SE3) -> SE3:
        return self.compose(other)

    def apply(self, x: object) -> np.ndarray:
        """Map points (``(..., 3)``) from the child to the parent frame."""
        x = np.asarray(x, float)
        if np.ndim(self.R) == 2:
            return x @ self.R.T + self.t
        return np.einsum("...ij,...j->...i", self.R, x) + self.t

    def apply_inverse(self, x: object) -> np.ndarray:
        """Map points (``(..., 3)``) from the parent to the child frame: ``R^T (x - t)``."""
        d = np.asarray(x, float) - self.t
        if np.ndim(self.R) == 2:
            return d @ self.R
        return np.einsum("...ji,...j->...i", self.R, d)

    def rotate(self, v: object) -> np.ndarray:
        """Rotate free vectors (``(..., 3)``) from the child to the parent frame (no translation)."""
        v = np.asarray(v, float)
        if np.ndim(self.R) == 2:
            return v @ self.R.T
        return np.einsum("...ij,...j->...i", self.R, v)

    def adjoint(self) -> np.ndarray:
        """``Ad(A_T_B)`` (6x6, linear rows first): maps a twist expressed in B to the same motion expressed in A,
        ``[v_A; w_A] = [[R, [t]x R], [0, R]] [v_B; w_B]``. Equals the seed's (8) for ``A_T_B = cam_T_ee``."""
        return twist_transform(self.R, self.t)

    def matrix(self) -> np.ndarray:
        T = np.zeros((*self.batch_shape, 4, 4))
        T[..., :3, :3] = self.R
        T[..., :3, 3] = self.t
        T[..., 3, 3] = 1.0
        return T

    def integrate(self, v: object, w: object, dt: float) -> SE3:
        """The pose after holding the body twist ``[v, w]`` (this frame, m/s and rad/s) for ``dt`` s (exact)."""
        R, t = integrate_body_twist(self.R, self.t, v, w, dt)
        return SE3(R, t)

    def distance_to(self, other: SE3) -> tuple[np.ndarray, np.ndarray]:
        """Translation distance (m) and rotation angle (rad) between two poses."""
        d = np.linalg.norm(np.asarray(self.t) - np.asarray(other.t), axis=-1)
        rel = np.swapaxes(self.R, -1, -2) @ other.R
        ang = np.linalg.norm(log_so3(rel), axis=-1)
        return d, ang

    def __repr__(self) -> str:
        return f"SE3(R={np.round(self.R, 6).tolist()}, t={np.round(self.t, 6).tolist()})"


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
    ``K^2 = phi phi^T - th^2 I`` (no 3x3 products needed). Our own code: measured faster than generic
    matrix exponentials for the batch simulator.
    """
    phi = np.asarray(w, float) * dt
    rho = np.asarray(v, float) * dt
    phi, rho = np.broadcast_arrays(phi, rho)
    p0, p1, p2 = phi[..., 0], phi[..., 1], phi[..., 2]
    r0, r1, r2 = rho[..., 0], rho[..., 1], rho[..., 2]
    th2 = (p0 * p0 + p1 * p1) + p2 * p2
    th = np.sqrt(th2)
    A = sinc(th)
    Bc = 0.5 * sinc(th / 2.0) ** 2
    small = th < 1e-3
    C = np.where(small, 1.0 / 6.0 - th2 / 120.0, (th - np.sin(th)) / np.where(small, 1.0, th) ** 3)
    diag = 1.0 - Bc * th2
    b01, b02, b12 = Bc * (p0 * p1), Bc * (p0 * p2), Bc * (p1 * p2)
    Ap0, Ap1, Ap2 = A * p0, A * p1, A * p2
    dR = np.empty((*p0.shape, 3, 3))
    dR[..., 0, 0] = Bc * (p0 * p0) + diag
    dR[..., 1, 1] = Bc * (p1 * p1) + diag
    dR[..., 2, 2] = Bc * (p2 * p2) + diag
    dR[..., 0, 1] = b01 - Ap2
    dR[..., 0, 2] = b02 + Ap1
    dR[..., 1, 0] = b01 + Ap2
    dR[..., 1, 2] = b12 - Ap0
    dR[..., 2, 0] = b02 - Ap1
    dR[..., 2, 1] = b12 + Ap0
    pr = (p0 * r0 + p1 * r1) + p2 * r2
    db = np.empty((*p0.shape, 3))
    db[..., 0] = (r0 + Bc * (p1 * r2 - p2 * r1)) + C * (p0 * pr - th2 * r0)
    db[..., 1] = (r1 + Bc * (p2 * r0 - p0 * r2)) + C * (p1 * pr - th2 * r1)
    db[..., 2] = (r2 + Bc * (p0 * r1 - p1 * r0)) + C * (p2 * pr - th2 * r2)
    t_new = t + np.einsum("...ij,...j->...i", R, db)
    return R @ dR, t_new


__all__ = ["SE3", "exp_so3", "integrate_body_twist", "inverse_twist_transform", "twist_transform"]
