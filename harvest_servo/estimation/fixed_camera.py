"""The fixed camera's fruit estimate (Mehta 2016 Sect. 2, eqs. (4)-(6), used by (9)).

From one detection in the fixed camera F_f, the fruit centroid ``p_f`` (px) and silhouette area ``A_p`` (px^2),
the depth follows from the known fruit size, (5)-(6), and the position from the inverse pinhole model (4):
``m_hat_f = z_hat_f A_f^{-1} [p_f; 1]`` (m, in F_f). With the pose of F_f in the robot base F_b it becomes
``m_hat_b = R_ef m_hat_f + t_ef``; :func:`harvest_servo.analysis.fruit_estimate.base_to_cih` then expresses it in
the camera-in-hand frame for the rotation error (9). Invalid detections give ``valid = False`` and NaN
positions, which the supervisor turns into ``INVALID_ESTIMATE`` and a zero command.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from harvest_servo.analysis.depth_from_size import FruitGeometry, depth_from_area
from harvest_servo.analysis.fruit_estimate import estimate_from_pixels
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.geometry.se3 import SE3


class FruitEstimate(NamedTuple):
    m_b: np.ndarray  # (..., 3) m, base frame
    m_f: np.ndarray  # (..., 3) m, fixed-camera frame
    z_hat_f: np.ndarray  # (...,) m
    valid: np.ndarray  # (...,) bool


class FixedCameraEstimator:
    """Size-based fruit localisation with a calibrated fixed camera; vectorised over detections."""

    def __init__(self, cam: PinholeCamera, pose_in_base: SE3, fruit: FruitGeometry) -> None:
        self.cam = cam
        self.pose = SE3.checked(pose_in_base.R, pose_in_base.t, "pose_in_base")
        self.fruit = fruit

    def estimate(self, p_f_px: np.ndarray, area_px2: np.ndarray | float) -> FruitEstimate:
        p = np.asarray(p_f_px, float)
        a = np.asarray(area_px2, float)
        with np.errstate(invalid="ignore", divide="ignore"):
            z = depth_from_area(a, self.cam, self.fruit, validate=False)
            valid = np.all(np.isfinite(p), axis=-1) & np.isfinite(z) & (z > 0) & self.cam.in_image(p)
        z = np.where(valid, z, np.nan)
        m_f = estimate_from_pixels(p, z, self.cam)
        m_b = m_f @ self.pose.R.T + self.pose.t
        return FruitEstimate(m_b, m_f, z, valid)
