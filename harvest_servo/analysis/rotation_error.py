"""Angle-axis pointing error, Mehta 2016 eqs. (9)-(11).

``e_w = u * theta`` (9) with ``u = (n x z_hat) / |n x z_hat|``, ``n = m'/|m'|`` the unit vector towards the
estimated fruit position in the camera-in-hand frame, ``z_hat = [0, 0, 1]`` the optical axis and
``theta = arccos(n . z_hat)`` in ``[0, pi]``.

Sign convention: rotating the camera with body angular velocity ``+c u`` *increases* ``theta`` at rate ``c``, so
the open loop is ``e_w_dot = L_w w_c + d_w`` (10) and the law (12) ``w_c = -k_w e_w - ...`` turns the optical
axis towards the fruit. ``L_w`` is Malis & Chaumette's matrix (11); it satisfies ``L_w e_w = e_w`` (the
property the Lyapunov proof of Theorem 1 uses) and ``det L_w = 1 / sinc^2(theta/2)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from harvest_servo.geometry.so3 import sinc, skew

_Z = np.array([0.0, 0.0, 1.0])


class RotationError(NamedTuple):
    e_w: np.ndarray  # (..., 3) rad
    u: np.ndarray  # (..., 3) unit axis (zero where theta == 0)
    theta: np.ndarray  # (...,) rad in [0, pi]


def rotation_error(m_hat: np.ndarray) -> RotationError:
    """(9): the angle-axis error that brings ``m_hat`` (fruit position in the CIH frame, m) onto the optical axis.

    At ``theta = 0`` the axis is undefined and ``u = 0`` (so ``e_w = 0``). At ``theta = pi`` (fruit exactly behind
    the camera) the cross product vanishes; the axis is then taken as the camera x-axis.
    """
    m = np.asarray(m_hat, float)
    mz = m[..., 2]
    # n x z_hat = [n_y, -n_x, 0] / r; |n x z_hat| = sin(theta)
    c = np.zeros_like(m)
    c[..., 0] = m[..., 1]
    c[..., 1] = -m[..., 0]
    s = np.hypot(m[..., 0], m[..., 1])
    theta = np.arctan2(s, mz)
    ok = s > 1e-12 * np.abs(mz)
    if np.all(ok):
        u = c / s[..., None]
    else:
        u = c / np.where(ok, s, 1.0)[..., None]
        behind = ~ok & (mz < 0)
        u = np.where(ok[..., None], u, 0.0)
        u = np.where(behind[..., None], np.array([1.0, 0.0, 0.0]), u)
        theta = np.where(behind, np.pi, np.where(ok, theta, 0.0))
    return RotationError(u * theta[..., None], u, theta)


def L_w(u: np.ndarray, theta: np.ndarray | float) -> np.ndarray:
    """(11): ``L_w = I - (theta/2)[u]x + (1 - sinc(theta)/sinc^2(theta/2)) [u]x^2`` (unnormalised sinc)."""
    u = np.asarray(u, float)
    th = np.asarray(theta, float)[..., None, None]
    K = skew(u)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye - 0.5 * th * K + (1.0 - sinc(th) / sinc(th / 2.0) ** 2) * (K @ K)


def det_L_w(theta: np.ndarray | float) -> np.ndarray:
    """Closed form of ``det L_w`` stated after (11): ``1 / sinc^2(theta/2)``."""
    return 1.0 / sinc(np.asarray(theta, float) / 2.0) ** 2
