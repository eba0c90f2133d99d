"""The safety stage for every controller: ``SafetyStage.filter(command, estimate, robot, t, dt) -> command``.

Rules, in order, per trial (vectorised; the output is always finite and within the limits):

1. **Non-finite** twist, setpoint or robot state (pose NaN/inf): zero twist (setpoints: the last safe one is held),
   status ``NON_FINITE``.
2. **Stale** measurement: when the newest hand-camera frame (the estimate's ``stamp_s``, s) is older than
   ``limits.timeout_s`` (frames stopped arriving; before the first frame, ``stamp_s`` NaN, nothing is stale), the
   previous safe twist is decelerated towards zero by ``v_decel dt`` (m/s) and ``w_decel dt`` (rad/s) per tick, along
   its own direction (a smooth halt, never a larger step), status ``STALE`` (``HALTED`` is kept).
3. **Saturation**: ``||v|| <= v_max`` and ``||w|| <= w_max``, direction preserved, overflow-safe (a finite 1e300
   command saturates along its own direction, see :mod:`harvest_servo.safety.limits`); status ``SATURATED`` where
   the controller said ``OK``.

The controller's own statuses (``TARGET_LOST``, ``INVALID_ESTIMATE``, ``HALTED``) pass through. Joint commands get
:meth:`SafetyStage.filter_joints`: joint speeds scaled uniformly into ``qdot_max`` and motion towards a position
bound stopped at the bound (with the margin), status ``JOINT_LIMIT``; non-finite joint rates or positions give a
zero command, status ``NON_FINITE``. The twist is the camera twist of the seed's laws (12), (20), (23), in the
camera frame; this stage changes its magnitude only, never its direction (except to zero).

A scalar twin for one robot (plain floats, the same rules to rounding) is
:class:`harvest_servo.safety.scalar.ScalarSafety`.

**Completed safety** (issue 10; each part optional, off by default, and when off the stage's numbers are bit for
bit those of rules 1-3). The full order per trial of a twist command:

0. **Feature loss** (:mod:`~harvest_servo.safety.feature_loss`, ``feature_loss=``): a trial whose hand-camera
   feature was seen and is lost gets the monitor's twist instead of the controller's (hold: zero, search: a back-off
   along the camera's -z, abort: zero), status ``FEATURE_HOLD`` / ``FEATURE_SEARCH`` / ``ABORTED``.
1.-3. Non-finite, stale, saturation as above. With a singularity or collision monitor, a non-finite joint
   position ``q`` is a non-finite robot state too (``NON_FINITE``).
4. **Acceleration** (:mod:`~harvest_servo.safety.acceleration`, ``acceleration=``): the change from the previous
   safe twist is bounded by ``a dt`` (direction of the change kept), status ``ACCELERATION_LIMIT`` where ``OK``.
5. **Singularity** (:mod:`~harvest_servo.safety.singularity`, ``singularity=``): the twist scaled by the Jacobian
   condition-number rule, status ``DECELERATE_SINGULARITY`` / ``HALT_SINGULARITY`` / ``LEAVING_SINGULARITY``.
6. **Collision** (:mod:`~harvest_servo.safety.collision`, ``collision=``): the twist scaled by the distance rule,
   status ``DECELERATE_COLLISION`` / ``HALT_COLLISION``.

Rules 5-6 only scale (factor in ``[0, 1]``), so the output stays within the limits of rule 3, its direction kept;
they set their status only where they changed a non-zero twist, over any status except ``HALTED`` (the last rule
that scaled names the status). Halts (rules 1, 5, 6) are immediate, not acceleration-limited. Joint commands get
the joint acceleration limit (``joint_acceleration=``) between the speed scaling and the position bounds, status
``ACCELERATION_LIMIT`` in ``info["joint_status"]``. Every tick the camera latency (capture stamp -> command time,
:mod:`~harvest_servo.safety.latency`) is sampled: :attr:`SafetyStage.latency`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from harvest_servo.errors import InvalidParameterError
from harvest_servo.geometry.twist import Twist
from harvest_servo.safety.acceleration import (
    JointAccelerationLimits,
    TwistAccelerationLimits,
    limit_change_joints,
    limit_change_norm,
)
from harvest_servo.safety.collision import CollisionMonitor
from harvest_servo.safety.feature_loss import STATE_STATUS, FeatureLossLimits, FeatureLossMonitor, feature_present
from harvest_servo.safety.latency import LatencyMonitor
from harvest_servo.safety.limits import EPS, SHRINK, JointLimits, TwistLimits, saturate_norm, scale_joint_rates
from harvest_servo.safety.singularity import SingularityMonitor
from harvest_servo.stages.records import Command, CommandKind, JointCommand, RobotState, Status

_OK, _SAT, _HALTED = int(Status.OK), int(Status.SATURATED), int(Status.HALTED)
_STALE, _NON_FINITE, _JOINT = int(Status.STALE), int(Status.NON_FINITE), int(Status.JOINT_LIMIT)
_ACC = int(Status.ACCELERATION_LIMIT)
_FEATURE_STATUS = np.array([int(Status.OK)] + [int(STATE_STATUS[k]) for k in sorted(STATE_STATUS)])
_ONES9 = np.ones(9)
_ONES3 = np.ones(3)


def _finite3(x: np.ndarray) -> np.ndarray:
    """Rows of a ``(B, 3)`` array that are finite (column-wise: far cheaper than ``all(axis=-1)``)."""
    f = np.isfinite(x)
    return f[:, 0] & f[:, 1] & f[:, 2]


def _pose_finite(pose: object, batch: int) -> np.ndarray:
    """Trials whose pose (``R``, ``t``) is finite: ``0 * x`` is 0 for a finite entry and NaN otherwise, and a sum
    of such terms is 0 exactly when every entry is finite (never overflows)."""
    R = np.asarray(pose.R, float)  # type: ignore[attr-defined]
    t = np.asarray(pose.t, float)  # type: ignore[attr-defined]
    with np.errstate(invalid="ignore"):
        ok = ((R.reshape(-1, 9) * 0.0) @ _ONES9 + (t.reshape(-1, 3) * 0.0) @ _ONES3) == 0.0
    return ok if ok.shape[0] == batch else np.broadcast_to(ok, (batch,))


def _norm3(x: np.ndarray) -> np.ndarray:
    """``||x||`` of the rows of a ``(B, 3)`` array; bit-identical to ``np.linalg.norm(x, axis=-1)``."""
    x0, x1, x2 = x[:, 0], x[:, 1], x[:, 2]
    return np.sqrt((x0 * x0 + x1 * x1) + x2 * x2)


def _saturate3(x: np.ndarray, limit: float) -> tuple[np.ndarray, np.ndarray | None]:
    """Saturation of finite ``(B, 3)`` rows; ``None`` mask when no row is over (the common case, one norm)."""
    with np.errstate(over="ignore"):
        over = _norm3(x) > limit
    if not over.any():
        return x, None
    return saturate_norm(x, limit)


def decelerate(x: np.ndarray, step: float) -> np.ndarray:
    """Reduce each row's norm by ``step`` (not below zero), direction preserved.

    The reduction is ``step (1 - 8 eps) - 4 eps ||x||`` so that the realised change ``||x - x_new||``, rounding
    included, never exceeds ``step`` (a smooth halt at the configured deceleration, to ~1e-15 relative)."""
    x = np.asarray(x, float)
    n = np.sqrt(np.sum(x * x, axis=-1))
    s = np.maximum(step * SHRINK - 4.0 * EPS * n, 0.0)
    scale = np.where(n > s, (n - s) / np.where(n > 0, n, 1.0), 0.0)
    return x * scale[..., None]


class SafetyStage:
    """Limits, staleness and non-finite guards for any controller (batched over trials); optionally acceleration
    limits, singularity and collision scaling and feature-loss handling (module docstring)."""

    def __init__(self, limits: TwistLimits | None = None, joints: JointLimits | None = None, *,
                 acceleration: TwistAccelerationLimits | None = None,
                 joint_acceleration: JointAccelerationLimits | None = None,
                 singularity: SingularityMonitor | None = None, collision: CollisionMonitor | None = None,
                 feature_loss: FeatureLossLimits | FeatureLossMonitor | None = None) -> None:
        self.limits = limits or TwistLimits()
        self.joints = joints
        self.acceleration = acceleration
        self.joint_acceleration = joint_acceleration
        self.singularity = singularity
        self.collision = collision
        self.feature_loss = FeatureLossMonitor(feature_loss) if isinstance(feature_loss, FeatureLossLimits) \
            else feature_loss
        self.latency = LatencyMonitor()
        self._last_v: np.ndarray | None = None
        self._last_w: np.ndarray | None = None
        self._last_setpoint: np.ndarray | None = None
        self._last_qdot: np.ndarray | None = None
        self.last_joint_status = Status.OK

    def reset(self) -> None:
        self._last_v = self._last_w = self._last_setpoint = self._last_qdot = None
        self.last_joint_status = Status.OK
        self.latency.reset()
        if self.feature_loss is not None:
            self.feature_loss.reset()

    def filter(self, command: Command, estimate: object, robot: RobotState, t: float, dt: float) -> Command:
        if not 0.0 < dt < np.inf:
            raise InvalidParameterError(f"dt = {dt!r} s must be finite and > 0; valid range (0, inf)")
        self.latency.update(getattr(estimate, "stamp_s", None), t)
        if command.kind is CommandKind.TWIST and command.twist is not None:
            return self._filter_twist(command, estimate, robot, t, dt)
        if command.kind is CommandKind.SETPOINT and command.setpoint_m is not None:
            return self._filter_setpoint(command, robot)
        return command

    def _stale(self, estimate: object, t: float, batch: int) -> np.ndarray | None:
        """Trials whose newest measurement is older than the timeout; ``None`` when no trial is stale."""
        stamp = getattr(estimate, "stamp_s", None)
        if stamp is None:
            return None
        timeout = self.limits.timeout_s
        if np.ndim(stamp) == 0:
            st = float(stamp)
            return np.ones(batch, bool) if (np.isfinite(st) and t - st > timeout) else None
        st = np.broadcast_to(np.asarray(stamp, float).reshape(-1), (batch,))
        with np.errstate(invalid="ignore"):
            stale = np.isfinite(st) & (t - st > timeout)
        return stale if stale.any() else None

    def _filter_twist(self, command: Command, estimate: object, robot: RobotState, t: float, dt: float) -> Command:
        lim = self.limits
        tw = command.twist
        assert tw is not None
        v_in = np.asarray(tw.v, float)
        w_in = np.asarray(tw.w, float)
        single = v_in.ndim == 1
        v, w = v_in.reshape(-1, 3), w_in.reshape(-1, 3)
        B = v.shape[0]
        status = np.asarray(command.status).reshape(-1)
        if status.shape[0] != B:
            status = np.broadcast_to(status, (B,))
        if self._last_v is None or self._last_v.shape != v.shape or self._last_w is None:
            self._last_v, self._last_w = np.zeros_like(v), np.zeros_like(w)
        # 1. non-finite command or robot state
        bad = ~(_finite3(v) & _finite3(w) & _pose_finite(robot.camera_pose, B))
        if (self.singularity is not None or self.collision is not None) and robot.q is not None:
            qf = np.all(np.isfinite(np.asarray(robot.q, float).reshape(-1, np.shape(robot.q)[-1])), axis=-1)
            bad |= ~np.broadcast_to(qf, (B,))
        any_bad = bool(bad.any())
        changed = False
        # 0. feature loss: hold, back off and search, abort
        if self.feature_loss is not None:
            present = feature_present(estimate, B)
            if present is not None:
                fs = self.feature_loss.update(present, getattr(estimate, "stamp_s", None), t, status == _HALTED)
                over = fs != 0
                if over.any():
                    fv, fw = self.feature_loss.twist(dt)
                    v = np.where(over[:, None], fv, v)
                    w = np.where(over[:, None], fw, w)
                    status = np.where(over, _FEATURE_STATUS[fs], status)
                    changed = True
        # 2. stale measurements: decelerate the previous safe command towards zero
        stale = self._stale(estimate, t, B)
        if stale is not None:
            v = np.where(stale[:, None], decelerate(self._last_v, lim.v_decel * dt), v)
            w = np.where(stale[:, None], decelerate(self._last_w, lim.w_decel * dt), w)
            status = np.where(stale & (status != _HALTED), _STALE, status)
        if any_bad:
            v = np.where(bad[:, None], 0.0, v)
            w = np.where(bad[:, None], 0.0, w)
        # 3. saturation (direction preserved, overflow-safe)
        v, sat_v = _saturate3(v, lim.v_max)
        w, sat_w = _saturate3(w, lim.w_max)
        if sat_v is not None or sat_w is not None:
            sat = sat_v if sat_w is None else (sat_w if sat_v is None else sat_v | sat_w)
            status = np.where((status == _OK) & sat, _SAT, status)
        if self.acceleration is not None or self.singularity is not None or self.collision is not None:
            v, w, status, ch = self._complete(v, w, status, bad, robot, dt)
            changed |= ch
        if any_bad:
            status = np.where(bad, _NON_FINITE, status)
        self._last_v, self._last_w = v, w
        if stale is None and not any_bad and sat_v is None and sat_w is None and not changed:
            return command  # nothing to change (the common case)
        if single:
            v, w, status = v[0], w[0], status[0:1]
        return replace(command, twist=Twist(v, w, tw.frame), status=status)

    def _complete(self, v: np.ndarray, w: np.ndarray, status: np.ndarray, bad: np.ndarray, robot: RobotState,
                  dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """Rules 4-6 (acceleration, singularity, collision) on finite, saturated rows; ``bad`` rows are zero."""
        changed = False
        ok = ~bad
        acc = self.acceleration
        if acc is not None:
            assert self._last_v is not None and self._last_w is not None
            v2, lv = limit_change_norm(self._last_v, v, acc.v_m_s2 * dt)
            w2, lw = limit_change_norm(self._last_w, w, acc.w_rad_s2 * dt)
            lim = (lv | lw) & ok
            if lim.any():
                v = np.where(lim[:, None], v2, v)
                w = np.where(lim[:, None], w2, w)
                status = np.where(lim & (status == _OK), _ACC, status)
                changed = True
        for monitor in (self.singularity, self.collision):
            if monitor is None:
                continue
            moving = ok & (np.any(v != 0.0, axis=-1) | np.any(w != 0.0, axis=-1))
            if not moving.any():
                break
            if isinstance(monitor, SingularityMonitor):
                if robot.q is None:
                    continue
                s, st = monitor.scale(robot.q, np.concatenate([v, w], axis=-1))
            else:
                s, st = monitor.scale(robot, v, w)
            act = moving & (st != _OK)
            if act.any():
                s = np.where(act, s, 1.0)[:, None]
                v, w = v * s, w * s
                status = np.where(act & (status != _HALTED), st, status)
                changed = True
        return v, w, status, changed

    def _filter_setpoint(self, command: Command, robot: RobotState) -> Command:
        """Per trial: a finite setpoint (and robot pose) passes and becomes the one held; a non-finite one is
        replaced by the last safe setpoint of its trial, status ``NON_FINITE``. When a non-finite trial has no safe
        setpoint yet the command becomes ``CommandKind.NONE`` (the robot stage holds position)."""
        sp = np.asarray(command.setpoint_m, float)
        rows = sp.reshape(1, -1) if sp.ndim <= 1 else sp.reshape(sp.shape[0], -1)
        B = rows.shape[0]
        ok = np.all(np.isfinite(rows), axis=-1) & _pose_finite(robot.camera_pose, B)
        held = self._last_setpoint
        if held is not None and held.shape != rows.shape:
            held = None
        if ok.all():
            self._last_setpoint = rows.copy()
            return command
        status = np.array(np.broadcast_to(np.asarray(command.status).reshape(-1), (B,)), copy=True)
        status[~ok] = _NON_FINITE
        if held is None or not np.all(np.isfinite(held[~ok])):
            return replace(command, kind=CommandKind.NONE, setpoint_m=None, status=status)
        out = np.where(ok[:, None], rows, held)
        self._last_setpoint = out.copy()
        return replace(command, setpoint_m=out.reshape(sp.shape), status=status)

    def filter_joints(self, jc: JointCommand, q: np.ndarray | None, dt: float) -> JointCommand:
        """Joint-speed scaling and position bounds (with the margin) for a joint-velocity command.

        ``jc.velocity`` and ``q`` are ``(n,)`` or ``(B, n)``. Per row: non-finite rates or positions give zero
        rates (``NON_FINITE``); otherwise the rates are scaled uniformly into ``qdot_max``, and a joint whose next
        position ``q + qdot dt`` would pass a bound moves exactly onto it (a joint already beyond a bound and moving
        further out stops); either gives ``JOINT_LIMIT``. Per-row statuses are in ``info["joint_status"]``,
        the worst one in :attr:`last_joint_status`."""
        self.last_joint_status = Status.OK
        if (self.joints is None and self.joint_acceleration is None) or jc.velocity is None or q is None:
            return jc
        if self.joints is None:
            return self._joint_acceleration_only(jc, dt)
        lim = self.joints
        qdot_in = np.asarray(jc.velocity, float)
        qdot = qdot_in.reshape(-1, qdot_in.shape[-1]) if qdot_in.ndim else qdot_in.reshape(1, 1)
        qq = np.broadcast_to(np.asarray(q, float).reshape(-1, qdot.shape[-1]), qdot.shape)
        status = np.full(qdot.shape[0], _OK)
        bad = ~(np.all(np.isfinite(qdot), axis=-1) & np.all(np.isfinite(qq), axis=-1))
        qdot = np.where(bad[:, None], 0.0, qdot)
        qdot, scaled = scale_joint_rates(qdot, lim.qdot_max)
        qdot, acc = self._limit_joint_change(qdot, bad, dt)
        lo, hi = lim.q_min + lim.margin, lim.q_max - lim.margin
        with np.errstate(invalid="ignore", over="ignore"):
            q_next = qq + qdot * dt
            low = (q_next < lo) & (qdot < 0)
            high = (q_next > hi) & (qdot > 0)
            blocked = low | high
            if np.any(blocked):
                to_lo = np.minimum((lo - qq) / dt, 0.0)  # onto the lower bound; 0 when already below it
                to_hi = np.maximum((hi - qq) / dt, 0.0)
                qdot = np.where(low, np.maximum(to_lo, -lim.qdot_max), qdot)
                qdot = np.where(high, np.minimum(to_hi, lim.qdot_max), qdot)
        status[acc] = _ACC
        status[scaled | np.any(blocked, axis=-1)] = _JOINT
        status[bad] = _NON_FINITE
        if self.joint_acceleration is not None:
            self._last_qdot = qdot.copy()
        if np.any(bad):
            self.last_joint_status = Status.NON_FINITE
        elif np.any(status == _JOINT):
            self.last_joint_status = Status.JOINT_LIMIT
        elif np.any(status == _ACC):
            self.last_joint_status = Status.ACCELERATION_LIMIT
        info = {**jc.info, "joint_status": status}
        return replace(jc, velocity=qdot.reshape(qdot_in.shape), info=info)

    def _limit_joint_change(self, qdot: np.ndarray, bad: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The joint acceleration limit from the previous safe rates (zero at the start); ``bad`` rows untouched."""
        if self.joint_acceleration is None:
            return qdot, np.zeros(qdot.shape[0], bool)
        a = self.joint_acceleration.qddot_max
        if a.shape[0] != qdot.shape[-1]:
            raise InvalidParameterError(f"qddot_max has {a.shape[0]} joints, the command {qdot.shape[-1]}")
        prev = self._last_qdot
        if prev is None or prev.shape != qdot.shape:
            prev = np.zeros_like(qdot)
        out, acc = limit_change_joints(prev, qdot, a * dt)
        acc &= ~bad
        return np.where(acc[:, None], out, qdot), acc

    def _joint_acceleration_only(self, jc: JointCommand, dt: float) -> JointCommand:
        """Joint acceleration limit without position / speed bounds (``joints`` not given)."""
        qdot_in = np.asarray(jc.velocity, float)
        qdot = qdot_in.reshape(-1, qdot_in.shape[-1]) if qdot_in.ndim else qdot_in.reshape(1, 1)
        bad = ~np.all(np.isfinite(qdot), axis=-1)
        qdot = np.where(bad[:, None], 0.0, qdot)
        qdot, acc = self._limit_joint_change(qdot, bad, dt)
        self._last_qdot = qdot.copy()
        status = np.full(qdot.shape[0], _OK)
        status[acc] = _ACC
        status[bad] = _NON_FINITE
        self.last_joint_status = Status.NON_FINITE if bad.any() else (Status.ACCELERATION_LIMIT if acc.any()
                                                                      else Status.OK)
        return replace(jc, velocity=qdot.reshape(qdot_in.shape), info={**jc.info, "joint_status": status})
