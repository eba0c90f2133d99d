"""A gust that swings the fruit far (issue 10): the world's fruit motion becomes
:class:`~harvest_servo.worlds.fruit_motion.GustSway` — at ``time_s`` the fruit gets the velocity step
``impulse_m_s`` (base frame) and swings as a damped pendulum (natural frequency ``omega_rad_s``, damping ratio
``damping_ratio``) on top of the seed's sway (Mehta 2016 (53)-(54)); its largest extra excursion is about
``|impulse| / omega``. For the kinematic citrus world (a world with a ``scene.motion`` fruit-motion model)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from harvest_servo.errors import require_finite_array, require_range
from harvest_servo.faults.base import FaultNotApplicableError, FaultStage, Stages
from harvest_servo.worlds.citrus_world import CitrusWorld
from harvest_servo.worlds.fruit_motion import GustSway


@dataclass(frozen=True)
class Gust:
    """A gust at ``time_s`` ([0, 1e6] s) giving the fruit ``impulse_m_s`` (m/s, base frame, each |component| <=
    100), swinging at ``omega_rad_s`` ((0, 1e3]) with ``damping_ratio`` ([0, 1))."""

    time_s: float
    impulse_m_s: tuple[float, float, float]
    omega_rad_s: float = 5.0
    damping_ratio: float = 0.1
    stage: ClassVar[FaultStage] = FaultStage.WORLD_MODEL
    kind: ClassVar[str] = "gust"

    def __post_init__(self) -> None:
        require_range("time_s", self.time_s, 0.0, 1e6)
        J = require_finite_array("impulse_m_s", self.impulse_m_s, (3,))
        for i in range(3):
            require_range(f"impulse_m_s[{i}]", J[i], -100.0, 100.0)
        require_range("omega_rad_s", self.omega_rad_s, 0.0, 1e3, lo_open=True)
        require_range("damping_ratio", self.damping_ratio, 0.0, 1.0, hi_open=True)

    def apply(self, stages: Stages, rng: np.random.Generator) -> Stages:
        world = stages.world
        if not isinstance(world, CitrusWorld):
            raise FaultNotApplicableError(f"{self.kind} needs the kinematic citrus world (a fruit-motion model); got "
                                          f"{type(world).__name__}")
        motion = GustSway(world.scene.motion, self.time_s, np.asarray(self.impulse_m_s, float), self.omega_rad_s,
                          self.damping_ratio)
        gusty = CitrusWorld(world.body, dataclasses.replace(world.scene, motion=motion))
        return dataclasses.replace(stages, world=gusty)


__all__ = ["Gust"]
