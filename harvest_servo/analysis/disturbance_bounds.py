"""Bounding constants ``gamma_w, gamma_p, gamma_d`` from an actual fruit-motion disturbance (Mehta 2016).

The seed's bounds (33), (41), (47) need ``gamma_w >= ||d_w||``, ``gamma_p >= ||d_p||``, ``gamma_d >= |d_z|``.
For a fruit moving with speed at most ``v_max`` (m/s):

* ``d_p`` (14): the image velocity of the fruit from its own motion, ``(1/z) J_v v_f`` (px/s), so
  ``||d_p|| <= ||J_v(p)||_2 v_max / z`` maximised over the image region ``||p - p_d|| <= image_radius_px`` and the
  depths ``z >= z_min`` reached on the approach: ``gamma_p = sigma_max(J_v) v_max / z_min``.
* ``d_z`` (19): ``alpha xi`` times the fruit velocity along the optical axis: ``gamma_d = alpha xi_max v_max``.
* ``d_w`` (10): the rate of the pointing error due to the fruit moving at range ``r >= r_min`` from the
  camera: ``||d_w|| <= (v_max / r_min) theta_max / sin(theta_max)`` (the axis term ``theta u_dot`` included).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import require_positive, require_range


class GammaBounds(NamedTuple):
    gamma_w: float  # rad/s
    gamma_p: float  # px/s
    gamma_d: float  # m/s


def bounding_gammas(v_max: float, cam: PinholeCamera, z_min: float, image_radius_px: float, r_min: float,
                    alpha: float, xi_max: float = 1.0, theta_max: float = math.pi / 2, margin: float = 1.0
                    ) -> GammaBounds:
    """Disturbance bounds for a fruit speed ``v_max`` (m/s) along an approach reaching depth ``z_min`` (m).

    ``margin >= 1`` multiplies every bound (e.g. 1.1 for 10 % head-room)."""
    require_range("v_max", v_max, 0.0)
    require_positive("z_min", z_min)
    require_positive("r_min", r_min)
    require_range("image_radius_px", image_radius_px, 0.0)
    require_range("theta_max", theta_max, 0.0, math.pi, lo_open=True, hi_open=True)
    require_range("margin", margin, 1.0)
    # sigma_max of [[fx, 0, -du], [0, fy, -dv]] over ||(du, dv)|| <= R: J J^T = diag(fx^2, fy^2) + d d^T
    f = max(cam.fx, cam.fy)
    JJt = np.array([[f * f + image_radius_px**2, 0.0], [0.0, f * f]])
    sigma = math.sqrt(float(np.max(np.linalg.eigvalsh(JJt))))
    gamma_p = sigma * v_max / z_min
    gamma_d = alpha * xi_max * v_max
    gamma_w = v_max / r_min * theta_max / math.sin(theta_max)
    return GammaBounds(margin * gamma_w, margin * gamma_p, margin * gamma_d)
