"""The ``Safety`` stage: any controller's command -> a safe command with an explicit status (limits, staleness,
non-finite values); see :mod:`harvest_servo.safety`."""

from __future__ import annotations

from typing import Any, Protocol

from harvest_servo.stages.records import Command, RobotState


class Safety(Protocol):
    def reset(self) -> None: ...

    def filter(self, command: Command, estimate: Any, robot: RobotState, t: float, dt: float) -> Command: ...
