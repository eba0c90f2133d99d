"""The fixed camera's fruit estimate expressed in the camera-in-hand frame (Mehta 2016, input of (9); (B.1)).

``m_hat' = R_r^T (R_ef m_hat_f + t_ef - t_r)`` where ``(R_ef, t_ef)`` is the pose of the fixed camera F_f in the
robot base F_b and ``(R_r, t_r)`` the (known, time-varying) pose of the CIH frame F in F_b. With partial fruit
detection the fixed camera's estimate is ``m_hat_f = A_f^{-1} chi_u A_f m_f_true`` (B.1)-(B.3).
"""

from __future__ import annotations

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import require_positive


def fixed_to_cih(m_hat_f: np.ndarray, R_ef: np.ndarray, t_ef: np.ndarray, R_r: np.ndarray, t_r: np.ndarray
                 ) -> np.ndarray:
    """Express the fixed-camera estimate (m, in F_f) in the CIH frame F. Batched over a leading dimension of
    ``R_r, t_r`` (``(..., 3, 3)``, ``(..., 3)``)."""
    m_b = np.asarray(R_ef, float) @ np.asarray(m_hat_f, float) + np.asarray(t_ef, float)
    return base_to_cih(m_b, R_r, t_r)


def base_to_cih(m_b: np.ndarray, R_r: np.ndarray, t_r: np.ndarray) -> np.ndarray:
    """``R_r^T (m_b - t_r)``: a base-frame point (m) in the CIH frame; batched over ``R_r, t_r`` and ``m_b``."""
    d = np.asarray(m_b, float) - np.asarray(t_r, float)
    return np.einsum("...ji,...j->...i", np.asarray(R_r, float), d)


def chi_u(gamma_x: float, gamma_y: float, gamma_z: float) -> np.ndarray:
    """(B.2): ``diag(gamma_x gamma_z, gamma_y gamma_z, gamma_z)``; ``gamma_z >= 1`` is the depth over-estimate
    from partial detection, ``gamma_x, gamma_y`` the centroid uncertainty of (B.3)."""
    require_positive("gamma_x", gamma_x)
    require_positive("gamma_y", gamma_y)
    require_positive("gamma_z", gamma_z)
    return np.diag([gamma_x * gamma_z, gamma_y * gamma_z, gamma_z])


def fixed_camera_estimate(m_f_true: np.ndarray, cam_f: PinholeCamera, gamma_x: float = 1.0, gamma_y: float = 1.0,
                          gamma_z: float = 1.0) -> np.ndarray:
    """(B.1)-(B.3): the fixed camera's estimate ``A_f^{-1} chi_u A_f m_f_true`` (m, in F_f)."""
    A_f = cam_f.K
    return np.linalg.solve(A_f, chi_u(gamma_x, gamma_y, gamma_z) @ (A_f @ np.asarray(m_f_true, float)))


def estimate_from_pixels(p_f: np.ndarray, z_hat_f: np.ndarray | float, cam_f: PinholeCamera) -> np.ndarray:
    """Inverse of (4) with the size-based depth of (5): ``m_hat_f = z_hat_f A_f^{-1} [p_f; 1]`` (m)."""
    return cam_f.backproject(p_f, z_hat_f)
