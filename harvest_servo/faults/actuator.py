"""Faults of the robot's actuators and encoders (issue 10).

* :class:`ActuatorDeadband` — on the :class:`~harvest_servo.stages.records.JointCommand` the world receives: a
  joint velocity with ``|qdot_i| < threshold`` is realised as 0; a joint position command that moves a joint by
  less than ``threshold`` from the previous one is not realised (the previous position is held). Units are the
  joint's own (rad/s or m/s; for the free-flying camera the six twist coordinates ``[v (m/s), w (rad/s)]``).
* :class:`ActuatorSaturation` — each joint velocity clipped to ``[-limit, limit]`` (per joint: the direction of
  the joint vector is not preserved, as a real amplifier saturates); position commands pass unchanged.
* :class:`EncoderNoise` — what the robot reads of itself: a robot on a jointed body (``world.body.q``) reads
  ``q + n``, ``n ~ N(0, sigma_rad)`` per revolute and ``N(0, sigma_m)`` per prismatic joint, and computes its
  camera pose from the noisy reading through its own model (so the command is resolved there too); a robot
  without joints (the free-flying camera) reads its camera pose with ``R exp(n_w)``, ``n_w ~ N(0, sigma_rad I)``
  (camera frame), and ``t + n_t``, ``n_t ~ N(0, sigma_m I)`` (base frame).

Each draws from its own generator (encoder noise once per robot-state read, in tick order).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from harvest_servo.errors import require_range
from harvest_servo.faults.base import Delegate, FaultNotApplicableError, FaultStage, Stages
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3
from harvest_servo.stages.records import Command, JointCommand, RobotState


class ActuatedWorld(Delegate):
    """A world whose joint commands go through ``transform`` before it realises them."""

    def __init__(self, inner: Any, transform: Any) -> None:
        super().__init__(inner)
        self.transform = transform

    def apply(self, command: JointCommand) -> None:
        self.inner.apply(self.transform(command))


def _need_world(stages: Stages, kind: str) -> Any:
    if stages.world is None:
        raise FaultNotApplicableError(f"{kind} needs the world stage (it acts on the joint command the world "
                                      "receives)")
    return stages.world


class _ActuatorFault:
    """Base of the actuator faults: the world realises ``transform()(command)`` of each joint command."""

    stage: ClassVar[FaultStage] = FaultStage.ACTUATOR
    kind: ClassVar[str] = "actuator_fault"

    def transform(self) -> Callable[[JointCommand], JointCommand]:
        """A fresh transform of the joint commands (its state, if any, is this run's)."""
        raise NotImplementedError

    def apply(self, stages: Stages, rng: np.random.Generator) -> Stages:
        return dataclasses.replace(stages, world=ActuatedWorld(_need_world(stages, self.kind), self.transform()))


@dataclass(frozen=True)
class ActuatorDeadband(_ActuatorFault):
    """Joint commands smaller than ``threshold`` ([0, 1e3], the joint's units) are not realised."""

    threshold: float
    kind: ClassVar[str] = "actuator_deadband"

    def __post_init__(self) -> None:
        require_range("threshold", self.threshold, 0.0, 1e3)

    def transform(self) -> Callable[[JointCommand], JointCommand]:
        held: list[np.ndarray] = []

        def transform(cmd: JointCommand) -> JointCommand:
            out = cmd
            if cmd.velocity is not None:
                v = np.asarray(cmd.velocity, float)
                out = dataclasses.replace(out, velocity=np.where(np.abs(v) < self.threshold, 0.0, v))
            if cmd.position is not None:
                q = np.asarray(cmd.position, float)
                if held and held[0].shape == q.shape:
                    q = np.where(np.abs(q - held[0]) < self.threshold, held[0], q)
                held[:] = [q]
                out = dataclasses.replace(out, position=q)
            return out

        return transform


@dataclass(frozen=True)
class ActuatorSaturation(_ActuatorFault):
    """Each joint velocity clipped to ``[-limit, limit]`` (``limit`` in (0, 1e3], the joint's units)."""

    limit: float
    kind: ClassVar[str] = "actuator_saturation"

    def __post_init__(self) -> None:
        require_range("limit", self.limit, 0.0, 1e3, lo_open=True)

    def transform(self) -> Callable[[JointCommand], JointCommand]:
        def transform(cmd: JointCommand) -> JointCommand:
            if cmd.velocity is None:
                return cmd
            v = np.asarray(cmd.velocity, float)
            return dataclasses.replace(cmd, velocity=np.clip(v, -self.limit, self.limit))

        return transform


class _EncoderBody(Delegate):
    def __init__(self, inner: Any, q: np.ndarray) -> None:
        super().__init__(inner)
        self.q = q


class _EncoderWorld(Delegate):
    """The world as the robot's encoders read it: ``body.q`` noisy, everything else true."""

    def __init__(self, inner: Any, q: np.ndarray) -> None:
        super().__init__(inner)
        self.body = _EncoderBody(inner.body, q)


class NoisyEncoders(Delegate):
    """A robot stage whose self-measurement is noisy (see :class:`EncoderNoise`)."""

    def __init__(self, inner: Any, fault: EncoderNoise, rng: np.random.Generator) -> None:
        super().__init__(inner)
        self.fault, self.rng = fault, rng
        chain = getattr(getattr(inner, "model", None), "chain", None)
        types = getattr(chain, "joint_types", None)
        self._prismatic = None if types is None else np.array([str(getattr(j, "value", j)) == "prismatic"
                                                               for j in types])

    def _sigma(self, n: int) -> np.ndarray:
        f = self.fault
        if self._prismatic is None or self._prismatic.shape != (n,):
            return np.full(n, f.sigma_rad)
        return np.where(self._prismatic, f.sigma_m, f.sigma_rad)

    def state(self, world: Any, t: float) -> RobotState:
        body = getattr(world, "body", None)
        q = getattr(body, "q", None)
        if q is not None:
            q = np.asarray(q, float)
            noisy = q + self._sigma(q.shape[-1]) * self.rng.standard_normal(q.shape)
            return self.inner.state(_EncoderWorld(world, noisy), t)  # type: ignore[no-any-return]
        s: RobotState = self.inner.state(world, t)
        P = s.camera_pose
        R, tr = np.asarray(P.R, float), np.asarray(P.t, float)
        dw = self.fault.sigma_rad * self.rng.standard_normal(tr.shape)
        dt = self.fault.sigma_m * self.rng.standard_normal(tr.shape)
        out = dataclasses.replace(s, camera_pose=SE3(R @ exp_so3(dw), tr + dt))
        if s.q is not None:
            qs = np.asarray(s.q, float)
            out = dataclasses.replace(out, q=qs + self._sigma(qs.shape[-1]) * self.rng.standard_normal(qs.shape))
        return out

    def command(self, command: Command, state: RobotState, dt: float) -> JointCommand:
        return self.inner.command(command, state, dt)  # type: ignore[no-any-return]


@dataclass(frozen=True)
class EncoderNoise:
    """Noise on what the robot reads of itself: ``sigma_rad`` ([0, 1] rad, revolute joints and the camera's
    orientation) and ``sigma_m`` ([0, 1] m, prismatic joints and the camera's position)."""

    sigma_rad: float
    sigma_m: float = 0.0
    stage: ClassVar[FaultStage] = FaultStage.ENCODER
    kind: ClassVar[str] = "encoder_noise"

    def __post_init__(self) -> None:
        require_range("sigma_rad", self.sigma_rad, 0.0, 1.0)
        require_range("sigma_m", self.sigma_m, 0.0, 1.0)

    def apply(self, stages: Stages, rng: np.random.Generator) -> Stages:
        if stages.robot is None:
            raise FaultNotApplicableError(f"{self.kind} needs the robot stage")
        return dataclasses.replace(stages, robot=NoisyEncoders(stages.robot, self, rng))


__all__ = ["ActuatedWorld", "ActuatorDeadband", "ActuatorSaturation", "EncoderNoise", "NoisyEncoders"]
