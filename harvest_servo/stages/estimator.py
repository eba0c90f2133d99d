"""The ``Estimator`` stage: the newest detections of every camera plus the robot state -> a fruit estimate with a
status (size-based depth, fixed-camera localisation, tracking and prediction later)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

from harvest_servo.stages.records import Detection, Frame, RobotState


class Estimator(Protocol):
    def reset(self) -> None: ...

    def update(self, detections: Mapping[str, tuple[Frame, tuple[Detection, ...]]], robot: RobotState,
               t: float) -> Any:
        """``detections[camera] = (frame, detections)`` for the cameras whose frames arrived since the last call."""
