"""Rotations: skew matrices, the exponential/logarithm maps and the unnormalised sinc.

All functions accept a leading batch dimension (``(..., 3)`` vectors, ``(..., 3, 3)`` matrices).
Convention: ``R`` maps vectors from the rotated (child) frame to the parent frame; ``exp_so3(w)`` is the
rotation by angle ``|w|`` about ``w/|w|`` (right-hand rule).
"""

from __future__ import annotations

import numpy as np


def sinc(x: np.ndarray | float) -> np.ndarray:
    """Unnormalised sinc, ``sin(x)/x`` with ``sinc(0) = 1`` (the seed's sinc in (11))."""
    x = np.asarray(x, dtype=float)
    return np.sinc(x / np.pi)


def skew(v: np.ndarray) -> np.ndarray:
    """``[v]_x``: the skew-symmetric matrix with ``skew(a) @ b == cross(a, b)``. Shape ``(..., 3, 3)``."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)],
        -2,
    )


def exp_so3(w: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: rotation matrix of the rotation vector ``w`` (angle-axis ``theta * u``)."""
    w = np.asarray(w, dtype=float)
    th = np.linalg.norm(w, axis=-1)[..., None, None]
    K = skew(w)
    a = sinc(th)
    # (1 - cos th)/th^2, stable near 0
    b = 0.5 * sinc(th / 2.0) ** 2
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + a * K + b * (K @ K)


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector ``theta * u`` (``0 <= theta <= pi``) of a rotation matrix."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R, axis1=-2, axis2=-1)
    cos = np.clip((tr - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(cos)
    vee = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    s = sinc(th)[..., None]
    out = vee / (2.0 * np.where(s > 1e-6, s, 1.0))
    # near pi: use the symmetric part
    near_pi = th > np.pi - 1e-3
    if np.any(near_pi):
        Rn = R[near_pi] if R.ndim > 2 else R[None]
        outs = []
        for Ri, thi in zip(Rn, np.atleast_1d(th[near_pi] if R.ndim > 2 else th), strict=True):
            B = (Ri + Ri.T) / 2.0 - np.cos(thi) * np.eye(3)
            k = int(np.argmax(np.diag(B)))
            u = B[:, k] / max(float(np.linalg.norm(B[:, k])), 1e-300)
            vee_i = np.array([Ri[2, 1] - Ri[1, 2], Ri[0, 2] - Ri[2, 0], Ri[1, 0] - Ri[0, 1]])
            if u @ vee_i < 0:
                u = -u
            outs.append(u * thi)
        if R.ndim > 2:
            out[near_pi] = np.array(outs)
        else:
            out = outs[0]
    return out


def rot_x(theta: float) -> np.ndarray:
    """Rotation by ``theta`` (rad) about x (right-hand rule)."""
    c, s = float(np.cos(theta)), float(np.sin(theta))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(theta: float) -> np.ndarray:
    """Rotation by ``theta`` (rad) about y (right-hand rule)."""
    c, s = float(np.cos(theta)), float(np.sin(theta))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(theta: float) -> np.ndarray:
    """Rotation by ``theta`` (rad) about z (right-hand rule). The one z-rotation of the library."""
    c, s = float(np.cos(theta)), float(np.sin(theta))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation matrix ``R`` with ``R @ a/|a| == b/|b|`` (single vectors)."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    c = np.cross(a, b)
    s = np.linalg.norm(c)
    if s < 1e-12:
        if a @ b > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0.0, 1.0, 0.0])
        return exp_so3(np.pi * perp / np.linalg.norm(perp))
    return exp_so3(c / s * np.arctan2(s, a @ b))


def is_rotation(R: np.ndarray, tol: float = 1e-6) -> bool:
    """True if ``R`` is a proper rotation matrix within ``tol``."""
    R = np.asarray(R, float)
    return (
        R.shape[-2:] == (3, 3)
        and bool(np.allclose(R @ np.swapaxes(R, -1, -2), np.eye(3), atol=tol))
        and bool(np.allclose(np.linalg.det(R), 1.0, atol=tol))
    )


def project_to_so3(R: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (SVD), used to clean up a matrix printed to 4 digits such as the seed's (52)."""
    U, _, Vt = np.linalg.svd(np.asarray(R, float))
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U @ Vt))
    return U @ D @ Vt
