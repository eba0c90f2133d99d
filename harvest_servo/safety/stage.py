"""The safety stage for every controller: ``SafetyStage.filter(command, estimate, robot, t, dt) -> command``.

Rules, in order, per trial (vectorised; the output is always finite and within the limits):

1. **Non-finite** twist, setpoint or robot state (pose NaN/inf): zero twist (setpoints: the last safe one is held),
   status ``NON_FINITE``.
2. **Stale** measurement: when the newest hand-camera frame (the estimate's ``stamp_s``) is older than
   ``limits.timeout_s`` (frames stopped arriving; before the first frame nothing is stale), the previous safe twist is decelerated to zero at ``v_decel``/``w_decel``
   (a smooth halt, not a step), status ``STALE``.
3. **Saturation**: ``||v|| <= v_max`` and ``||w|| <= w_max``, direction preserved; status ``SATURATED`` where the
   controller said ``OK``.

The controller's own statuses (``TARGET_LOST``, ``INVALID_ESTIMATE``, ``HALTED``) pass through. Joint commands get
:meth:`SafetyStage.filter_joints`: joint speeds scaled uniformly into ``qdot_max`` and stopped at the position bounds
(with the margin), status ``JOINT_LIMIT``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from harvest_servo.geometry.twist import Twist
from harvest_servo.safety.limits import JointLimits, TwistLimits, saturate_norm, scale_joint_rates
from harvest_servo.stages.records import Command, CommandKind, JointCommand, RobotState, Status


def _finite_rows(x: np.ndarray) -> np.ndarray:
    return np.all(np.isfinite(x), axis=-1)


class SafetyStage:
    """Limits, staleness and non-finite guards for any controller (batched over trials)."""

    def __init__(self, limits: TwistLimits | None = None, joints: JointLimits | None = None) -> None:
        self.limits = limits or TwistLimits()
        self.joints = joints
        self._last_v: np.ndarray | None = None
        self._last_w: np.ndarray | None = None
        self._last_setpoint: np.ndarray | None = None
        self.last_joint_status = Status.OK

    def reset(self) -> None:
        self._last_v = self._last_w = self._last_setpoint = None

    def filter(self, command: Command, estimate: object, robot: RobotState, t: float, dt: float) -> Command:
        if command.kind is CommandKind.TWIST and command.twist is not None:
            return self._filter_twist(command, estimate, robot, t, dt)
        if command.kind is CommandKind.SETPOINT and command.setpoint_m is not None:
            return self._filter_setpoint(command)
        return command

    def _filter_twist(self, command: Command, estimate: object, robot: RobotState, t: float, dt: float) -> Command:
        lim = self.limits
        tw = command.twist
        assert tw is not None
        v = np.array(tw.v, float, copy=True)
        w = np.array(tw.w, float, copy=True)
        status = np.array(command.status, copy=True)
        single = v.ndim == 1
        if single:
            v, w, status = v[None], w[None], status.reshape(1)
        B = v.shape[0]
        if self._last_v is None or self._last_v.shape != v.shape:
            self._last_v, self._last_w = np.zeros_like(v), np.zeros_like(w)
        # 1. non-finite command or robot state
        pose_ok = _finite_rows(np.asarray(robot.camera_pose.t, float).reshape(-1, 3))
        pose_ok = pose_ok & np.all(np.isfinite(np.asarray(robot.camera_pose.R, float).reshape(-1, 9)), axis=-1)
        bad = ~(_finite_rows(v) & _finite_rows(w)) | ~np.broadcast_to(pose_ok, (B,))
        # 2. stale measurements: decelerate the previous safe command to zero
        stamp = getattr(estimate, "stamp_s", None)
        if stamp is None:
            stale = np.zeros(B, bool)
        else:
            st = np.broadcast_to(np.asarray(stamp, float).reshape(-1), (B,))
            with np.errstate(invalid="ignore"):
                stale = np.isfinite(st) & (t - st > lim.timeout_s)
        if np.any(stale):
            v_prev, w_prev = self._last_v, self._last_w
            v_dec = _decelerate(v_prev, lim.v_decel * dt)
            w_dec = _decelerate(w_prev, lim.w_decel * dt)
            v = np.where(stale[:, None], v_dec, v)
            w = np.where(stale[:, None], w_dec, w)
            status = np.where(stale & (status != int(Status.HALTED)), int(Status.STALE), status)
        # 3. saturation (direction preserved)
        v, sat_v = saturate_norm(np.where(bad[:, None], 0.0, v), lim.v_max)
        w, sat_w = saturate_norm(np.where(bad[:, None], 0.0, w), lim.w_max)
        status = np.where((status == int(Status.OK)) & (sat_v | sat_w), int(Status.SATURATED), status)
        status = np.where(bad, int(Status.NON_FINITE), status)
        self._last_v, self._last_w = v, w
        if single:
            v, w, status = v[0], w[0], status[0:1]
        return replace(command, twist=Twist(v, w, tw.frame), status=status)

    def _filter_setpoint(self, command: Command) -> Command:
        sp = np.asarray(command.setpoint_m, float)
        if np.all(np.isfinite(sp)):
            self._last_setpoint = sp.copy()
            return command
        held = self._last_setpoint
        status = np.full(np.shape(command.status), int(Status.NON_FINITE))
        if held is None:
            return replace(command, kind=CommandKind.NONE, setpoint_m=None, status=status)
        return replace(command, setpoint_m=held.copy(), status=status)

    def filter_joints(self, jc: JointCommand, q: np.ndarray | None, dt: float) -> JointCommand:
        """Joint-speed scaling and position bounds (with the margin) for a joint-velocity command."""
        self.last_joint_status = Status.OK
        if self.joints is None or jc.velocity is None or q is None:
            return jc
        lim = self.joints
        qdot = np.asarray(jc.velocity, float)
        if not np.all(np.isfinite(qdot)):
            self.last_joint_status = Status.NON_FINITE
            return replace(jc, velocity=np.zeros_like(qdot))
        qdot, scaled = scale_joint_rates(qdot, lim.qdot_max)
        lo, hi = lim.q_min + lim.margin, lim.q_max - lim.margin
        q_next = np.asarray(q, float) + qdot * dt
        blocked = ((q_next < lo) & (qdot < 0)) | ((q_next > hi) & (qdot > 0))
        if np.any(blocked):
            qdot = np.where(blocked, np.clip((np.clip(q, lo, hi) - q) / dt, -lim.qdot_max, lim.qdot_max), qdot)
        if scaled or np.any(blocked):
            self.last_joint_status = Status.JOINT_LIMIT
        return replace(jc, velocity=qdot)


def _decelerate(x: np.ndarray, step: float) -> np.ndarray:
    """Reduce each row's norm by ``step`` (not below zero), direction preserved."""
    n = np.linalg.norm(x, axis=-1)
    scale = np.where(n > step, (n - step) / np.where(n > 0, n, 1.0), 0.0)
    return x * scale[..., None]
