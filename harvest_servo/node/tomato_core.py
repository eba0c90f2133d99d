"""The tomato node core (Wang, Chu, Huang, Lian): the dual-camera IBVS harvest event of
:class:`~harvest_servo.scenarios.tomato.TomatoPlacement` driven by messages, for a SCARA with a joint-position
interface (issue 11: "joint commands for arms driven here, the SCARA setpoints of the dual-camera IBVS").

Stages (the placement's belief side): ETH depth image (RGB + depth, m) / EIH image ->
:mod:`~harvest_servo.perception.tomato_pixels` (the colour detector; ETH mask depth) ->
:class:`~harvest_servo.estimation.tomato_target.TomatoTargetEstimator` (Sect. IV-A selection, the EIH measurement)
-> :class:`~harvest_servo.control.tomato_event.TomatoEventController` (the event state machine around
:class:`~harvest_servo.control.dual_camera_ibvs.DualCameraIbvs`, (1)-(8), with the compensation (9)-(10)) ->
:class:`~harvest_servo.safety.stage.SafetyStage` (finite setpoints) ->
:class:`~harvest_servo.control.scara_setpoint.ScaraSetpointRobot` (nominal IK) -> a joint setpoint
``[d (m), q1, q2, q3 (rad)]`` (:data:`~harvest_servo.node.tomato_sim.JOINT_NAMES`).

On the wire the cameras stream; the controller asks for one camera's frame at a time (``Command.capture``). A frame
is used when it is of the camera asked for, stamped after the arm settled at the last setpoint (the measured joints
within ``settle_tol`` of it, or moved and then still for ``still_s``, from ``/joint_states``; ``settle_s`` after the
command at the latest) and fresh. The watchdog's rules (:mod:`~harvest_servo.node.watchdog`): a frame older than
``timeout_s`` is never used (the controller is not run: never a setpoint from a stale image); when the awaited
camera's stream stops for longer than ``timeout_s`` while the arm is still moving, one hold setpoint at the measured
joints stops it (node status ``HALTING``, then ``HALTED``); a clock jump resets the event (and holds likewise).
``DONE`` once the event ended (:attr:`TomatoNodeCore.outcome`); :meth:`TomatoNodeCore.restart` starts the next one.

Sign convention: setpoints in the SCARA base frame {B} (m) and joints as :mod:`~harvest_servo.robots.scara`;
``frame_id`` of the outputs is ``base``. Stage B / C (grasp, retrieve) need the jaws' sensor, which the wire does
not carry: the node's default event ends at convergence (``EventConfig(do_grasp=False)``).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Mapping

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.scara_setpoint import ScaraJointCommand
from harvest_servo.control.tomato_event import EventConfig, EventOutcome
from harvest_servo.errors import ConfigurationError, InvalidParameterError
from harvest_servo.node.records import ImageRecord, JointStateRecord, NodeOutput, NodeStatus
from harvest_servo.node.tomato_sim import JOINT_NAMES
from harvest_servo.node.watchdog import Watchdog, WatchdogLimits
from harvest_servo.perception.tomato_pixels import pixel_tomato_stages
from harvest_servo.scenarios.tomato import TomatoPlacement
from harvest_servo.stages.records import Command, CommandKind, Detection, Frame, Status

ETH, EIH = "eth", "eih"
BASE_FRAME = "base"


def node_placement() -> TomatoPlacement:
    """The node's default placement: the seed's nominal robot, rig and law, the event ending at convergence."""
    return TomatoPlacement(event=EventConfig(do_grasp=False), cameras=[])


class TomatoNodeCore:
    """One tomato SCARA driven by messages (module docstring); ``clock`` the node's clock (s)."""

    CAMERAS = (ETH, EIH)

    def __init__(self, placement: TomatoPlacement | None = None, *, clock: Callable[[], float] = time.time,
                 rng: np.random.Generator | None = None, limits: WatchdogLimits | None = None,
                 camera_rate_hz: float = 15.0, settle_tol: float = 2e-3, settle_s: float = 2.0,
                 still_s: float = 0.2, models: Mapping[str, PinholeCamera] | None = None) -> None:
        self.placement = placement or node_placement()
        self.clock = clock
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.watchdog = Watchdog(limits or WatchdogLimits(timeout_s=0.5))
        if not 0.0 < camera_rate_hz <= 1000.0:
            raise InvalidParameterError(f"camera_rate_hz = {camera_rate_hz} is outside the valid range (0, 1000]")
        self.period_s = 1.0 / camera_rate_hz
        self.tick_period_s = self.period_s / 2
        if not 0.0 < settle_tol < 1.0:
            raise InvalidParameterError(f"settle_tol = {settle_tol} is outside the valid range (0, 1)")
        self.settle_tol, self.settle_s, self.still_s = float(settle_tol), float(settle_s), float(still_s)
        self._moved_t = float("-inf")
        ev = self.placement.controller.config
        self.names = {ETH: ev.eth_camera, EIH: ev.eih_camera}
        if models is None:  # the seed's rig (the placement's own, when built from a configuration: ``models``)
            rig = {c.name: c.model for c in TomatoPlacement().cameras}
            models = {ETH: rig[ev.eth_camera], EIH: rig[ev.eih_camera]}
        if set(models) != {ETH, EIH}:
            raise InvalidParameterError(f"models has cameras {sorted(models)}; {[ETH, EIH]} are needed")
        self.models = {ETH: models[ETH], EIH: models[EIH]}
        scale = self.models[EIH].width / 640.0
        stages = pixel_tomato_stages(ev.eth_camera, ev.eih_camera, resolution_scale=scale)
        self.perception = {ETH: stages[ev.eth_camera], EIH: stages[ev.eih_camera]}
        self.latencies: deque[float] = deque(maxlen=3000)
        self.counts = {"images": 0, "used": 0, "stale_images": 0, "setpoints": 0, "halts": 0, "time_jumps": 0,
                       "events": 0}
        self.joints: np.ndarray | None = None
        self.restart()

    # --- state --------------------------------------------------------------------------------------------------
    def restart(self) -> None:
        """A new event (the compensation memory (10) is kept)."""
        p = self.placement
        p.controller.reset()
        p.estimator.reset()
        p.safety.reset()
        self.watchdog.reset()
        self.counts["events"] += 1
        self._want: str | None = None
        self._cmd_q: np.ndarray | None = None
        self._cmd_t = float("-inf")
        self._settled_t: float | None = None
        self._newest = {c: float("nan") for c in self.CAMERAS}
        self._halted = False
        self.node_status = NodeStatus.WAITING
        self._pending_step = True  # the controller's first step asks for the ETH frame

    @property
    def outcome(self) -> EventOutcome | None:
        return self.placement.controller.outcome

    def on_joint_state(self, js: JointStateRecord) -> None:
        """Measured joints (``JOINT_NAMES`` order, or by name when the record names them)."""
        pos = np.asarray(js.position, float).reshape(-1)
        if js.names and set(JOINT_NAMES) <= set(js.names):
            pos = np.array([pos[list(js.names).index(n)] for n in JOINT_NAMES], float)
        if pos.shape != (4,) or not np.all(np.isfinite(pos)):
            return
        if self.joints is None or float(np.max(np.abs(pos - self.joints))) > 1e-7:
            self._moved_t = float(js.stamp_s)
        self.joints = pos
        if self._cmd_q is not None and self._settled_t is None and \
                float(np.max(np.abs(pos - self._cmd_q))) <= self.settle_tol:
            self._settled_t = float(js.stamp_s)

    # --- steps --------------------------------------------------------------------------------------------------
    def on_image(self, image: ImageRecord) -> NodeOutput:
        if image.camera not in self.CAMERAS:
            raise ConfigurationError(f"camera {image.camera!r} is not one of {list(self.CAMERAS)}")
        self.counts["images"] += 1
        stamp = float(image.stamp_s)
        prev = self._newest[image.camera]
        self._newest[image.camera] = stamp if not np.isfinite(prev) else max(prev, stamp)
        now = float(self.clock())
        jump = self._jump(now)
        if jump is not None:
            return jump
        self._settle_by_time(now)
        if self._pending_step:
            out = self._advance(None, now, None)
            if out.publish or self._want is None:
                return out
        if image.camera != self._want or self._settled_t is None or stamp < self._settled_t:
            return self._out(now, False, self.node_status, Status.OK)
        if self.watchdog.stale(stamp, now):
            self.counts["stale_images"] += 1
            return self._out(now, False, self.node_status, Status.STALE)
        name = self.names[image.camera]
        frame = Frame(name, stamp, self.models[image.camera], image=image.rgb, depth=image.depth)
        dets = self.perception[image.camera].detect(frame, self.rng)
        self.counts["used"] += 1
        return self._advance({name: (frame, dets)}, now, stamp, {image.camera: dets})

    def tick(self) -> NodeOutput:
        """The watchdog's timer: settling without joint feedback, the halt of a stopped stream, controller steps
        that need no image (after a setpoint without a capture)."""
        now = float(self.clock())
        jump = self._jump(now)
        if jump is not None:
            return jump
        self._settle_by_time(now)
        if self._pending_step and self._settled_t is not None:
            return self._advance(None, now, None)
        if self._want is not None and self._cmd_q is not None and self._settled_t is None and not self._halted:
            newest = self._newest[self._want]
            if self.watchdog.stale(newest, now) and now - self._cmd_t > self.watchdog.limits.timeout_s:
                return self._hold(now, NodeStatus.HALTING)
        return self._out(now, False, self.node_status, Status.OK)

    def _settle_by_time(self, now: float) -> None:
        """Settled: at the setpoint (:meth:`on_joint_state`), or the joints moved after the command and have been
        still for ``still_s`` (the drives' dead band, backlash and lift steps leave them off the setpoint), or
        ``settle_s`` after the command (no joint feedback, or a move swallowed whole)."""
        if self._cmd_q is None or self._settled_t is not None:
            return
        if now - self._cmd_t >= self.settle_s or (self._moved_t > self._cmd_t and now - self._moved_t >= self.still_s):
            self._settled_t = now

    def _jump(self, now: float) -> NodeOutput | None:
        if not self.watchdog.time_jump(now):
            return None
        self.counts["time_jumps"] += 1
        moving = self._cmd_q is not None and self._settled_t is None
        self.restart()
        self.watchdog.time_jump(now)
        if moving and self.joints is not None:
            return self._hold(now, NodeStatus.TIME_JUMP)
        self.node_status = NodeStatus.TIME_JUMP
        return self._out(now, False, NodeStatus.TIME_JUMP, Status.STALE)

    def _hold(self, now: float, status: NodeStatus) -> NodeOutput:
        """One setpoint at the measured joints (the arm stops where it is), then nothing."""
        self._halted = True
        self.counts["halts"] += 1
        if self.joints is None:
            self.node_status = NodeStatus.HALTED
            return self._out(now, False, NodeStatus.HALTED, Status.STALE)
        q = self.joints.copy()
        self._cmd_q, self._cmd_t = q, now
        self.node_status = status
        return self._out(now, True, status, Status.STALE, q=q)

    def _advance(self, arrived: dict[str, tuple[Frame, tuple[Detection, ...]]] | None, now: float,
                 image_stamp: float | None, dets: dict[str, tuple[Detection, ...]] | None = None) -> NodeOutput:
        p = self.placement
        self._pending_step = False
        state = p.robot.state(None, now)
        estimate = p.estimator.update(arrived or {}, state, now)
        cmd: Command = p.controller.step(estimate if arrived else None, state, now, self.period_s)
        if p.controller.done:
            self._want = None
            self.node_status = NodeStatus.DONE
            return self._out(now, False, NodeStatus.DONE, Status.HALTED, dets, image_stamp=image_stamp)
        capture = tuple(cmd.capture or ())
        want = next((c for c in self.CAMERAS if self.names[c] in capture), None)
        self.node_status = NodeStatus.RUNNING
        self._halted = False
        status = Status(int(np.asarray(cmd.status).reshape(-1)[0]))
        if cmd.kind is CommandKind.SETPOINT and cmd.setpoint_m is not None:
            safe = p.safety.filter(cmd, estimate, state, now, self.period_s)
            jc: ScaraJointCommand = p.robot.command(safe, state, self.period_s)
            q = None if jc.position is None else np.asarray(jc.position, float).reshape(-1)
            if q is None or q.shape != (4,) or not np.all(np.isfinite(q)):  # unreachable / non-finite: hold
                self._want = want
                return self._out(now, False, NodeStatus.RUNNING, jc.status, dets, image_stamp=image_stamp)
            self._cmd_q, self._cmd_t, self._settled_t = q.copy(), now, None
            self._want = want
            self._pending_step = want is None  # a move without a capture: the next step follows the settle
            self.counts["setpoints"] += 1
            sp = np.asarray(safe.setpoint_m, float).reshape(-1)[:3]
            if self.joints is not None and float(np.max(np.abs(self.joints - q))) <= self.settle_tol:
                self._settled_t = now
            return self._out(now, True, NodeStatus.RUNNING, status, dets, q=q, setpoint=sp, image_stamp=image_stamp)
        # a hold: with a capture, the frame is awaited at the current pose; without one, the next frame of the
        # camera already asked for
        if want is not None:
            self._want = want
            if self._settled_t is None and self._cmd_q is None:  # no move yet: the arm is at rest
                self._settled_t = float("-inf")
        return self._out(now, False, NodeStatus.RUNNING, status, dets, image_stamp=image_stamp)

    def _out(self, now: float, publish: bool, node_status: NodeStatus, status: Status,
             dets: dict[str, tuple[Detection, ...]] | None = None, *, q: np.ndarray | None = None,
             setpoint: np.ndarray | None = None, image_stamp: float | None = None) -> NodeOutput:
        stamp = float(self.clock()) if publish else now
        latency = float("nan")
        if publish and image_stamp is not None:
            latency = stamp - image_stamp
            self.latencies.append(latency)
        return NodeOutput(stamp, publish, node_status, status, BASE_FRAME, setpoint_m=setpoint,
                          latency_s=latency, image_stamp_s=float("nan") if image_stamp is None else image_stamp,
                          detections=dets or {}, joint_names=JOINT_NAMES if q is not None else (),
                          joint_positions=q)

    @property
    def wanted_camera(self) -> str | None:
        """The camera whose next fresh frame drives the next step (None: none awaited)."""
        return self._want


__all__ = ["BASE_FRAME", "EIH", "ETH", "TomatoNodeCore", "node_placement"]
