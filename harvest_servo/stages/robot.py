"""The ``Robot`` stage: what the robot believes about itself (nominal kinematics and calibration). A camera
twist or a setpoint in, a joint command out (resolved rate, IK); it also reports the robot's state."""

from __future__ import annotations

from typing import Protocol

from harvest_servo.stages.records import Command, JointCommand, RobotState
from harvest_servo.stages.world import World


class Robot(Protocol):
    def state(self, world: World, t: float) -> RobotState: ...

    def command(self, command: Command, state: RobotState, dt: float) -> JointCommand: ...
