"""The ``World`` stage: what is true. Reset with a seed, step the physics, apply actuator commands, report ground
truth. Nothing in the world is read by a controller except through a camera or a robot's sensors."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from harvest_servo.stages.records import JointCommand


class World(Protocol):
    batch: int  # trials simulated together (1 for a single robot)

    def reset(self, rng: np.random.Generator) -> None:
        """Start a run; every random process of the world draws from ``rng``."""

    def apply(self, command: JointCommand) -> None:
        """Set the actuator command held until the next one."""

    def step(self, dt: float) -> None:
        """Advance the world by the physics step ``dt`` (s)."""

    @property
    def time_s(self) -> float: ...

    def truth(self) -> Any:
        """Ground truth (poses, fruit states) for cameras, sensors and recorders."""
