"""What every fault model shares: the stages it may wrap (:class:`Stages`), the order in which kinds are applied
(:class:`FaultStage`), the error a fault raises when it cannot wrap what it is given, a delegating wrapper base and
the helpers that change a (possibly batched) :class:`~harvest_servo.stages.records.Detection`.

A fault is a frozen record of plain SI parameters with ``apply(stages, rng) -> stages``: it returns the stages with
the one it acts on wrapped (same protocol) and leaves the others as they are. Its random draws come from ``rng``
alone, a generator of its own (:func:`harvest_servo.faults.compose.fault_generators`), never from the run's
generator, so that adding a fault does not change the draws of the other stages.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Protocol

import numpy as np

from harvest_servo.errors import ConfigurationError
from harvest_servo.stages.camera import Camera
from harvest_servo.stages.estimator import Estimator
from harvest_servo.stages.perception import Perception
from harvest_servo.stages.records import ByName, Detection
from harvest_servo.stages.robot import Robot
from harvest_servo.stages.world import World


class FaultNotApplicableError(ConfigurationError):
    """A fault cannot act on the stages it was given (no such camera, a world without a fruit-motion model, ...)."""


class FaultStage(ByName, IntEnum):
    """Where a fault acts; faults are applied in this order (a world model is replaced before anything wraps it)."""

    WORLD_MODEL = 0  # the world's own model (the fruit motion of a gust)
    ACTUATOR = 1  # the joint command the world receives
    ENCODER = 2  # the robot's state (encoders, camera pose)
    CAMERA = 3  # the frames a camera delivers
    PERCEPTION = 4  # the detections of one camera
    ARRIVAL = 5  # when frames reach the estimator


@dataclass(frozen=True)
class Stages:
    """The stages a fault may wrap: the world, the robot, the cameras (in the runner's order), the perception stage
    of each camera (by camera name) and the estimator. ``None`` where a caller builds that stage itself."""

    world: World | None
    robot: Robot | None
    cameras: tuple[Camera, ...]
    perception: Mapping[str, Perception]
    estimator: Estimator | None

    def camera_index(self, name: str, fault: str) -> int:
        names = [c.name for c in self.cameras]
        if name not in names:
            raise FaultNotApplicableError(f"{fault}.camera = {name!r} is not a camera of this run; choose one of "
                                          f"{names}")
        return names.index(name)

    def with_camera(self, name: str, fault: str, camera: Camera) -> Stages:
        cams = list(self.cameras)
        cams[self.camera_index(name, fault)] = camera
        return dataclasses.replace(self, cameras=tuple(cams))

    def wrap_camera(self, name: str, fault: str, wrap: Callable[[Camera], Camera]) -> Stages:
        """The stages with camera ``name`` replaced by ``wrap(camera)``."""
        return self.with_camera(name, fault, wrap(self.cameras[self.camera_index(name, fault)]))

    def with_perception(self, name: str, fault: str, perception: Perception) -> Stages:
        self.camera_index(name, fault)
        if name not in self.perception:
            raise FaultNotApplicableError(f"{fault}.camera = {name!r} has no perception stage")
        return dataclasses.replace(self, perception={**self.perception, name: perception})


class Fault(Protocol):
    """A fault model: plain SI parameters, the stage it acts on, and how it wraps that stage."""

    stage: FaultStage

    def apply(self, stages: Stages, rng: np.random.Generator) -> Stages: ...


class Delegate:
    """A wrapper that forwards every attribute it does not define to ``inner`` (the stage it wraps), so that a
    wrapped stage keeps the optional hooks the runner and the recorders look up (``set_time``, ``body``,
    ``proximity``, ``infos``, ...)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner

    def __getattr__(self, name: str) -> Any:
        if name == "inner":  # not yet set (copy, unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)


class CameraWrapper(Delegate):
    """A delegating camera: its name, period and latency are those of the camera it wraps."""

    @property
    def name(self) -> str:
        return str(self.inner.name)

    @property
    def period_s(self) -> float | None:
        return self.inner.period_s  # type: ignore[no-any-return]

    @property
    def latency_s(self) -> float:
        return float(self.inner.latency_s)


# --- detections --------------------------------------------------------------------------------------------------
def trial_shape(dets: tuple[Detection, ...]) -> tuple[int, ...]:
    """The trial dimensions of a frame's detections: ``(B,)`` for a batched frame, ``()`` for a single robot."""
    return np.shape(dets[0].valid) if dets else ()


def like(original: object, value: np.ndarray) -> Any:
    """``value`` in the form of ``original``: a Python scalar where the original was one."""
    if not isinstance(original, np.ndarray) and np.ndim(value) == 0:
        return value.item()
    return value


def drop(det: Detection, mask: np.ndarray | bool) -> Detection:
    """``det`` with the trials in ``mask`` missing: not valid, centroid, area and depth NaN."""
    m = np.asarray(mask, bool)
    if not m.any():
        return det
    valid = np.asarray(det.valid, bool) & ~m
    c = np.asarray(det.centroid_px, float)
    c = np.where(m[..., None], np.nan, c) if c.ndim > m.ndim else c
    area = np.where(m, np.nan, np.asarray(det.area_px2, float))
    depth = np.where(m, np.nan, np.asarray(det.depth_m, float))
    return dataclasses.replace(det, valid=like(det.valid, valid), centroid_px=c, area_px2=like(det.area_px2, area),
                               depth_m=like(det.depth_m, depth))


def shift(det: Detection, mask: np.ndarray, delta_px: np.ndarray, tag: str) -> Detection:
    """``det`` with the centroid of the trials in ``mask`` moved by ``delta_px`` (..., 2) and ``extra[tag]`` the
    mask (which trials the fault changed)."""
    m = np.asarray(mask, bool)
    c = np.asarray(det.centroid_px, float)
    moved = np.where(m[..., None], c + delta_px, c)
    return dataclasses.replace(det, centroid_px=moved, extra={**det.extra, tag: m})


def unit_directions(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Directions uniform on the circle, shape ``shape + (2,)``."""
    th = rng.uniform(0.0, 2.0 * np.pi, shape)
    return np.stack([np.cos(th), np.sin(th)], -1)


__all__ = ["CameraWrapper", "Delegate", "Fault", "FaultNotApplicableError", "FaultStage", "Stages", "drop", "like",
           "shift", "trial_shape", "unit_directions"]
