"""The kinematic citrus world (Mehta 2016 Sect. 7): a camera-in-hand body and a swaying fruit, batched over trials.

What is true lives here and only here: the CIH pose (``x_base = R x_cam + t``), the fruit position (printed
position plus the sway (53)-(54)), the infrared proximity switch. The free-flying body realises the commanded
camera twist exactly (SE(3) exponential, exact for a twist held over the step), as in the seed's simulation.

The ground truth of the current instant is computed once and shared by the sensors of a tick (the proximity switch,
the cameras, the recorder): it changes only when the world steps, is reset, or its clock is set to another time.
The fruit velocity is computed only when asked for (the recorder).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from harvest_servo.analysis.depth_from_size import FruitGeometry
from harvest_servo.errors import InvalidParameterError, require_positive, require_range
from harvest_servo.geometry.se3 import SE3, integrate_body_twist
from harvest_servo.stages.records import JointCommand
from harvest_servo.worlds.fruit_motion import PendulumSway


@dataclass(frozen=True)
class CitrusScene:
    """Per-trial scene: true fruit (base frame, m), the seed's fixed-camera estimate of it, motion, geometry,
    depth ratio ``xi`` of the hand camera's partial detection, IR switch range and pixel noise."""

    fruit_b0: np.ndarray  # (B, 3)
    estimate_b0: np.ndarray  # (B, 3)
    motion: PendulumSway
    fruit: FruitGeometry
    xi: np.ndarray | float = 1.0
    z_prox: float = 0.15
    pixel_noise_px: float = 1.0

    def __post_init__(self) -> None:
        f = np.asarray(self.fruit_b0, float)
        if f.ndim != 2 or f.shape[1] != 3 or np.asarray(self.estimate_b0).shape != f.shape:
            raise InvalidParameterError("fruit_b0 and estimate_b0 must both have shape (B, 3) (m)")
        require_positive("z_prox", self.z_prox)
        require_range("pixel_noise_px", self.pixel_noise_px, 0.0, 1e3)

    @property
    def batch(self) -> int:
        return int(np.shape(self.fruit_b0)[0])

    def fruit_position(self, t: float) -> np.ndarray:
        return self.fruit_b0 + self.motion.offset(t)


class CitrusTruth:
    """Ground truth at one instant ``t`` (s): hand-camera pose (batched SE3), fruit position (base frame, m) and
    velocity (base frame, m/s; computed on first access), and the fruit in the camera frame (m, ``R^T (m_b - t)``,
    computed on first access)."""

    __slots__ = ("_motion", "_vel", "_x", "batch", "camera_pose", "fruit_b", "t")

    def __init__(self, camera_pose: SE3, fruit_b: np.ndarray, t: float, motion: PendulumSway, batch: int) -> None:
        self.camera_pose, self.fruit_b, self.t = camera_pose, fruit_b, t
        self._motion, self.batch = motion, batch
        self._vel: np.ndarray | None = None
        self._x: np.ndarray | None = None

    @property
    def fruit_velocity_b(self) -> np.ndarray:
        if self._vel is None:
            self._vel = np.broadcast_to(self._motion.velocity(self.t), (self.batch, 3))
        return self._vel

    @property
    def fruit_in_camera(self) -> np.ndarray:
        """``(B, 3)`` true fruit centre in the hand-camera frame (m)."""
        if self._x is None:
            self._x = self.camera_pose.apply_inverse(self.fruit_b)
        return self._x


class CameraBody(Protocol):
    """What carries the hand camera: a free-flying body or an arm. ``camera_pose()`` is the true pose."""

    def camera_pose(self) -> SE3: ...

    def apply(self, command: JointCommand) -> None: ...

    def step(self, dt: float) -> None: ...


class FreeFlyingCamera:
    """The seed's free-flying CIH: the "joints" are the six camera-twist coordinates ``[v_c, w_c]`` (camera
    frame), realised exactly. Batched: ``R (B, 3, 3)``, ``t (B, 3)``."""

    def __init__(self, pose0: SE3) -> None:
        R = np.array(pose0.R, float, copy=True)
        t = np.array(pose0.t, float, copy=True)
        if R.ndim == 2:
            R, t = R[None], t[None]
        self.R0, self.t0 = R, t
        self.R, self.t = R.copy(), t.copy()
        self._v = np.zeros_like(t)
        self._w = np.zeros_like(t)

    @property
    def batch(self) -> int:
        return int(self.t.shape[0])

    def reset(self) -> None:
        self.R, self.t = self.R0.copy(), self.t0.copy()
        self._v[:] = 0.0
        self._w[:] = 0.0

    def camera_pose(self) -> SE3:
        return SE3(self.R, self.t)

    def apply(self, command: JointCommand) -> None:
        xi = np.asarray(command.velocity, float).reshape(self.batch, 6)
        self._v, self._w = np.ascontiguousarray(xi[:, :3]), np.ascontiguousarray(xi[:, 3:])

    def step(self, dt: float) -> None:
        self.R, self.t = integrate_body_twist(self.R, self.t, self._v, self._w, dt)


class CitrusWorld:
    """The kinematic citrus world: a camera body and one swaying fruit per trial."""

    def __init__(self, body: CameraBody, scene: CitrusScene) -> None:
        self.body = body
        self.scene = scene
        self.batch = scene.batch
        self._t = 0.0
        self._steps = 0
        self._dt = 0.0
        self._truth: CitrusTruth | None = None

    def reset(self, rng: np.random.Generator) -> None:
        reset = getattr(self.body, "reset", None)
        if reset is not None:
            reset()
        self._t, self._steps = 0.0, 0
        self._truth = None

    @property
    def time_s(self) -> float:
        return self._t

    def apply(self, command: JointCommand) -> None:
        self.body.apply(command)

    def step(self, dt: float) -> None:
        self.body.step(dt)
        self._steps += 1
        self._dt = dt
        self._t = self._steps * dt
        self._truth = None

    def set_time(self, t: float) -> None:
        """The runner's clock (``k * dt``) is the world's time; this keeps them bit-identical."""
        if t != self._t:
            self._truth = None
        self._t = t

    def truth(self) -> CitrusTruth:
        """Ground truth now (computed once per instant; see the module docstring)."""
        tr = self._truth
        if tr is None or tr.t != self._t:
            t = self._t
            tr = self._truth = CitrusTruth(self.body.camera_pose(), self.scene.fruit_position(t), t,
                                           self.scene.motion, self.batch)
        return tr

    def proximity(self) -> np.ndarray:
        """The infrared switch: fruit centre within ``z_prox`` along the optical axis and one fruit radius of it."""
        X = self.truth().fruit_in_camera
        z = X[:, 2]
        near = (z > 0) & (z <= self.scene.z_prox)
        if not near.any():
            return near
        return near & (np.hypot(X[:, 0], X[:, 1]) <= self.scene.fruit.radius)
