"""Point-feature image Jacobians, Mehta 2016 eqs. (14)-(16).

Sign convention of (14): ``p_dot = -(1/z) J_v v_c - J_w w_c + d_p`` where ``p = [u, v]`` (px) is the image of a
point fixed in the world, ``z`` (m) its depth, and ``[v_c, w_c]`` the camera twist in the camera frame.
``J_v = [[fx, 0, -(u-u0)], [0, fy, -(v-v0)]]`` so ``J'_v = diag(fx, fy)`` and ``J''_v = -[u-u0, v-v0]`` (16).
"""

from __future__ import annotations

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera


def J_v(p: np.ndarray, cam: PinholeCamera) -> np.ndarray:
    """(14): linear-velocity Jacobian (``(..., 2, 3)``, px) such that the linear part of ``p_dot`` is ``-J_v v/z``.

    ``p`` are undistorted pixels (the seed's model has no lens distortion)."""
    p = np.asarray(p, float)
    fx, fy = cam.fx, cam.fy
    du = p[..., 0] - cam.u0
    dv = p[..., 1] - cam.v0
    z = np.zeros_like(du)
    return np.stack([np.stack([np.full_like(du, fx), z, -du], -1), np.stack([z, np.full_like(dv, fy), -dv], -1)], -2)


def J_v_prime(cam: PinholeCamera) -> np.ndarray:
    """(16): ``J'_v = diag(fx, fy)`` (px)."""
    return np.diag([cam.fx, cam.fy])


def J_v_double_prime(p: np.ndarray, cam: PinholeCamera) -> np.ndarray:
    """(16): ``J''_v = -[u - u0, v - v0]`` (px), shape ``(..., 2)``."""
    p = np.asarray(p, float)
    return -(p - cam.principal_point)


def J_w(p: np.ndarray, cam: PinholeCamera) -> np.ndarray:
    """(14): angular-velocity Jacobian (``(..., 2, 3)``, px/rad) such that the angular part is ``-J_w w``."""
    p = np.asarray(p, float)
    fx, fy = cam.fx, cam.fy
    x = (p[..., 0] - cam.u0) / fx
    y = (p[..., 1] - cam.v0) / fy
    r1 = np.stack([fx * x * y, -fx * (1 + x * x), fx * y], -1)
    r2 = np.stack([fy * (1 + y * y), -fy * x * y, -fy * x], -1)
    return -np.stack([r1, r2], -2)


def interaction_matrix(p: np.ndarray, z: np.ndarray | float, cam: PinholeCamera) -> np.ndarray:
    """``L`` (``(..., 2, 6)``) with ``p_dot = L [v_c; w_c]`` for a static point: ``[-J_v/z, -J_w]``."""
    z = np.asarray(z, float)[..., None, None]
    return np.concatenate([-J_v(p, cam) / z, -J_w(p, cam)], -1)

