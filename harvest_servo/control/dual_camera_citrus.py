"""Wang, Chu, Huang, Lian's discrete dual-camera IBVS, (1)-(10), driving the citrus world's free-flying hand camera
(Mehta, MacKunis, Burks 2016's kinematic world): the adapter that lets the benchmark compare the two seeds' laws in
the same citrus scenarios (issue 10).

The seed's roles in the citrus world:

* ETH (the fixed camera): the citrus estimator's fixed-camera estimate of the fruit ``m_hat_b`` (base frame; the
  seed bias of Mehta (52) or the fixed camera's (4)-(6) localisation) seen by a *virtual ETH camera* that has the
  fixed camera's intrinsics and the hand camera's pose at the start of the event (the ETH camera of Wang's rig
  looks along the approach axis, as this one does). Its pixel ``m^F`` and depth ``z_F`` start the event with the
  compensation memory: ``m_d^F(0) = m^F + sum d`` (10), back-projected by (1)-(2)
  (:meth:`~harvest_servo.control.dual_camera_ibvs.DualCameraIbvs.start_event`). The standoff (3) is along the
  camera's optical axis: the setpoint of the camera centre is ``x = p^B - standoff_depth_m z_c`` (Wang's
  ``[0, 0.04, 0]`` is his approach axis ``y_B``; the citrus approach axis is the optical axis ``z_c``). ``^F R_E``
  is the identity (the virtual ETH camera and the hand camera share the orientation, which this controller never
  changes: Wang's SCARA only translates its gripper).
* EIH (the hand camera): per iteration k, the hand camera's centroid ``m^E`` gives (4) ``e = m^E - m_r^E``
  (``m_r^E`` the principal point), (6) ``u = s J ^F R_E e``, (5) ``m_d^F(k+1) = m_d^F(k) + u``, (7) the new setpoint
  and (8) the stop test ``|e_u|, |e_v| <= threshold_px`` -- all by
  :meth:`~harvest_servo.control.dual_camera_ibvs.DualCameraIbvs.step` (the law is imported, not rewritten). The
  error contracts as ``e(k+1) = (I - s M) e(k)`` with ``M = (f_E z_F) / (f_F z_E)``
  (:mod:`harvest_servo.analysis.dual_camera_gain`).

The discrete sequencing, per trial (:class:`CitrusEventStage`): ``MOVE`` -- a camera twist towards the setpoint,
``v = min(speed_m_s, k_p |x_d - x|)`` along ``x_d - x`` with ``k_p = min(position_gain_1_s, 1 / dt)`` (no overshoot
at any controller period), ``w = 0``; arrived (``|x_d - x| <= arrive_tolerance_m``) -> ``SETTLE``: zero twist for
``settle_s`` (the robot and, as in the seed, the fruit settle: with ``fruit_agree_px`` set, two consecutive hand-
camera centroids must also agree within it, or ``fruit_settle_timeout_s`` passes), then the first hand-camera frame
*captured* after that (its stamp, so a late camera cannot deliver a frame from the move) is one iteration (4)-(8).
A lost or unusable measurement waits for the next frame (k counts, as the law counts it); ``max_iterations``
iterations without (8) end the event unconverged and a new one starts from the fixed-camera estimate (no memory
recorded). Inside (8): the event's dislocation ``d(tau)`` (9) goes to the compensation memory
(:class:`~harvest_servo.control.error_compensation.CumulativeErrorCompensation`) and the final approach
(``APPROACH``, Wang's stage B) advances along the optical axis by ``z_hat - z_d / alpha`` (``z_hat`` the hand
camera's size-based depth (5)-(6) at the converged capture) at ``speed_m_s``, then holds (``HOLD``). The infrared
switch (:class:`~harvest_servo.stages.records.RobotState` ``proximity``) at any time ends the event: ``REACHED``,
zero twist, status ``HALTED``, absorbing until :meth:`DualCameraCitrus.reset`.

The memory survives :meth:`~DualCameraCitrus.reset` (a new event on the same calibration, as
:class:`~harvest_servo.control.tomato_event.TomatoEventController`); :meth:`~DualCameraCitrus.forget` clears it.

Sign conventions: the camera twist is in the camera frame (linear first; ``v_z > 0`` towards a fruit in front of the
camera), positions in the base frame (m), image errors measured minus reference (px). Guards (every call returns a
finite command within ``limits`` and an explicit status; none raises for a measurement): a non-finite robot pose ->
zero twist, ``NON_FINITE``; an unusable fixed-camera estimate (non-finite, behind the virtual ETH camera, depth
outside [0.05, 10] m) at an event start -> zero twist, ``INVALID_ESTIMATE``; a non-finite or malformed hand-camera
measurement, or a non-finite fixed-camera estimate during an event, -> zero twist, ``INVALID_ESTIMATE`` (the
event resumes where it was); no hand-camera measurement at a capture -> zero twist,
``TARGET_LOST``. ``Command.phase`` uses the citrus phases (``ROTATE`` for the move to the first setpoint -- the
acquisition --, ``TRANSLATE`` for the iterations and the approach, ``REACHED``), so the citrus metrics apply
unchanged; the detailed stage is :attr:`DualCameraCitrus.stage`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.dual_camera_ibvs import DualCameraIbvs, DualCameraIbvsConfig, IbvsStatus
from harvest_servo.control.error_compensation import CumulativeErrorCompensation
from harvest_servo.control.fruit_ibvs import rotation_error
from harvest_servo.control.fruit_inputs import FruitInputs, mehta_error_buffers
from harvest_servo.control.rotate_then_translate import SwitchingConfig
from harvest_servo.errors import InvalidMeasurementError, InvalidParameterError, require_positive, require_range
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.twist import Twist
from harvest_servo.safety.limits import TwistLimits, limit_twist
from harvest_servo.stages.records import ByName, Command, CommandKind, FruitEstimate, Phase, RobotState, Status

#: Valid depth of the virtual ETH camera's view of the fixed-camera estimate (m), as ``DualCameraIbvs.start_event``.
ETH_DEPTH_RANGE_M = (0.05, 10.0)


class CitrusEventStage(ByName, IntEnum):
    """Where one trial's event is."""

    START = 0  # waiting for a usable fixed-camera estimate to start an event (k = 0)
    MOVE = 1  # moving to the setpoint (7) at a bounded speed
    SETTLE = 2  # at the setpoint: waiting for the robot and the fruit to settle, then one capture = one iteration
    APPROACH = 3  # converged (8): the final approach along the optical axis (Wang's stage B)
    HOLD = 4  # the approach ended without the IR switch: hold, the switch decides
    REACHED = 5  # the IR switch fired: zero twist (absorbing)


_PHASE_OF_STAGE = {CitrusEventStage.START: Phase.ROTATE, CitrusEventStage.MOVE: Phase.TRANSLATE,
                   CitrusEventStage.SETTLE: Phase.TRANSLATE, CitrusEventStage.APPROACH: Phase.TRANSLATE,
                   CitrusEventStage.HOLD: Phase.TRANSLATE, CitrusEventStage.REACHED: Phase.REACHED}


@dataclass(frozen=True)
class DualCameraCitrusConfig:
    """``ibvs``: the law's (4)-(8) parameters (``reference_px`` is set to the hand camera's principal point,
    ``standoff_m`` and ``eih_rotation_rad`` to 0 by :class:`DualCameraCitrus`); ``max_iterations`` per event;
    ``standoff_depth_m``: the k = 0 setpoint's distance in front of the estimate along the optical axis (m);
    ``speed_m_s``: the move speed bound; ``position_gain_1_s``: the move's proportional gain (1/s);
    ``arrive_tolerance_m``: arrival at a setpoint; ``settle_s``: the dwell before a capture (s);
    ``fruit_agree_px``: consecutive centroids must agree within it before a capture (``None``: not tested);
    ``fruit_settle_timeout_s``: capture anyway after this dwell (s); ``compensation``: the (9)-(10) memory on."""

    ibvs: DualCameraIbvsConfig = field(default_factory=DualCameraIbvsConfig)
    max_iterations: int = 10
    standoff_depth_m: float = 0.8
    speed_m_s: float = 1.0
    position_gain_1_s: float = 10.0
    arrive_tolerance_m: float = 0.001
    settle_s: float = 0.1
    fruit_agree_px: float | None = None
    fruit_settle_timeout_s: float = 1.0
    compensation: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.ibvs, DualCameraIbvsConfig):
            raise InvalidParameterError("ibvs must be a DualCameraIbvsConfig")
        require_range("max_iterations", self.max_iterations, 1, 1e6)
        require_range("standoff_depth_m", self.standoff_depth_m, 0.0, 10.0, lo_open=True)
        require_range("speed_m_s", self.speed_m_s, 0.0, 100.0, lo_open=True)
        require_range("position_gain_1_s", self.position_gain_1_s, 0.0, 1e4, lo_open=True)
        require_range("arrive_tolerance_m", self.arrive_tolerance_m, 0.0, 1.0, lo_open=True)
        require_range("settle_s", self.settle_s, 0.0, 1e3)
        if self.fruit_agree_px is not None:
            require_range("fruit_agree_px", self.fruit_agree_px, 0.0, 1e4, lo_open=True)
        require_range("fruit_settle_timeout_s", self.fruit_settle_timeout_s, 0.0, 1e3)


class _Trial:
    """One trial's event state (the law, its setpoint, the memory)."""

    def __init__(self, law: DualCameraIbvs, memory: CumulativeErrorCompensation) -> None:
        self.law = law
        self.memory = memory
        self.new_event()
        self.events = 0
        self.converged_events = 0

    def new_event(self) -> None:
        self.stage = CitrusEventStage.START
        self.first_move = True
        self.setpoint = np.zeros(3)
        self.R0 = np.eye(3)
        self.arrived_at = math.nan
        self.last_stamp = -math.inf
        self.last_px: tuple[float, float] | None = None


def _pixel(p: np.ndarray) -> tuple[float, float] | None:
    if p.shape != (2,):
        return None
    u, v = float(p[0]), float(p[1])
    return (u, v) if math.isfinite(u) and math.isfinite(v) else None


class DualCameraCitrus:
    """The adapter (module docstring), batched over ``batch`` trials (a loop: the law is per trial).

    ``cam``: the hand camera (EIH); ``eth_camera``: the virtual ETH camera's intrinsics (the fixed camera's;
    ``None``: the hand camera's); ``switching``: ``z_d`` (the approach ends at ``z_d / alpha``) and whether the IR
    switch halts; ``limits``: the twist bounds every command is kept within."""

    def __init__(self, cam: PinholeCamera, config: DualCameraCitrusConfig | None = None,
                 switching: SwitchingConfig | None = None, batch: int = 1, *, eth_camera: PinholeCamera | None = None,
                 alpha: float = 1.1, limits: TwistLimits | None = None, camera_frame: str = "cih") -> None:
        self.cam = cam
        self.config = config or DualCameraCitrusConfig()
        self.switching = switching or SwitchingConfig()
        self.batch = int(require_range("batch", batch, 1, 1e6))
        self.eth_camera = eth_camera or cam
        self.alpha = float(require_range("alpha", alpha, 1.0, 100.0))
        self.z_goal = self.switching.z_d / self.alpha
        self.limits = limits or TwistLimits()
        self.frame = camera_frame
        c = self.config.ibvs
        self.law_config = DualCameraIbvsConfig(gain=c.gain, threshold_px=c.threshold_px,
                                               reference_px=(float(cam.u0), float(cam.v0)), standoff_m=0.0,
                                               eih_rotation_rad=0.0, max_correction_px=c.max_correction_px)
        self._trials = [_Trial(DualCameraIbvs(self.law_config, self.eth_camera, SE3(np.eye(3), np.zeros(3))),
                               CumulativeErrorCompensation(enabled=self.config.compensation))
                        for _ in range(self.batch)]

    # --- state --------------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """A new event in every trial; the compensation memory is kept (:meth:`forget` clears it)."""
        for tr in self._trials:
            tr.new_event()

    def forget(self) -> None:
        """Clear the compensation memory (a new calibration or session)."""
        for tr in self._trials:
            tr.memory.reset()

    @property
    def stage(self) -> list[CitrusEventStage]:
        return [tr.stage for tr in self._trials]

    @property
    def phase(self) -> np.ndarray:
        return np.array([int(self._phase(tr)) for tr in self._trials])

    def memory(self, b: int = 0) -> CumulativeErrorCompensation:
        """Trial ``b``'s (9)-(10) memory."""
        return self._trials[b].memory

    def law(self, b: int = 0) -> DualCameraIbvs:
        """Trial ``b``'s law (its ``k``, ``desired_eth_px``, ``dislocation_px``)."""
        return self._trials[b].law

    def iterations(self, b: int = 0) -> int:
        return self._trials[b].law.k

    def events(self, b: int = 0) -> tuple[int, int]:
        """``(events started, events converged)`` of trial ``b``."""
        tr = self._trials[b]
        return tr.events, tr.converged_events

    @staticmethod
    def _phase(tr: _Trial) -> Phase:
        if tr.stage is CitrusEventStage.MOVE and tr.first_move:
            return Phase.ROTATE
        return _PHASE_OF_STAGE[tr.stage]

    # --- the event ----------------------------------------------------------------------------------------------
    def _start_event(self, tr: _Trial, m_b: np.ndarray, R: np.ndarray, c: np.ndarray) -> bool:
        """k = 0 from the fixed-camera estimate ``m_b`` (base, m) seen by the virtual ETH camera at ``(R, c)``;
        False (nothing changed) when the estimate is unusable."""
        if not np.all(np.isfinite(m_b)):
            return False
        X = R.T @ (m_b - c)
        lo, hi = ETH_DEPTH_RANGE_M
        if not lo <= float(X[2]) <= hi:
            return False
        e = self.eth_camera
        m_F = np.array([e.u0 + e.fx * X[0] / X[2], e.v0 + e.fy * X[1] / X[2]])
        law = DualCameraIbvs(self.law_config, self.eth_camera, SE3(R.copy(), c.copy()))
        try:
            p_B = law.start_event(m_F, float(X[2]), tr.memory.total_px)  # (10), (1)-(2)
        except (InvalidMeasurementError, InvalidParameterError):
            return False
        tr.law = law
        tr.R0 = R.copy()
        tr.setpoint = self._standoff(tr, p_B)
        tr.stage = CitrusEventStage.MOVE
        tr.first_move = True
        tr.events += 1
        return True

    def _standoff(self, tr: _Trial, p_B: np.ndarray) -> np.ndarray:
        """(3) along the optical axis: the camera centre ``standoff_depth_m`` in front of ``p_B`` (m, base)."""
        return np.asarray(p_B, float) - self.config.standoff_depth_m * tr.R0[:, 2]

    def _move(self, tr: _Trial, R: np.ndarray, c: np.ndarray, dt: float) -> tuple[np.ndarray, bool]:
        """The camera-frame linear velocity towards the setpoint and whether the camera has arrived."""
        d = tr.setpoint - c
        dist = float(np.linalg.norm(d))
        if not math.isfinite(dist):
            return np.zeros(3), False
        if dist <= self.config.arrive_tolerance_m:
            return np.zeros(3), True
        k_p = min(self.config.position_gain_1_s, 1.0 / dt)
        speed = min(self.config.speed_m_s, k_p * dist)
        return R.T @ (d * (speed / dist)), False

    def _capture_ready(self, tr: _Trial, t: float, stamp: float, px: tuple[float, float] | None) -> bool:
        """Settled and a frame captured after the dwell (module docstring)."""
        cfg = self.config
        t_ready = tr.arrived_at + cfg.settle_s
        if not (math.isfinite(stamp) and stamp >= t_ready - 1e-9 and stamp > tr.last_stamp):
            return False
        if cfg.fruit_agree_px is None:
            return True
        prev, tr.last_px = tr.last_px, px
        tr.last_stamp = stamp
        if t - tr.arrived_at >= cfg.fruit_settle_timeout_s:
            return True
        return (px is not None and prev is not None
                and math.hypot(px[0] - prev[0], px[1] - prev[1]) <= cfg.fruit_agree_px)

    def _iterate(self, tr: _Trial, m_E: tuple[float, float] | None, z_hat: float, R: np.ndarray, c: np.ndarray,
                 t: float) -> int:
        """One iteration (4)-(8); returns the status."""
        res = tr.law.step(None if m_E is None else np.array(m_E))
        if res.status is IbvsStatus.CONVERGED:
            tr.memory.record_event(tr.law.dislocation_px)  # (9)
            tr.converged_events += 1
            advance = z_hat - self.z_goal if math.isfinite(z_hat) else self.config.standoff_depth_m - self.z_goal
            tr.setpoint = c + max(advance, 0.0) * R[:, 2]
            tr.stage = CitrusEventStage.APPROACH
            return int(Status.OK)
        if res.status is IbvsStatus.MOVE:
            tr.setpoint = self._standoff(tr, res.command_B)  # (5), (7), (3)
            tr.stage = CitrusEventStage.MOVE
            tr.first_move = False
            return int(Status.OK)
        if tr.law.k >= self.config.max_iterations:  # unconverged: a new event from the fixed camera
            tr.new_event()
        if res.status is IbvsStatus.TARGET_LOST:
            return int(Status.TARGET_LOST)
        return int(Status.INVALID_ESTIMATE)

    # --- the stage ----------------------------------------------------------------------------------------------
    def step(self, estimate: FruitEstimate, robot: RobotState, t: float, dt: float) -> Command:
        require_positive("dt", dt)
        B = self.batch
        inputs = FruitInputs(estimate, robot, timing=True)
        v = np.zeros((B, 3))
        status = np.zeros(B, int)
        e_w, e_v1, e_v2 = mehta_error_buffers(B)
        for b, tr in enumerate(self._trials):
            # m_hat: the fixed-camera estimate in the camera frame
            R, c, m_hat, px_raw, z_hat, valid, prox = trial = inputs.trial(b)
            if not trial.pose_finite:
                status[b] = int(Status.NON_FINITE)
                continue
            # the IR switch halts (switching.halt_on_proximity) and always ends the approach (the grasp trigger)
            if tr.stage is CitrusEventStage.REACHED or (prox and (self.switching.halt_on_proximity or tr.stage in (
                    CitrusEventStage.APPROACH, CitrusEventStage.HOLD))):
                tr.stage = CitrusEventStage.REACHED
                status[b] = int(Status.HALTED)
                continue
            px = _pixel(px_raw) if valid else None
            if (valid and (px is None or not math.isfinite(z_hat))) or np.any(np.isinf(m_hat)) or (
                    tr.stage is not CitrusEventStage.START and not np.all(np.isfinite(m_hat))):
                status[b] = int(Status.INVALID_ESTIMATE)  # a measurement flagged valid but unusable: hold
                continue
            X = (np.array([(px[0] - self.cam.u0) / self.cam.fx * z_hat, (px[1] - self.cam.v0) / self.cam.fy * z_hat,
                           z_hat]) if px is not None else m_hat)
            if np.all(np.isfinite(X)) and X[2] > 0:
                e_w[b] = rotation_error(X)
                e_v1[b] = (self.cam.fx * X[0] / X[2], self.cam.fy * X[1] / X[2])
                e_v2[b] = self.alpha * X[2] - self.switching.z_d
            st = int(Status.OK)
            if tr.stage is CitrusEventStage.START:
                m_b = R @ m_hat + c if np.all(np.isfinite(m_hat)) else m_hat
                if not self._start_event(tr, m_b, R, c):
                    status[b] = int(Status.INVALID_ESTIMATE)
                    continue
            vb = np.zeros(3)
            if tr.stage in (CitrusEventStage.MOVE, CitrusEventStage.APPROACH):
                vb, arrived = self._move(tr, R, c, dt)
                if arrived:
                    if tr.stage is CitrusEventStage.APPROACH:
                        tr.stage = CitrusEventStage.HOLD
                    else:
                        tr.stage = CitrusEventStage.SETTLE
                        tr.arrived_at = t
                        tr.last_px = None
            elif tr.stage is CitrusEventStage.SETTLE:
                stamp = inputs.stamp(b)
                if self._capture_ready(tr, t, stamp, px):
                    tr.last_stamp = stamp
                    st = self._iterate(tr, px, z_hat, R, c, t)
            v[b], _, status[b] = limit_twist(vb, np.zeros(3), self.limits, st)
        # the error signals are for logs and reports: a value that overflowed (a degenerate estimate) is undefined
        raw = {"e_w": np.asarray(e_w, float), "e_v1": np.asarray(e_v1, float), "e_v2": np.asarray(e_v2, float)}
        errors = {k: np.where(np.isfinite(x), x, np.nan) for k, x in raw.items()}
        return Command(CommandKind.TWIST, status, twist=Twist(v, np.zeros((B, 3)), self.frame), phase=self.phase,
                       errors=errors)


__all__ = ["ETH_DEPTH_RANGE_M", "CitrusEventStage", "DualCameraCitrus", "DualCameraCitrusConfig"]
