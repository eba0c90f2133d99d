"""Robustness to partial fruit detection, Mehta 2016 Appendix B.1, eqs. (B.1)-(B.12).

Uncertainty model (B.2)-(B.3): ``chi_u = diag(gamma_x gamma_z, gamma_y gamma_z, gamma_z)``; the fixed camera
over-estimates depth by ``gamma_z >= 1`` and mis-locates the centroid by ``gamma_x, gamma_y``.

* (B.6)/(B.8)/(B.9): after rotation control ends on the worst-case boundary of the ball ``e_w_inf`` the true
  fruit is at ``R_r^T (R_ef A_f^-1 chi_u^-1 A_f R_ef^T (R_r m'_inf - t_ef + t_r) + t_ef - t_r)`` in the CIH
  frame, seen at ``p_true = A m_true / z_true``.
* (B.12): after translation control ends on the boundary of (B.11) the true fruit is at
  ``(z_d + e_v2_inf) / (alpha gamma_z) A^-1 diag(gamma_x, gamma_y, 1)^-1 [p_d + e_v1_inf/sqrt(2) (1, 1); 1]``.

All lengths in metres, image coordinates in px.
"""

from __future__ import annotations

import math

import numpy as np

from harvest_servo.analysis.fruit_estimate import chi_u
from harvest_servo.cameras.pinhole import PinholeCamera


def worst_case_end_of_rotation(r_hat: float, e_w_inf: float) -> np.ndarray:
    """(B.6): the estimated fruit position in the CIH frame on the boundary of the rotation ball (m)."""
    s = r_hat * math.sin(e_w_inf) / math.sqrt(2.0)
    return np.array([s, s, r_hat * math.cos(e_w_inf)])


def true_position_after_rotation(m_hat_inf: np.ndarray, R_r: np.ndarray, t_r: np.ndarray, R_ef: np.ndarray,
                                 t_ef: np.ndarray, cam_f: PinholeCamera, gamma_x: float, gamma_y: float,
                                 gamma_z: float) -> np.ndarray:
    """(B.8): true fruit position in the CIH frame (m) when the estimate sits at ``m_hat_inf``."""
    A_f = cam_f.K
    chi_inv = np.linalg.inv(chi_u(gamma_x, gamma_y, gamma_z))
    inner = R_ef @ np.linalg.solve(A_f, chi_inv @ (A_f @ (R_ef.T @ (R_r @ m_hat_inf - t_ef + t_r))))
    return R_r.T @ (inner + t_ef - t_r)


def image_of(m_true: np.ndarray, cam: PinholeCamera) -> np.ndarray:
    """(B.9): ``p_true = A m_true / z_true`` (px)."""
    q = cam.K @ np.asarray(m_true, float)
    return q[:2] / q[2]


def true_position_after_translation(cam: PinholeCamera, z_d: float, e_v1_inf: float, e_v2_inf: float,
                                    alpha: float, gamma_x: float, gamma_y: float, gamma_z: float) -> np.ndarray:
    """(B.12): true fruit position in the CIH frame (m) at the worst-case boundary of (B.11)."""
    p = cam.principal_point + e_v1_inf / math.sqrt(2.0)
    scale = (z_d + e_v2_inf) / (alpha * gamma_z)
    G_inv = np.diag([1.0 / gamma_x, 1.0 / gamma_y, 1.0])
    return scale * np.linalg.solve(cam.K, G_inv @ np.array([p[0], p[1], 1.0]))
