"""Scene geometry of the kinematic citrus world for the safety stage's collision rule (issue 10;
:mod:`harvest_servo.safety.collision`). Neither seed monitors collisions.

:class:`CitrusSceneDistance` is a :class:`~harvest_servo.safety.collision.DistanceProvider` that reads the world's
truth at every tick, as :class:`~harvest_servo.worlds.mj.distance.MjDistance` reads MuJoCo's ``MjData``:

* **the fruit's own stem**, per trial a capsule from the pendulum's pivot to the fruit centre (radius
  ``stem_radius_m``), moving with the sway. The pivot is fixed: the sway (53)-(54) is ``m_b(t) = m_b + P(t) - P(0)``
  with ``|P(t)| = r``, so the pivot is ``m_b - P(0)`` (:func:`stem_pivot`); under a gust
  (:class:`~harvest_servo.worlds.fruit_motion.GustSway`) the pivot is that of the sway it disturbs;
* **static branches**: a :class:`~harvest_servo.safety.collision.CapsuleSet` (base frame, m), e.g. from the
  configuration's ``world.obstacles``;
* **the robot**, from the true state (the world's camera pose and, for an arm, the body's joint encoders ``q``):
  any :data:`~harvest_servo.safety.collision.RobotCapsules`; :func:`camera_sphere` (the free flyer: a sphere at the
  hand camera) or :class:`~harvest_servo.safety.collision.ChainCapsules` (the Panda: capsules between its frames plus
  the camera sphere).

The witness point's velocity is then taken from the robot's own belief (the collision rule's
``p_dot = R (v + w x p_c)``), exact for the free flyer.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_range
from harvest_servo.safety.collision import (
    CameraCapsule,
    CapsuleSet,
    Proximity,
    RobotCapsules,
    nearest_capsule_pair,
)
from harvest_servo.stages.records import RobotState
from harvest_servo.worlds.fruit_motion import GustSway, PendulumSway

STEM_NAME = "stem"


def camera_sphere(radius_m: float) -> CameraCapsule:
    """The free flyer's collision model: a sphere of ``radius_m`` (m) centred on the hand camera."""
    return CameraCapsule(radius_m=radius_m, front_m=0.0, back_m=0.0)


def stem_pivot(motion: Any, fruit_b0: np.ndarray) -> np.ndarray:
    """``(B, 3)`` pendulum pivots (base frame, m) of fruits printed at ``fruit_b0`` (B, 3) swaying with ``motion``
    (a :class:`PendulumSway`, or a :class:`GustSway` over one): ``m_b - P(0)``, ``P(0) = [r cos th sin th,
    r sin^2 th, -r cos th]``, ``th = A cos(phase)``."""
    while isinstance(motion, GustSway):
        motion = motion.base
    if not isinstance(motion, PendulumSway):
        raise InvalidParameterError(f"the stem needs a pendulum sway (PendulumSway), got {type(motion).__name__}")
    r = np.asarray(motion.r, float)
    th = np.asarray(motion.amplitude, float) * np.cos(np.asarray(motion.phase, float))
    c, s = np.cos(th), np.sin(th)
    P0 = np.stack(np.broadcast_arrays(r * c * s, r * s * s, -r * c), -1)
    f = np.asarray(fruit_b0, float)
    return np.asarray(f - np.broadcast_to(P0, f.shape), float)


class CitrusSceneDistance:
    """Robot-to-scene distances in the kinematic citrus world (module docstring): the stem of each trial's fruit
    (radius ``stem_radius_m``, m; ``None`` leaves it out) and the static ``obstacles`` against ``robot``'s capsules
    of the true state; obstacles farther than ``cutoff_m`` read ``inf``. ``world`` is any object with ``truth()``,
    ``scene`` and ``body`` (a :class:`~harvest_servo.worlds.citrus_world.CitrusWorld` or a wrapper of one);
    :meth:`bind` points the provider at the world the runner steps (a fault may replace it)."""

    def __init__(self, world: Any, robot: RobotCapsules, obstacles: CapsuleSet | None = None,
                 stem_radius_m: float | None = 0.003, cutoff_m: float = 1.0) -> None:
        self.world = world
        self.robot = robot
        self.obstacles = obstacles if obstacles is not None else CapsuleSet(np.zeros((0, 3)), np.zeros((0, 3)),
                                                                          np.zeros(0))
        self.stem_radius_m = None if stem_radius_m is None else require_range("stem_radius_m", stem_radius_m,
                                                                              0.0, 1.0)
        self.cutoff_m = require_range("cutoff_m", cutoff_m, 0.0, 1e3, lo_open=True)
        self.last_obstacle: list[str] = []

    def bind(self, world: Any) -> None:
        """Read the truth of ``world`` from now on."""
        self.world = world

    def stem(self) -> tuple[np.ndarray, np.ndarray]:
        """The stems now: pivots and fruit centres, ``(B, 3)`` each (base frame, m)."""
        scene = self.world.scene
        return stem_pivot(scene.motion, scene.fruit_b0), np.asarray(self.world.truth().fruit_b, float)

    def scene_capsules(self, trial: int) -> CapsuleSet:
        """Trial ``trial``'s scene now: the static obstacles, then its fruit's stem."""
        ob = self.obstacles
        if self.stem_radius_m is None:
            return ob
        pivot, fruit = self.stem()
        b = min(trial, pivot.shape[0] - 1)
        return CapsuleSet(np.vstack([ob.start, pivot[b]]), np.vstack([ob.end, fruit[b]]),
                          np.append(ob.radius, self.stem_radius_m), (*ob.names, STEM_NAME))

    def true_state(self, robot: RobotState) -> RobotState:
        """The robot as it truly is: the world's camera pose and the body's encoders (the belief where it has
        none)."""
        q = getattr(self.world.body, "q", None)
        return RobotState(self.world.truth().camera_pose, q=robot.q if q is None else np.asarray(q, float),
                          proximity=robot.proximity, time_s=robot.time_s)

    def min_distance(self, robot: RobotState) -> Proximity:
        truth = self.true_state(robot)
        B = int(np.asarray(truth.camera_pose.t, float).reshape(-1, 3).shape[0])
        dist, normal, point = np.full(B, np.inf), np.zeros((B, 3)), np.full((B, 3), np.nan)
        self.last_obstacle = [""] * B
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # absurd poses: NaN, not near
            for b in range(B):
                near = nearest_capsule_pair(self.robot(truth, b), self.scene_capsules(b), self.cutoff_m)
                if near is not None:
                    dist[b], normal[b], point[b], self.last_obstacle[b] = near
        return Proximity(dist, normal, point)


def obstacle_capsules(obstacles: Any) -> CapsuleSet:
    """Capsules (m) of a sequence of sections with ``from_mm``, ``to_mm``, ``radius_mm`` (mm; the configuration's
    ``world.obstacles``), named ``obstacle_i``."""
    obs = list(obstacles)
    if not obs:
        return CapsuleSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    return CapsuleSet(np.array([o.from_mm for o in obs], float) / 1000.0,
                      np.array([o.to_mm for o in obs], float) / 1000.0,
                      np.array([o.radius_mm for o in obs], float) / 1000.0,
                      tuple(f"obstacle_{i}" for i in range(len(obs))))


__all__ = ["STEM_NAME", "CitrusSceneDistance", "camera_sphere", "obstacle_capsules", "stem_pivot"]
