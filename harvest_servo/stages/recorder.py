"""The ``Recorder`` stage: sees every record of a controller tick on one timeline."""

from __future__ import annotations

from typing import Any, Protocol

from harvest_servo.stages.records import Command, JointCommand, RobotState
from harvest_servo.stages.world import World


class Recorder(Protocol):
    def record(self, t: float, world: World, robot: RobotState, estimate: Any, command: Command,
               joint_command: JointCommand) -> None: ...

    def result(self) -> Any: ...


class TeeRecorder:
    """``inner`` (a run's own recorder, or none) and ``tap`` beside it, on the same ticks; the result is
    ``inner``'s. How a caller watches a run it does not build (e.g. the stress run counting every command)."""

    def __init__(self, inner: Recorder | None, tap: Recorder) -> None:
        self.inner, self.tap = inner, tap

    def record(self, t: float, world: World, robot: RobotState, estimate: Any, command: Command,
               joint_command: JointCommand) -> None:
        if self.inner is not None:
            self.inner.record(t, world, robot, estimate, command, joint_command)
        self.tap.record(t, world, robot, estimate, command, joint_command)

    def result(self) -> Any:
        return None if self.inner is None else self.inner.result()


def with_tap(recorder: Recorder | None, tap: Recorder | None) -> Recorder | None:
    """``recorder`` itself without a ``tap``, else both on a :class:`TeeRecorder`."""
    return recorder if tap is None else TeeRecorder(recorder, tap)


class NullRecorder:
    """Records nothing (the batch runner's default: memory flat in the number of trials)."""

    def record(self, t: float, world: World, robot: RobotState, estimate: Any, command: Command,
               joint_command: JointCommand) -> None:
        return None

    def result(self) -> None:
        return None
