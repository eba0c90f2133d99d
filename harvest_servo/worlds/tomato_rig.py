"""The two cameras of the Wang et al. robot and their nominal calibration (Sect. III): what the robot believes.

* ETH depth camera on the lift top (640x480, f = 390 px, RealSense-D455-like), looking along +y_B with image v
  pointing down; nominal pose ``ETH_POSE_NOMINAL`` (``x_B = R x_F + t``, m). The true pose is the nominal one with
  the extrinsic calibration error (:meth:`CameraRig.eth_pose_true`, used only to build the world).
* EIH 2-D camera (640x480, f = 500 px, ~65 deg HFOV) on the gripper, ``eih_setback_m`` behind the gripper reference
  point on the approach axis, its image rotated about the shared optical axis by ``^F R_E`` (``eih_rotation_rad``,
  -pi/2: EIH aligned with the gripper frame {X}). The mount's yaw error lives with the true arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import require_range
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3

#: ETH depth camera (RealSense-D455-like at 640x480) and EIH webcam (~65 deg HFOV) intrinsics (px).
ETH_CAMERA = PinholeCamera(390.0, 390.0, 320.0, 240.0, 640, 480)
EIH_CAMERA = PinholeCamera(500.0, 500.0, 320.0, 240.0, 640, 480)
#: ^B R_F of a camera looking along +y_B with image v pointing down (-z_B): x_F = x_B, y_F = -z_B, z_F = y_B.
R_B_LOOK_Y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
#: Nominal ETH pose in the base (m): on top of the lift, behind and above the arm.
ETH_POSE_NOMINAL = SE3(R_B_LOOK_Y, np.array([-0.20, -0.28, 0.70]))


@dataclass(frozen=True)
class CameraRig:
    """Both cameras and their nominal calibration (what the controller uses)."""

    eth: PinholeCamera = ETH_CAMERA
    eih: PinholeCamera = EIH_CAMERA
    eth_pose_nominal: SE3 = ETH_POSE_NOMINAL
    eih_rotation_rad: float = -math.pi / 2  # ^F R_E about z (EIH aligned with the gripper frame {X})
    eih_setback_m: float = 0.10  # EIH optical centre behind the gripper reference point

    def __post_init__(self) -> None:
        require_range("eih_setback_m", self.eih_setback_m, 0.0, 0.5)
        require_range("eih_rotation_rad", self.eih_rotation_rad, -2 * math.pi, 2 * math.pi)

    def eth_pose_true(self, rotation_error: np.ndarray, translation_error: np.ndarray) -> SE3:
        """The real ETH pose: ``R = exp(rotation_error) R_nominal``, ``t = t_nominal + translation_error``."""
        return SE3(exp_so3(np.asarray(rotation_error, float)) @ self.eth_pose_nominal.R,
                   self.eth_pose_nominal.t + np.asarray(translation_error, float))


__all__ = ["EIH_CAMERA", "ETH_CAMERA", "ETH_POSE_NOMINAL", "R_B_LOOK_Y", "CameraRig"]
