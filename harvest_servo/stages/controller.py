"""The ``Controller`` stage: an estimate and the robot state -> a :class:`Command` with a status. A controller
only computes; sequencing (rotate then translate, events and iterations) is a controller composed of
controllers."""

from __future__ import annotations

from typing import Any, Protocol

from harvest_servo.stages.records import Command, RobotState


class Controller(Protocol):
    def reset(self) -> None: ...

    def step(self, estimate: Any, robot: RobotState, t: float, dt: float) -> Command: ...
