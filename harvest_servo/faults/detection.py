"""Faults of one camera's detections (issue 10): each wraps that camera's perception stage and changes the
detections it returns, drawing from its own generator (one draw set per frame, in frame order).

* :class:`DetectionDropout` — each frame, independently with ``probability``, every detection of it is missing
  (per trial of a batched frame).
* :class:`DropoutBursts` — bursts of missing frames: a burst starts in a frame with probability
  ``1 - exp(-rate_hz * dt)`` (``dt`` the time since the previous frame: a Poisson process of rate ``rate_hz``
  while no burst is on) and lasts a geometric number of frames (>= 1) of mean ``mean_length_frames``, the starting
  frame included.
* :class:`PixelOutliers` — each valid detection, with ``probability``, has its centroid moved by
  ``magnitude_px`` in a uniformly random direction (``extra["pixel_outlier"]`` marks it).
* :class:`WrongTarget` — each valid detection, with ``probability``, is the detection of another fruit or a
  distractor ``offset_px`` away in a uniformly random direction, of the same apparent size; its ``fruit_id``
  becomes -1 (unknown) and ``extra["wrong_target"]`` marks it.
* :class:`DepthError` — the depth inputs of every detection are wrong by the factor
  ``f = max(1 + bias_fraction + noise_fraction n, MIN_DEPTH_FACTOR)``, ``n ~ N(0, 1)`` per detection and frame:
  ``depth_m`` (a depth camera's read-out) becomes ``f depth_m`` and the silhouette area ``area_px2 / f^2``, so that
  the size-based depth (Mehta 2016 (5)-(6), ``z ~ 1 / sqrt(area)``) is ``f`` times the fault-free one.
* :class:`FruitLeavesView` — for frames stamped in ``[start_s, start_s + duration_s)`` the fruit is outside the
  image: every detection is missing.

A missing detection keeps its place in the tuple with ``valid = False`` and NaN centroid, area and depth (the
estimators' rule for "no measurement"). Sign convention: centroid offsets are added in pixels (u right, v down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from harvest_servo.errors import require_range
from harvest_servo.faults.base import (
    Delegate,
    FaultNotApplicableError,
    FaultStage,
    Stages,
    drop,
    like,
    shift,
    trial_shape,
    unit_directions,
)
from harvest_servo.stages.perception import Perception
from harvest_servo.stages.records import Detection, Frame

#: DepthError's factor never goes below this (a depth cannot change sign).
MIN_DEPTH_FACTOR = 0.05


class _DetectionFault:
    """Base of the detection faults: ``camera`` names the camera whose perception stage is wrapped."""

    stage: ClassVar[FaultStage] = FaultStage.PERCEPTION
    kind: ClassVar[str] = "detection_fault"
    camera: str

    def apply(self, stages: Stages, rng: np.random.Generator) -> Stages:
        stages.camera_index(self.camera, self.kind)
        inner = stages.perception.get(self.camera)
        if inner is None:
            raise FaultNotApplicableError(f"{self.kind}.camera = {self.camera!r} has no perception stage")
        return stages.with_perception(self.camera, self.kind, FaultyPerception(inner, self, rng))

    def start(self) -> object:
        """Per-run state of the fault (None where it has none)."""
        return None

    def change(self, frame: Frame, dets: tuple[Detection, ...], rng: np.random.Generator,
               state: object) -> tuple[Detection, ...]:
        raise NotImplementedError


class FaultyPerception(Delegate):
    """A perception stage whose detections go through ``fault`` (drawing from ``rng``, its own generator)."""

    def __init__(self, inner: Perception, fault: _DetectionFault, rng: np.random.Generator) -> None:
        super().__init__(inner)
        self.fault, self.rng = fault, rng
        self.state = fault.start()

    def detect(self, frame: Frame, rng: np.random.Generator) -> tuple[Detection, ...]:
        return self.fault.change(frame, self.inner.detect(frame, rng), self.rng, self.state)


@dataclass(frozen=True)
class DetectionDropout(_DetectionFault):
    """Every detection of a frame missing with ``probability`` in [0, 1] (independently per frame and trial)."""

    probability: float
    camera: str = "cih"
    kind: ClassVar[str] = "detection_dropout"

    def __post_init__(self) -> None:
        require_range("probability", self.probability, 0.0, 1.0)

    def change(self, frame: Frame, dets: tuple[Detection, ...], rng: np.random.Generator,
               state: object) -> tuple[Detection, ...]:
        missing = rng.random(trial_shape(dets)) < self.probability
        return tuple(drop(d, missing) for d in dets)


@dataclass
class _BurstState:
    remaining: np.ndarray | None = None
    last_stamp_s: float = math.nan


@dataclass(frozen=True)
class DropoutBursts(_DetectionFault):
    """Bursts of missing frames: Poisson starts at ``rate_hz`` (1/s, [0, 1e4]), geometric lengths of mean
    ``mean_length_frames`` ([1, 1e6] frames)."""

    rate_hz: float
    mean_length_frames: float
    camera: str = "cih"
    kind: ClassVar[str] = "dropout_bursts"

    def __post_init__(self) -> None:
        require_range("rate_hz", self.rate_hz, 0.0, 1e4)
        require_range("mean_length_frames", self.mean_length_frames, 1.0, 1e6)

    def start(self) -> _BurstState:
        return _BurstState()

    def change(self, frame: Frame, dets: tuple[Detection, ...], rng: np.random.Generator,
               state: object) -> tuple[Detection, ...]:
        assert isinstance(state, _BurstState)
        shape = trial_shape(dets)
        if state.remaining is None or state.remaining.shape != shape:
            state.remaining = np.zeros(shape, np.int64)
        gap = frame.stamp_s - state.last_stamp_s if math.isfinite(state.last_stamp_s) else 0.0
        state.last_stamp_s = frame.stamp_s
        p_start = -math.expm1(-self.rate_hz * max(gap, 0.0))
        starts = (rng.random(shape) < p_start) & (state.remaining == 0)
        lengths = rng.geometric(1.0 / self.mean_length_frames, shape)
        state.remaining = np.where(starts, lengths, state.remaining)
        missing = state.remaining > 0
        state.remaining = state.remaining - missing
        return tuple(drop(d, missing) for d in dets)


def _displace(dets: tuple[Detection, ...], rng: np.random.Generator, probability: float, distance_px: float,
              tag: str) -> list[tuple[np.ndarray, Detection]]:
    """``(hit, moved)`` per detection: ``hit`` its valid trials drawn with ``probability``, ``moved`` the detection
    with those trials' centroids moved ``distance_px`` in a uniformly random direction (``extra[tag]`` = ``hit``).
    Draws per detection, in order: the hits, then the directions."""
    out = []
    for d in dets:
        shape = np.shape(d.valid)
        hit = (rng.random(shape) < probability) & np.asarray(d.valid, bool)
        delta = distance_px * unit_directions(rng, shape)
        out.append((hit, shift(d, hit, delta, tag)))
    return out


@dataclass(frozen=True)
class PixelOutliers(_DetectionFault):
    """A valid detection's centroid moved by ``magnitude_px`` ((0, 1e5] px) with ``probability`` in [0, 1]."""

    probability: float
    magnitude_px: float
    camera: str = "cih"
    kind: ClassVar[str] = "pixel_outliers"
    tag: ClassVar[str] = "pixel_outlier"

    def __post_init__(self) -> None:
        require_range("probability", self.probability, 0.0, 1.0)
        require_range("magnitude_px", self.magnitude_px, 0.0, 1e5, lo_open=True)

    def change(self, frame: Frame, dets: tuple[Detection, ...], rng: np.random.Generator,
               state: object) -> tuple[Detection, ...]:
        return tuple(moved for _, moved in _displace(dets, rng, self.probability, self.magnitude_px, self.tag))


@dataclass(frozen=True)
class WrongTarget(_DetectionFault):
    """A valid detection replaced, with ``probability`` in [0, 1], by the detection of another fruit (or a
    distractor) ``offset_px`` ((0, 1e5] px) away, of the same apparent size and unknown identity."""

    probability: float
    offset_px: float = 60.0
    camera: str = "cih"
    kind: ClassVar[str] = "wrong_target"
    tag: ClassVar[str] = "wrong_target"

    def __post_init__(self) -> None:
        require_range("probability", self.probability, 0.0, 1.0)
        require_range("offset_px", self.offset_px, 0.0, 1e5, lo_open=True)

    def change(self, frame: Frame, dets: tuple[Detection, ...], rng: np.random.Generator,
               state: object) -> tuple[Detection, ...]:
        return tuple(replace(moved, fruit_id=-1) if hit.any() else moved
                     for hit, moved in _displace(dets, rng, self.probability, self.offset_px, self.tag))


@dataclass(frozen=True)
class DepthError(_DetectionFault):
    """Depth inputs wrong by ``f = 1 + bias_fraction + noise_fraction n`` (bias in [-0.9, 10], noise std in
    [0, 10]; ``f >= MIN_DEPTH_FACTOR``): ``depth_m * f``, ``area_px2 / f^2``."""

    bias_fraction: float
    noise_fraction: float = 0.0
    camera: str = "cih"
    kind: ClassVar[str] = "depth_error"

    def __post_init__(self) -> None:
        require_range("bias_fraction", self.bias_fraction, -0.9, 10.0)
        require_range("noise_fraction", self.noise_fraction, 0.0, 10.0)

    def change(self, frame: Frame, dets: tuple[Detection, ...], rng: np.random.Generator,
               state: object) -> tuple[Detection, ...]:
        out = []
        for d in dets:
            shape = np.shape(d.valid)
            f = np.maximum(1.0 + self.bias_fraction + self.noise_fraction * rng.standard_normal(shape),
                           MIN_DEPTH_FACTOR)
            depth = np.asarray(d.depth_m, float) * f
            area = np.asarray(d.area_px2, float) / (f * f)
            out.append(replace(d, depth_m=like(d.depth_m, depth), area_px2=like(d.area_px2, area),
                               extra={**d.extra, "depth_factor": f}))
        return tuple(out)


@dataclass(frozen=True)
class FruitLeavesView(_DetectionFault):
    """No detection in frames stamped in ``[start_s, start_s + duration_s)`` (s; start in [0, 1e6], duration in
    (0, 1e6])."""

    start_s: float
    duration_s: float
    camera: str = "cih"
    kind: ClassVar[str] = "fruit_leaves_view"

    def __post_init__(self) -> None:
        require_range("start_s", self.start_s, 0.0, 1e6)
        require_range("duration_s", self.duration_s, 0.0, 1e6, lo_open=True)

    def change(self, frame: Frame, dets: tuple[Detection, ...], rng: np.random.Generator,
               state: object) -> tuple[Detection, ...]:
        if not self.start_s <= frame.stamp_s < self.start_s + self.duration_s:
            return dets
        return tuple(drop(d, np.ones(np.shape(d.valid), bool)) for d in dets)


__all__ = ["MIN_DEPTH_FACTOR", "DepthError", "DetectionDropout", "DropoutBursts", "FaultyPerception",
           "FruitLeavesView", "PixelOutliers", "WrongTarget"]
