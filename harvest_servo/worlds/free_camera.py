"""A free-flying camera-in-hand (the seed's Section 7 simulation): the commanded camera twist is realised
exactly. Vectorised over ``B`` trials; poses are integrated with the SE(3) exponential (exact for a twist held
over the step)."""

from __future__ import annotations

import numpy as np

from harvest_servo.geometry.se3 import integrate_body_twist


class FreeCameraWorld:
    """Camera poses ``(R (B,3,3), t (B,3))`` in the base frame; ``x_base = R x_cam + t``."""

    def __init__(self, R0: np.ndarray, t0: np.ndarray) -> None:
        self.R = np.array(R0, float, copy=True)
        self.t = np.array(t0, float, copy=True)

    @property
    def batch(self) -> int:
        return self.R.shape[0]

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.R, self.t

    def apply_camera_twist(self, v_c: np.ndarray, w_c: np.ndarray, dt: float) -> np.ndarray:
        """Hold the body twist for ``dt``; returns the realised twist (here: the command)."""
        self.R, self.t = integrate_body_twist(self.R, self.t, v_c, w_c, dt)
        return np.concatenate([v_c, w_c], -1)
