"""The free-flying camera as a robot stage: the camera twist is its joint command (Mehta 2016 Sect. 7's
simulation moves the camera-in-hand directly). Its state is the camera pose it reports (exact here) and its
infrared proximity switch."""

from __future__ import annotations

from typing import Any

import numpy as np

from harvest_servo.stages.records import Command, CommandKind, JointCommand, RobotState


class FreeFlyer:
    """Camera twist (camera frame) -> ``JointCommand(velocity=[v, w])``; batched."""

    def __init__(self, batch: int = 1) -> None:
        self.batch = int(batch)

    def state(self, world: Any, t: float) -> RobotState:
        return RobotState(world.body.camera_pose(), proximity=world.proximity(), time_s=t)

    def command(self, command: Command, state: RobotState, dt: float) -> JointCommand:
        if command.kind is not CommandKind.TWIST or command.twist is None:
            return JointCommand(velocity=np.zeros((self.batch, 6)))
        tw = command.twist
        xi = np.empty((self.batch, 6))
        xi[:, :3] = np.reshape(tw.v, (-1, 3))
        xi[:, 3:] = np.reshape(tw.w, (-1, 3))
        return JointCommand(velocity=xi)
