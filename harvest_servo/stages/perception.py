"""The ``Perception`` stage: a :class:`Frame` in, detections out (ideal projector now; colour / ONNX later)."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from harvest_servo.stages.records import Detection, Frame


class Perception(Protocol):
    def detect(self, frame: Frame, rng: np.random.Generator) -> tuple[Detection, ...]: ...
