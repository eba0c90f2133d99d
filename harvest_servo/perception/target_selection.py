"""Target selection of Wang, Chu, Huang, Lian, Sect. III and IV-A.

The ETH image is split into the reachable region ``S_i`` (pixels whose back-projection (1)-(2) gives a tomato
the arm can reach at the standoff (3) and at the grasp point of stage B) and its complement. Among the ripe
detections with confidence > 0.8 inside ``S_i`` the one with the lowest ``v_F`` (the highest fruit in the image) is the
target. When none lies in ``S_i`` but a
ripe, confident tomato is seen outside it, the result asks the vehicle to move (direction and offset in the
base frame, m); the seed keeps the vehicle still, we return the request as a typed record instead of moving.
Pixels in px, depths and offsets in m.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.dual_camera_ibvs import eth_pixel_to_base
from harvest_servo.errors import require_range
from harvest_servo.geometry.se3 import SE3
from harvest_servo.robots.scara import ScaraGeometry, is_reachable


@dataclass(frozen=True)
class EthDetection:
    """One ETH detection: centroid (px), depth (m), apparent diameter (px), confidence, ripeness class.
    ``truth_id`` is simulation bookkeeping (which fruit it was) and is never read by the controller."""

    u_px: float
    v_px: float
    depth_m: float
    diameter_px: float
    confidence: float
    ripe: bool
    truth_id: int = -1

    @property
    def m_px(self) -> np.ndarray:
        return np.array([self.u_px, self.v_px])


class SelectionStatus(Enum):
    TARGET_SELECTED = "target_selected"
    MOVE_VEHICLE = "move_vehicle"
    NO_TARGET = "no_target"


class VehicleDirection(Enum):
    POSITIVE_X = "+x_B (along the row)"
    NEGATIVE_X = "-x_B (along the row)"
    TOWARD_PLANT = "+y_B (toward the plant)"
    AWAY_FROM_PLANT = "-y_B (away from the plant)"
    NOT_BY_DRIVING = "height outside the lift range"


@dataclass(frozen=True)
class TargetSelection:
    status: SelectionStatus
    target: EthDetection | None = None
    direction: VehicleDirection | None = None
    vehicle_offset_m: tuple[float, float] | None = None


class ReachableImageRegion:
    """``S_i``: membership test for ETH detections, using the nominal kinematics and calibration."""

    def __init__(self, camera: PinholeCamera, eth_pose: SE3, geometry: ScaraGeometry,
                 standoff_m: float = 0.04, approach_m: float = 0.05) -> None:
        self.camera = camera
        self.eth_pose = eth_pose
        self.geometry = geometry
        self.standoff_m = require_range("standoff_m", standoff_m, 0.0, 0.5)
        self.approach_m = require_range("approach_m", approach_m, 0.0, 0.5)

    def base_point(self, det: EthDetection) -> np.ndarray:
        return eth_pixel_to_base((det.u_px, det.v_px), det.depth_m, self.camera, self.eth_pose)

    def _reachable_at(self, p: np.ndarray) -> bool:
        x = p - np.array([0.0, self.standoff_m, 0.0])
        return is_reachable(self.geometry, x) and is_reachable(self.geometry, x + np.array([0.0, self.approach_m, 0]))

    def contains(self, det: EthDetection) -> bool:
        if not self.camera.in_image(det.m_px) or not det.depth_m > 0:
            return False
        return self._reachable_at(self.base_point(det))

    def vehicle_request(self, det: EthDetection) -> tuple[VehicleDirection, tuple[float, float] | None]:
        """Smallest vehicle shift along x_B (preferred, driving along the row) or y_B making ``det`` reachable."""
        p = self.base_point(det)
        shifts = np.linspace(0.01, 1.0, 100)
        for d in shifts:
            for sgn, direc in ((1.0, VehicleDirection.POSITIVE_X), (-1.0, VehicleDirection.NEGATIVE_X)):
                if self._reachable_at(p - np.array([sgn * d, 0.0, 0.0])):
                    return direc, (float(sgn * d), 0.0)
        for d in shifts:
            for sgn, direc in ((1.0, VehicleDirection.TOWARD_PLANT), (-1.0, VehicleDirection.AWAY_FROM_PLANT)):
                if self._reachable_at(p - np.array([0.0, sgn * d, 0.0])):
                    return direc, (0.0, float(sgn * d))
        return VehicleDirection.NOT_BY_DRIVING, None


def select_target(detections: Sequence[EthDetection], region: ReachableImageRegion,
                  confidence_threshold: float = 0.8) -> TargetSelection:
    """Sect. IV-A: ripe, confidence > threshold, inside ``S_i``, lowest ``v_F`` first."""
    require_range("confidence_threshold", confidence_threshold, 0.0, 1.0)
    good = [d for d in detections if d.ripe and d.confidence > confidence_threshold]
    if not good:
        return TargetSelection(SelectionStatus.NO_TARGET)
    inside = [d for d in good if region.contains(d)]
    if inside:
        return TargetSelection(SelectionStatus.TARGET_SELECTED, min(inside, key=lambda d: d.v_px))
    best = min(good, key=lambda d: d.v_px)
    direction, offset = region.vehicle_request(best)
    return TargetSelection(SelectionStatus.MOVE_VEHICLE, best, direction, offset)
