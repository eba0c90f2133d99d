"""Robust rotation controller, Mehta, MacKunis, Burks 2016, eq. (12) (closed loop (13)).

``w_c = -k_w e_w - e_w gamma_w^2 / (||e_w|| gamma_w + eps_w)``

with ``e_w`` the angle-axis pointing error (9) (see :mod:`harvest_servo.analysis.rotation_error` for the sign
convention: ``e_w_dot = L_w w_c + d_w``). ``w_c`` is the camera-in-hand angular velocity in its own frame
(rad/s). The non-robust baseline is the same law with ``gamma_w = 0`` (``RobustGains.non_robust()``), which
removes exactly the second (robust) term.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from harvest_servo.analysis.rotation_error import rotation_error
from harvest_servo.control.gains import RobustGains


def rotation_law(e_w: np.ndarray, k_w: float | np.ndarray, gamma_w: float | np.ndarray,
                 eps_w: float | np.ndarray) -> np.ndarray:
    """(12), vectorised over leading dimensions of ``e_w`` (``(..., 3)``, rad) -> ``w_c`` (rad/s).

    Gains may be scalars or arrays matching the leading dimensions (one gain per trial)."""
    e_w = np.asarray(e_w, float)
    # per-trial gain arrays (B,) broadcast against (B, 3)
    k = np.asarray(k_w, float)[..., None]
    w = -k * e_w
    gw = np.asarray(gamma_w, float)[..., None]
    n = np.sqrt(np.sum(e_w * e_w, axis=-1, keepdims=True))
    return w - e_w * (gw * gw) / (n * gw + np.asarray(eps_w, float)[..., None])


def rotation_law_planar(e0: Any, e1: Any, norm_ew: Any, k_w: Any, gamma_w: Any, eps_w: Any) -> tuple[Any, Any]:
    """(12) for a pointing error whose z component is zero (the error (9)): the x and y components of ``w_c``
    (``w_z = 0``). Takes columns (arrays over trials) or plain floats, with ``norm_ew = ||e_w||``; the same
    arithmetic as :func:`rotation_law` in the same order, so the results are bit-identical to it. This is the form
    the composed controller evaluates (batched and single-robot alike)."""
    den = norm_ew * gamma_w + eps_w
    g2 = gamma_w * gamma_w
    return -k_w * e0 - (e0 * g2) / den, -k_w * e1 - (e1 * g2) / den


class RotationCommand(NamedTuple):
    w_c: np.ndarray  # rad/s, camera frame
    e_w: np.ndarray  # rad
    theta: float  # rad


class RobustRotationController:
    """Stateless wrapper of (12) for one camera: ``step(m_hat_cih) -> RotationCommand``."""

    def __init__(self, gains: RobustGains) -> None:
        self.gains = gains

    def step(self, m_hat_cih: np.ndarray) -> RotationCommand:
        """``m_hat_cih``: the fixed camera's fruit estimate expressed in the CIH frame (m)."""
        err = rotation_error(m_hat_cih)
        g = self.gains
        return RotationCommand(rotation_law(err.e_w, g.k_w, g.gamma_w, g.eps_w), err.e_w,
                               float(err.theta))
