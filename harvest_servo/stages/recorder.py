"""The ``Recorder`` stage: sees every record of a controller tick on one timeline."""

from __future__ import annotations

from typing import Any, Protocol

from harvest_servo.stages.records import Command, JointCommand, RobotState
from harvest_servo.stages.world import World


class Recorder(Protocol):
    def record(self, t: float, world: World, robot: RobotState, estimate: Any, command: Command,
               joint_command: JointCommand) -> None: ...

    def result(self) -> Any: ...


class NullRecorder:
    """Records nothing (the batch runner's default: memory flat in the number of trials)."""

    def record(self, t: float, world: World, robot: RobotState, estimate: Any, command: Command,
               joint_command: JointCommand) -> None:
        return None

    def result(self) -> None:
        return None
