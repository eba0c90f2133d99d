"""The citrus node core (Mehta, MacKunis, Burks 2016): the configured loop of ``runs/citrus.py`` driven by messages
instead of a simulated clock, for an arm with a velocity interface (one camera twist per hand-camera image).

Per hand-camera (CIH) image: colour detection (:class:`~harvest_servo.perception.color_detector.ColorDetector`) ->
:class:`~harvest_servo.estimation.citrus_estimator.CitrusEstimator` (the fixed camera's localisation (4)-(6) of its
newest image, expressed in the CIH frame with the camera pose from tf, the input of (9); the CIH centroid and its
size-based depth (5)-(6)) -> :class:`~harvest_servo.control.rotate_then_translate.RotateThenTranslate` (robust
rotation (12), then robust translation (20) + (23)) -> :class:`~harvest_servo.safety.stage.SafetyStage` (limits) ->
:class:`~harvest_servo.node.watchdog.Watchdog` (staleness, clock jumps, smooth halt). Fixed-camera images only
update the localisation. The controller's ``dt`` is the time since the previous command (clamped to the camera
period's range ``[period / 4, timeout]``); a halt step's ``dt`` is at most the watchdog timer's period
``tick_period_s`` (half the camera period), so that a halt decelerates at ``v_decel`` from the last command.

Sign convention: the output is the camera twist ``[v_c, w_c]`` (m/s, rad/s) in the CIH optical frame (x right, y
down, z along the optical axis), as (12), (20), (23); ``frame_id`` names that frame. The node is one robot
(``B = 1``); the config's ``world`` section is not used here except by the simulator.

Clock: ``clock()`` is read once at the start of a step (``now``, for staleness and ``dt``) and once at its end (the
command's stamp); latency = command stamp - image stamp.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.config.presets import (
    camera_section,
    to_camera,
    to_fruit,
    to_limits,
    to_pose,
    to_robust_gains,
    to_switching,
)
from harvest_servo.config.schema import RunConfig
from harvest_servo.control.rotate_then_translate import RotateThenTranslate
from harvest_servo.errors import ConfigurationError
from harvest_servo.estimation.citrus_estimator import CitrusEstimator
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.twist import Twist
from harvest_servo.logs.runlog import camera_frame
from harvest_servo.node.records import CameraInfoRecord, CameraPose, ImageRecord, NodeOutput, NodeStatus
from harvest_servo.node.watchdog import Watchdog, WatchdogLimits
from harvest_servo.perception.color_detector import ColorDetector
from harvest_servo.safety.stage import SafetyStage
from harvest_servo.stages.records import Command, CommandKind, Detection, Frame, Phase, RobotState, Status

HAND, FIXED = "hand", "fixed"
_EST_NAMES = {HAND: "cih", FIXED: "fixed"}
LATENCY_WINDOW = 3000


def _percentile(x: list[float], q: float) -> float | None:
    return float(np.percentile(np.asarray(x), q)) if x else None


class CitrusNodeCore:
    """One citrus robot driven by messages. ``cfg`` a validated config with cameras ``hand`` and ``fixed``
    (controller ``robust_citrus`` or ``nonrobust_citrus``); ``clock`` the node's clock (s)."""

    CAMERAS = (HAND, FIXED)

    def __init__(self, cfg: RunConfig, *, clock: Callable[[], float] = time.time,
                 rng: np.random.Generator | None = None) -> None:
        if cfg.controller.kind not in ("robust_citrus", "nonrobust_citrus"):
            raise ConfigurationError(f"controller.kind = {cfg.controller.kind!r}: the citrus node runs "
                                     "'robust_citrus' or 'nonrobust_citrus'")
        for name in self.CAMERAS:
            camera_section(cfg, name)
        self.cfg, self.clock = cfg, clock
        self.rng = rng if rng is not None else np.random.default_rng(cfg.seed)
        lim = to_limits(cfg)
        self.watchdog = Watchdog(WatchdogLimits(lim.timeout_s, lim.v_decel, lim.w_decel))
        self.period_s = 1.0 / cfg.cameras[HAND].rate_hz
        self.tick_period_s = self.period_s / 2  # the watchdog timer of a wrapper: twice the camera rate
        self.frame_ids = {n: camera_frame(n) for n in self.CAMERAS}
        self.models: dict[str, PinholeCamera] = {n: to_camera(cfg, n) for n in self.CAMERAS}
        self.fixed_pose: SE3 = to_pose(cfg, FIXED)
        self.detector = ColorDetector()
        self.latencies: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self.counts = {"images": 0, "commands": 0, "halts": 0, "time_jumps": 0}
        self._build()

    # --- set-up ---------------------------------------------------------------------------------------------------
    def _build(self) -> None:
        cfg, cam = self.cfg, self.models[HAND]
        self.estimator = CitrusEstimator(cam, to_fruit(cfg), 1, fixed_camera=(self.models[FIXED], self.fixed_pose),
                                         depth_range_m=tuple(cfg.estimator.depth_range_m))  # type: ignore[arg-type]
        self.controller = RotateThenTranslate(cam, to_robust_gains(cfg), to_switching(cfg), 1)
        self.safety = SafetyStage(to_limits(cfg))
        self.reset()

    def reset(self) -> None:
        """Forget every measurement and command (also after a clock jump)."""
        self.estimator.reset()
        self.controller.reset()
        self.safety.reset()
        self.watchdog.reset()
        self._pending: dict[str, tuple[Frame, tuple[Detection, ...]]] = {}
        self._hand_stamp = float("nan")
        self._last_cmd_t: float | None = None
        self._v, self._w = np.zeros(3), np.zeros(3)
        self._halted = False
        self.node_status = NodeStatus.WAITING

    def set_camera_info(self, info: CameraInfoRecord) -> None:
        """A camera model from the wire (CameraInfo); the stages are rebuilt when it differs from the one in use."""
        if info.camera not in self.models:
            raise ConfigurationError(f"camera {info.camera!r} is not one of {list(self.CAMERAS)}")
        if info.frame_id:
            self.frame_ids[info.camera] = info.frame_id
        old = self.models[info.camera]
        if (old.K.tolist(), old.distortion, old.width, old.height) != (info.model.K.tolist(), info.model.distortion,
                                                                      info.model.width, info.model.height):
            self.models[info.camera] = info.model
            self._build()

    def set_fixed_pose(self, pose: SE3) -> None:
        """The fixed camera's pose in the base frame (from tf; the config's extrinsics until then)."""
        if not np.allclose(pose.matrix(), self.fixed_pose.matrix(), atol=1e-9):
            self.fixed_pose = pose
            self._build()

    # --- steps ----------------------------------------------------------------------------------------------------
    def on_image(self, image: ImageRecord, pose: CameraPose | None) -> NodeOutput | None:
        """An image arrived; a hand-camera image gives a command (``None`` for a fixed-camera image)."""
        if image.camera not in self.models:
            raise ConfigurationError(f"camera {image.camera!r} is not one of {list(self.CAMERAS)}")
        self.counts["images"] += 1
        frame = Frame(_EST_NAMES[image.camera], float(image.stamp_s), self.models[image.camera],
                      image=image.rgb, depth=image.depth)
        dets = self.detector.detect(frame, self.rng)
        self._pending[_EST_NAMES[image.camera]] = (frame, dets)
        if image.camera != HAND:
            return None
        return self._step(pose, image_stamp=float(image.stamp_s), detections={HAND: dets})

    def tick(self, pose: CameraPose | None) -> NodeOutput:
        """The watchdog's timer: a halt command while the stream is stale (``publish`` False otherwise)."""
        return self._step(pose, image_stamp=None, detections={})

    def _step(self, pose: CameraPose | None, *, image_stamp: float | None,
              detections: dict[str, tuple[Detection, ...]]) -> NodeOutput:
        now = float(self.clock())
        if self.watchdog.time_jump(now):
            self.counts["time_jumps"] += 1
            v, w = self._v, self._w
            self.reset()
            self.watchdog.time_jump(now)
            self._v, self._w = v, w
            self.node_status = NodeStatus.TIME_JUMP
            return self._halt(now, self.tick_period_s, Status.STALE, NodeStatus.TIME_JUMP, detections)
        if image_stamp is not None:
            self._hand_stamp = max(image_stamp, self._hand_stamp) if np.isfinite(self._hand_stamp) else image_stamp
        dt = self.period_s if self._last_cmd_t is None else now - self._last_cmd_t
        dt = float(np.clip(dt, self.period_s / 4, self.watchdog.limits.timeout_s))
        if self.watchdog.stale(self._hand_stamp, now):
            if not np.isfinite(self._hand_stamp):
                return self._out(now, False, NodeStatus.WAITING, Status.OK, detections)
            # one halt step per timer tick: the first one starts from the last command, never a jump to zero
            return self._halt(now, min(dt, self.tick_period_s), Status.STALE, NodeStatus.HALTING, detections)
        if image_stamp is None:  # fresh images drive the commands; the timer only halts
            return self._out(now, False, self.node_status, Status.OK, detections)
        if pose is None:
            return self._out(now, False, NodeStatus.WAITING, Status.OK, detections)
        P = pose.pose
        robot = RobotState(SE3(np.asarray(P.R, float)[None], np.asarray(P.t, float)[None]),
                           proximity=np.array([pose.proximity]), time_s=now)
        arrived, self._pending = self._pending, {}
        estimate = self.estimator.update(arrived, robot, now)
        cmd: Command = self.controller.step(estimate, robot, now, dt)
        safe = self.safety.filter(cmd, estimate, robot, now, dt)
        if safe.kind is CommandKind.TWIST and safe.twist is not None:
            v = np.asarray(safe.twist.v, float).reshape(3)
            w = np.asarray(safe.twist.w, float).reshape(3)
        else:
            v, w = np.zeros(3), np.zeros(3)
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(w))):  # the safety stage already guarantees this
            v, w = np.zeros(3), np.zeros(3)
        self._v, self._w, self._halted = v, w, False
        self._last_cmd_t = now
        status = Status(int(np.asarray(safe.status).reshape(-1)[0]))
        phase = Phase(int(np.asarray(safe.phase).reshape(-1)[0])) if safe.phase is not None else None
        self.node_status = NodeStatus.RUNNING
        target = np.asarray(estimate.position_m, float).reshape(-1, 3)[0]
        errors = {k: float(np.linalg.norm(np.asarray(e, float).reshape(-1))) for k, e in safe.errors.items()}
        out = self._out(now, True, NodeStatus.RUNNING, status, detections, phase=phase, target=target,
                        errors=errors, image_stamp=image_stamp)
        self.counts["commands"] += 1
        return out

    def _halt(self, now: float, dt: float, status: Status, node_status: NodeStatus,
              detections: dict[str, tuple[Detection, ...]]) -> NodeOutput:
        if self._halted:  # the zero command went out already: nothing more
            self.node_status = NodeStatus.HALTED
            return self._out(now, False, NodeStatus.HALTED, status, detections)
        self._v, self._w = self.watchdog.halt(self._v, self._w, dt)
        self._last_cmd_t = now
        if not (np.any(self._v) or np.any(self._w)):
            self._halted = True
            self.counts["halts"] += 1
        self.node_status = node_status
        self.counts["commands"] += 1
        return self._out(now, True, node_status, status, detections)

    def _out(self, now: float, publish: bool, node_status: NodeStatus, status: Status,
             detections: dict[str, tuple[Detection, ...]], *, phase: Phase | None = None,
             target: np.ndarray | None = None, errors: dict[str, float] | None = None,
             image_stamp: float | None = None) -> NodeOutput:
        stamp = float(self.clock()) if publish else now
        latency = float("nan")
        if publish and image_stamp is not None:
            latency = stamp - image_stamp
            self.latencies.append(latency)
        return NodeOutput(stamp, publish, node_status, status, self.frame_ids[HAND], self._v.copy(), self._w.copy(),
                          None, phase, latency, float("nan") if image_stamp is None else image_stamp, detections,
                          np.full(3, np.nan) if target is None else target, errors or {})

    # --- reporting ------------------------------------------------------------------------------------------------
    def twist(self, out: NodeOutput) -> Twist:
        return Twist(out.v, out.w, out.frame_id)

    def latency_stats(self) -> dict[str, float | int | None]:
        """Median and p99 of image stamp -> command stamp (s) over the last :data:`LATENCY_WINDOW` commands."""
        lat = list(self.latencies)
        return {"latency_median_s": _percentile(lat, 50), "latency_p99_s": _percentile(lat, 99),
                "latency_max_s": max(lat) if lat else None, "latency_count": len(lat)}


__all__ = ["FIXED", "HAND", "LATENCY_WINDOW", "CitrusNodeCore"]
