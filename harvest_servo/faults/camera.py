"""Faults of a camera's frames (issue 10): frozen frames, extra latency with jitter, and a calibration offset of a
fixed camera (the Wang dislocation). Each wraps the named camera (same protocol; the wrapped camera is still asked
for every capture, so the run's own random draws and a world's capture log are those of the fault-free run).

* :class:`FrozenFrames` — at a capture outside a freeze, with ``probability``, a freeze starts: this capture and the
  next ``length_frames - 1`` deliver the previous frame again, with its old stamp (``restamp = False``: the frame
  looks as old as it is) or stamped now (``restamp = True``: an old image with a fresh time stamp, the harder case).
* :class:`CameraLatency` — each frame arrives ``latency_s + jitter_s u`` later than the camera's own latency
  (``u ~ U(0, 1)`` per frame): the camera stamps the later ``arrival_s`` and an estimator wrapper
  (:class:`ArrivalOrder`) holds every frame of that camera until its arrival. Frames may then arrive out of order;
  among the frames of the camera that have arrived at a controller tick the estimator gets the newest capture, and
  with ``drop_older`` (the default) a frame older than one already delivered is dropped; without it, the last
  frame to arrive is delivered even when it is older (the estimate's ``stamp_s`` can then go back in time).
* :class:`CalibrationOffset` — the camera's true pose differs from the pose the robot believes:
  ``R_true = exp(rotation_rad) R_believed``, ``t_true = t_believed + translation_m`` (base frame; the convention of
  :meth:`~harvest_servo.worlds.tomato_rig.CameraRig.eth_pose_true`). A camera with a ``pose`` field (the citrus
  fixed camera) observes from the true pose; a localiser that reports the fruit position through the believed
  calibration (``extra["position_b"]``, the citrus ``seed_bias`` source) reports
  ``m_hat = R_bel R_true^T (m - t_true) + t_bel``; the tomato world's ETH camera takes :meth:`true_pose` of the
  placement's true ETH pose (``runs.tomato``).
"""

from __future__ import annotations

import dataclasses
import heapq
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_finite_array, require_range
from harvest_servo.faults.base import CameraWrapper, Delegate, FaultNotApplicableError, FaultStage, Stages
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3
from harvest_servo.stages.camera import Camera
from harvest_servo.stages.estimator import Estimator
from harvest_servo.stages.records import Detection, Frame, RobotState

#: a frame whose arrival is within this of a tick's time has arrived (s; float rounding of stamp + delays)
ARRIVAL_TOLERANCE_S = 1e-9


# --- frozen frames -----------------------------------------------------------------------------------------------
class FrozenCamera(CameraWrapper):
    """A camera that repeats its previous frame during freezes (see :class:`FrozenFrames`)."""

    def __init__(self, inner: Camera, fault: FrozenFrames, rng: np.random.Generator) -> None:
        super().__init__(inner)
        self.fault, self.rng = fault, rng
        self._last: Frame | None = None
        self._left = 0  # captures of the current freeze still to deliver
        self.frozen = 0  # captures delivered frozen so far

    def capture(self, world: Any, t: float, rng: np.random.Generator) -> Frame:
        fresh = self.inner.capture(world, t, rng)
        if self._left == 0 and self._last is not None and self.rng.random() < self.fault.probability:
            self._left = self.fault.length_frames
        if self._left > 0 and self._last is not None:
            self._left -= 1
            self.frozen += 1
            old = self._last
            stamp = fresh.stamp_s if self.fault.restamp else old.stamp_s
            return replace(old, stamp_s=stamp, arrival_s=fresh.arrival_s)
        self._last = fresh
        return fresh


@dataclass(frozen=True)
class FrozenFrames:
    """Freezes start with ``probability`` in [0, 1] per capture and last ``length_frames`` ([1, 1e6]) captures;
    ``restamp``: frozen frames carry the new stamp (True) or their old one (False)."""

    probability: float
    length_frames: int = 1
    restamp: bool = False
    camera: str = "cih"
    stage: ClassVar[FaultStage] = FaultStage.CAMERA
    kind: ClassVar[str] = "frozen_frames"

    def __post_init__(self) -> None:
        require_range("probability", self.probability, 0.0, 1.0)
        require_range("length_frames", self.length_frames, 1, 1e6)
        if int(self.length_frames) != self.length_frames:
            raise InvalidParameterError(f"length_frames = {self.length_frames!r} must be an integer in [1, 1e6]")

    def apply(self, stages: Stages, rng: np.random.Generator) -> Stages:
        return stages.wrap_camera(self.camera, self.kind, lambda cam: FrozenCamera(cam, self, rng))


# --- latency -----------------------------------------------------------------------------------------------------
class DelayedCamera(CameraWrapper):
    """A camera whose frames arrive ``latency_s + jitter_s u`` later (stamped in ``arrival_s``)."""

    def __init__(self, inner: Camera, fault: CameraLatency, rng: np.random.Generator) -> None:
        super().__init__(inner)
        self.fault, self.rng = fault, rng
        self.delays_s: list[float] = []

    def capture(self, world: Any, t: float, rng: np.random.Generator) -> Frame:
        frame = self.inner.capture(world, t, rng)
        delay = self.fault.latency_s + self.fault.jitter_s * float(self.rng.random())
        self.delays_s.append(delay)
        base = frame.arrival_s if frame.arrival_s is not None else frame.stamp_s + self.inner.latency_s
        return replace(frame, arrival_s=base + delay)


@dataclass
class _Held:
    heap: list[tuple[float, int, Frame, tuple[Detection, ...]]] = field(default_factory=list)
    order: int = 0
    last_stamp_s: float = -np.inf


class ArrivalOrder(Delegate):
    """The estimator stage behind a delayed camera: frames of ``camera`` wait until their ``arrival_s``; of those
    that have arrived at a tick the newest capture is delivered (``drop_older``: one older than a frame already
    delivered is dropped; otherwise the last to arrive is delivered). ``dropped`` counts the frames never
    delivered; ``delivered`` lists ``(t, stamp_s)`` of the frames given to the estimator."""

    def __init__(self, inner: Estimator, camera: str, drop_older: bool) -> None:
        super().__init__(inner)
        self.camera, self.drop_older = camera, bool(drop_older)
        self.dropped = 0
        self.delivered: list[tuple[float, float]] = []
        self._held = _Held()

    def reset(self) -> None:
        self._held = _Held()
        self.dropped = 0
        self.delivered = []
        self.inner.reset()

    def update(self, detections: Mapping[str, tuple[Frame, tuple[Detection, ...]]], robot: RobotState,
               t: float) -> Any:
        h = self._held
        if self.camera in detections:
            frame, dets = detections[self.camera]
            arrival = frame.arrival_s if frame.arrival_s is not None else frame.stamp_s
            heapq.heappush(h.heap, (arrival, h.order, frame, dets))
            h.order += 1
            detections = {k: v for k, v in detections.items() if k != self.camera}
        arrived = []
        while h.heap and h.heap[0][0] <= t + ARRIVAL_TOLERANCE_S:
            _, _, frame, dets = heapq.heappop(h.heap)
            arrived.append((frame, dets))
        if arrived:
            if self.drop_older:
                fresh = [a for a in arrived if a[0].stamp_s > h.last_stamp_s]
                pick = max(fresh, key=lambda a: a[0].stamp_s) if fresh else None
            else:
                pick = arrived[-1]
            self.dropped += len(arrived) - (pick is not None)
            if pick is not None:
                h.last_stamp_s = max(h.last_stamp_s, pick[0].stamp_s)
                self.delivered.append((t, pick[0].stamp_s))
                detections = {**detections, self.camera: pick}
        return self.inner.update(detections, robot, t)


@dataclass(frozen=True)
class CameraLatency:
    """Extra latency ``latency_s`` ([0, 60] s) plus jitter ``jitter_s u`` ([0, 60] s, ``u ~ U(0, 1)``) on the
    frames of ``camera``; ``drop_older``: out-of-order frames older than one delivered are dropped."""

    latency_s: float
    jitter_s: float = 0.0
    drop_older: bool = True
    camera: str = "cih"
    stage: ClassVar[FaultStage] = FaultStage.CAMERA
    kind: ClassVar[str] = "camera_latency"

    def __post_init__(self) -> None:
        require_range("latency_s", self.latency_s, 0.0, 60.0)
        require_range("jitter_s", self.jitter_s, 0.0, 60.0)

    def apply(self, stages: Stages, rng: np.random.Generator) -> Stages:
        if stages.estimator is None:
            raise FaultNotApplicableError(f"{self.kind} needs the estimator stage (frames wait there for their "
                                          "arrival)")
        out = stages.wrap_camera(self.camera, self.kind, lambda cam: DelayedCamera(cam, self, rng))
        return dataclasses.replace(out, estimator=ArrivalOrder(stages.estimator, self.camera, self.drop_older))


# --- calibration offset ------------------------------------------------------------------------------------------
class _MisreportedLocaliser(CameraWrapper):
    """A localiser whose ``extra["position_b"]`` goes through the believed instead of the true calibration."""

    def __init__(self, inner: Camera, believed: SE3, true: SE3) -> None:
        super().__init__(inner)
        self._R = believed.R @ true.R.T
        self._t = believed.t - self._R @ true.t

    def capture(self, world: Any, t: float, rng: np.random.Generator) -> Frame:
        frame = self.inner.capture(world, t, rng)
        dets = []
        for d in frame.projections:
            m = d.extra.get("position_b")
            if m is not None:
                m_hat = np.asarray(m, float) @ self._R.T + self._t
                d = replace(d, extra={**d.extra, "position_b": m_hat})
            dets.append(d)
        return replace(frame, projections=tuple(dets))


@dataclass(frozen=True, eq=False)
class CalibrationOffset:
    """The true pose of ``camera`` is its believed pose with ``R_true = exp(rotation_rad) R``, ``t_true = t +
    translation_m`` (rotation vector, rad, each |component| <= pi; m, each |component| <= 100). ``believed_pose``
    is used for a localiser without a ``pose`` of its own (identity at the base origin when None)."""

    rotation_rad: tuple[float, float, float]
    translation_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    camera: str = "fixed"
    believed_pose: SE3 | None = None
    stage: ClassVar[FaultStage] = FaultStage.CAMERA
    kind: ClassVar[str] = "calibration_offset"

    def __post_init__(self) -> None:
        r = require_finite_array("rotation_rad", self.rotation_rad, (3,))
        t = require_finite_array("translation_m", self.translation_m, (3,))
        for i in range(3):
            require_range(f"rotation_rad[{i}]", r[i], -np.pi, np.pi)
            require_range(f"translation_m[{i}]", t[i], -100.0, 100.0)

    def true_pose(self, believed: SE3) -> SE3:
        """The camera's true pose given the believed one (base frame)."""
        return SE3(exp_so3(np.asarray(self.rotation_rad, float)) @ np.asarray(believed.R, float),
                   np.asarray(believed.t, float) + np.asarray(self.translation_m, float))

    def true_camera(self, cam: Camera) -> Camera:
        """``cam`` observing from its true pose (a camera with a ``pose`` field) or reporting through the believed
        calibration (a localiser)."""
        pose = getattr(cam, "pose", None)
        if isinstance(pose, SE3) and dataclasses.is_dataclass(cam) and not isinstance(cam, type):
            return replace(cam, pose=self.true_pose(pose))  # type: ignore[type-var]
        believed = self.believed_pose if self.believed_pose is not None else SE3.identity()
        return _MisreportedLocaliser(cam, believed, self.true_pose(believed))

    def apply(self, stages: Stages, rng: np.random.Generator) -> Stages:
        return stages.wrap_camera(self.camera, self.kind, self.true_camera)


__all__ = ["ARRIVAL_TOLERANCE_S", "ArrivalOrder", "CalibrationOffset", "CameraLatency", "DelayedCamera",
           "FrozenCamera", "FrozenFrames"]
