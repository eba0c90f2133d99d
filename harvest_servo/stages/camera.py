"""The ``Camera`` stage: observes the world at its own rate (``period_s``; ``None`` = triggered by the controller)
and latency (``latency_s``), producing a timestamped :class:`~harvest_servo.stages.records.Frame` (an ideal
projection now, a rendered or real image later)."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from harvest_servo.stages.records import Frame
from harvest_servo.stages.world import World


class Camera(Protocol):
    name: str
    period_s: float | None
    latency_s: float

    def capture(self, world: World, t: float, rng: np.random.Generator) -> Frame: ...
