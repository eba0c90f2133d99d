"""Our controller, "sway-predictive continuous robust": prediction of the swaying fruit at the command's time
(latency compensation), feed-forward of its predicted velocity, a continuous robust feedback whose local gain is
set by the controller period (no chattering at a 30 Hz camera), and the cumulative compensation of the calibration
offset between the fixed and hand cameras. Design note and stability argument: ``docs/our_controller.md``.

What it builds on (seed equation numbers):

* Mehta, MacKunis, Burks 2016: the rotate-then-translate sequencing and the rotation error (9) and law (12) while
  rotating; the translation errors (17)-(18) (``e_v1 = p - p_d`` px, ``e_v2 = alpha z - z_d`` m) and the laws (20),
  (23) with their robust term ``e gamma^2 / (||e|| gamma + eps)``, here with ``eps = gamma^2 T / lambda_r`` chosen
  from the controller period ``T`` so that the term's local gain ``gamma^2 / eps`` is ``lambda_r / T`` (the printed
  eps = 5 px^2/s with the bounding gamma_p gives a local gain of ~5e5 1/s, which is what chatters at 30 Hz);
  the IR proximity switch; the approach slow-down ``- w ||e_v1||^2`` of (20).
* Wang et al. (9)-(10): the cumulative compensation. The fixed camera's estimate ``m_F`` is corrected by the
  accumulated hand-camera corrections, ``m_F + sum_k d_k`` with ``d_k = kappa (m_H(tau_k) - m_F(tau_k) - sum_j<k d_j)``
  (``kappa = 1`` for the first), each ``d_k`` from a hand-camera frame captured at ``tau_k``; the corrected
  estimate feeds the predictor while the hand camera does not see the fruit and points the camera when rotating.
* :mod:`harvest_servo.estimation.sway_predictor`: the fruit's position and velocity at any time from late,
  time-stamped measurements (hand-camera centroid and size-based depth (5)-(6) back-projected with the camera pose
  **at capture time**, which this controller keeps for the last ``pose_history_s``).

Translation law (camera frame, applied over the hold ``[t_a, t_a + T]``, ``t_a = t + actuation_delay_s``):

    ``e = R^T (m_hat(t_a) - c(t_a)) - [0, 0, z_d / alpha]``                    (m, predicted relative error)
    ``v_ff = R^T (m_hat(t_a + T) - m_hat(t_a)) / T``                             (mean predicted fruit velocity)
    ``v_xy = v_ff,xy + k_l e_xy + e_xy gamma_l^2 / (||e_xy|| gamma_l + eps_l)``
    ``v_z = v_ff,z + sat_{v_approach}(k_z e_z + e_z gamma_d^2 / (|e_z| gamma_d + eps_z) - w ||e_v1||^2)``

with ``e_v1 = f [e_x, e_y] / (e_z + z_d / alpha)`` (px) the predicted image error. Each axis's closed loop over one
period is ``e+ = (1 - T (k + local robust gain)) e + T delta``, ``delta`` the residual of the fruit-velocity
prediction; ``(k + gamma^2 / eps) T <= max_loop_gain < 1`` is enforced (``k`` is lowered where needed), so the
sampled loop is monotone (no sign alternation, no chattering) at any controller rate.

Sign conventions: those of Mehta's laws (camera twist in the camera frame, ``v_cz > 0`` towards a fruit in front
of the camera, ``e_w`` of (9), base frame ``x_b = R x_c + c``). Input guards: a non-finite robot pose gives a zero
command and ``NON_FINITE``; a non-finite measurement flagged valid (or a non-finite fixed-camera estimate while no
prediction is available) gives a zero command and ``INVALID_ESTIMATE`` and never reaches the predictor; the output
is finite and within ``limits`` always (direction-preserving scaling).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.fruit_inputs import FruitInputs, TrialInput, mehta_error_buffers
from harvest_servo.control.rotate_then_translate import SwitchingConfig
from harvest_servo.errors import InvalidMeasurementError, require_positive, require_range
from harvest_servo.estimation.sway_predictor import SwayModel, SwayPredictor
from harvest_servo.geometry.twist import Twist
from harvest_servo.safety.limits import TwistLimits, limit_twist
from harvest_servo.stages.records import Command, CommandKind, EstimateStatus, FruitEstimate, Phase, RobotState, Status

_ROTATE, _TRANSLATE, _REACHED = int(Phase.ROTATE), int(Phase.TRANSLATE), int(Phase.REACHED)


@dataclass(frozen=True)
class PredictiveRobustGains:
    """Gains (SI). ``k_w`` (1/s), ``gamma_w`` (rad/s) of the rotation law (12); ``k_lateral``, ``k_depth`` (1/s);
    ``gamma_lateral``, ``gamma_depth`` (m/s) the bounds on the residual fruit-velocity prediction error the robust
    terms reject; ``robust_fraction`` ``lambda_r``: the robust terms' local gain times ``T``; ``max_loop_gain``:
    the bound on ``(k + gamma^2/eps) T``; ``alpha`` of (18); ``w`` (m/(s px^2)) of (20); ``v_approach_max`` (m/s)
    cap on the approach feedback; ``actuation_delay_s``; ``offset_gain`` ``kappa`` of the cumulative compensation;
    ``hand_sigma_px`` the hand camera's centroid noise; ``fixed_sigma_m`` the fixed camera's position noise;
    ``handover_s`` how long without a usable hand frame before the fixed camera feeds the predictor again;
    ``coast_s`` how long the translation coasts on the prediction without a hand frame (then TARGET_LOST);
    ``association_gate_m`` the association gate: a hand frame is the target's only if its centroid's ray passes
    within this distance (m, lateral, at the reference's depth) of the target's reference position at the capture
    time (the prediction, or before any the offset-compensated fixed-camera estimate); ``inf`` disables it."""

    k_w: float = 12.0
    gamma_w: float = 0.5
    k_lateral: float = 12.0
    k_depth: float = 6.0
    gamma_lateral: float = 0.05
    gamma_depth: float = 0.05
    robust_fraction: float = 0.2
    max_loop_gain: float = 0.7
    alpha: float = 1.1
    w: float = 0.5e-3
    v_approach_max: float = 3.0
    actuation_delay_s: float = 0.0
    offset_gain: float = 0.1
    hand_sigma_px: float = 1.0
    fixed_sigma_m: float = 0.01
    handover_s: float = 0.3
    coast_s: float = 0.3
    association_gate_m: float = 0.08

    def __post_init__(self) -> None:
        for name in ("k_w", "k_lateral", "k_depth", "v_approach_max", "hand_sigma_px", "fixed_sigma_m"):
            require_positive(name, getattr(self, name))
        for name in ("gamma_w", "gamma_lateral", "gamma_depth", "w"):
            require_range(name, getattr(self, name), 0.0, 1e4)
        require_range("robust_fraction", self.robust_fraction, 0.0, 1.0, lo_open=True, hi_open=True)
        require_range("max_loop_gain", self.max_loop_gain, self.robust_fraction, 1.0, lo_open=True, hi_open=True)
        require_range("alpha", self.alpha, 1.0, 100.0)
        require_range("actuation_delay_s", self.actuation_delay_s, 0.0, 10.0)
        require_range("offset_gain", self.offset_gain, 0.0, 1.0)
        require_range("handover_s", self.handover_s, 0.0, 1e3)
        require_range("coast_s", self.coast_s, 0.0, 1e3)
        require_positive("association_gate_m", self.association_gate_m)


def robust_term(e: np.ndarray, gamma: float, eps: float) -> np.ndarray:
    """Mehta's continuous robust term ``e gamma^2 / (||e|| gamma + eps)`` (units of ``e`` per s); zero for
    ``gamma = 0``. Its magnitude is below ``gamma`` and its local gain at ``e = 0`` is ``gamma^2 / eps``."""
    if gamma == 0.0:
        return np.zeros_like(e)
    return e * (gamma * gamma / (float(np.linalg.norm(e)) * gamma + eps))


def loop_gains(k: float, gamma: float, T: float, robust_fraction: float, max_loop_gain: float
               ) -> tuple[float, float]:
    """``(k_eff, eps)`` for a controller period ``T`` (s): ``eps = gamma^2 T / lambda_r`` (robust local gain
    ``lambda_r / T``) and ``k_eff = min(k, (max_loop_gain - lambda_r) / T)`` (so ``(k_eff + gamma^2/eps) T <=
    max_loop_gain``)."""
    eps = gamma * gamma * T / robust_fraction if gamma > 0 else 1.0
    return min(k, (max_loop_gain - robust_fraction) / T), eps


class _Trial:
    """The per-trial state: predictor, pose and fixed-camera histories, offset, phase."""

    def __init__(self, model: SwayModel, pose_history_s: float) -> None:
        self.predictor = SwayPredictor(model)
        self.poses: deque[tuple[float, np.ndarray, np.ndarray]] = deque()
        self.fixed: deque[tuple[float, np.ndarray]] = deque()
        self.history_s = pose_history_s
        self.offset = np.zeros(3)  # sum_k d_k (m, base frame): added to the fixed camera's estimate
        self.offset_events = 0
        self.phase = _ROTATE
        self.last_stamp = -math.inf  # capture time of the last hand frame processed
        self.last_hand = -math.inf  # arrival (processing) time of the last usable hand frame
        self.last_fixed_feed = -math.inf
        self.lost_time = 0.0

    def pose_at(self, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        for st, R, c in reversed(self.poses):
            if abs(st - t) <= 1e-9:
                return R, c
            if st < t:
                break
        return None

    def fixed_at(self, t: float) -> np.ndarray | None:
        for st, m in reversed(self.fixed):
            if abs(st - t) <= 1e-9:
                return m
            if st < t:
                break
        return None

    def remember(self, t: float, R: np.ndarray, c: np.ndarray, m_fixed: np.ndarray | None) -> None:
        self.poses.append((t, R, c))
        while self.poses and self.poses[0][0] < t - self.history_s:
            self.poses.popleft()
        if m_fixed is not None:
            self.fixed.append((t, m_fixed))
            while self.fixed and self.fixed[0][0] < t - self.history_s:
                self.fixed.popleft()


class PredictiveRobustController:
    """The controller stage (batched over ``B`` trials, each with its own predictor): see the module docstring.

    ``step(estimate, robot, t, dt)`` takes the citrus estimator's :class:`FruitEstimate` (the fixed camera's
    estimate in the hand-camera frame, the newest hand-camera centroid, size-based depth, validity and capture
    time) and the robot state (camera pose, IR switch); returns a camera-twist :class:`Command` with phase, status
    and the errors ``e_w`` (rad), ``e_v1`` (px, predicted), ``e_v2`` (m, predicted)."""

    def __init__(self, cam: PinholeCamera, gains: PredictiveRobustGains | None = None,
                 switching: SwitchingConfig | None = None, batch: int = 1, *, model: SwayModel | None = None,
                 limits: TwistLimits | None = None, fixed_feed_period_s: float = 1.0 / 30.0,
                 pose_history_s: float = 2.0, camera_frame: str = "cih") -> None:
        self.cam = cam
        self.gains = gains or PredictiveRobustGains()
        self.cfg = switching or SwitchingConfig()
        self.batch = int(require_range("batch", batch, 1, 1e6))
        self.model = model or SwayModel()
        self.limits = limits or TwistLimits()
        self.fixed_feed_period_s = require_range("fixed_feed_period_s", fixed_feed_period_s, 0.0, 1e3)
        self.pose_history_s = require_positive("pose_history_s", pose_history_s)
        self.frame = camera_frame
        self.z_star = self.cfg.z_d / self.gains.alpha
        self.reset()

    def reset(self) -> None:
        self.trials = [_Trial(self.model, self.pose_history_s) for _ in range(self.batch)]

    @property
    def phase(self) -> np.ndarray:
        return np.array([tr.phase for tr in self.trials])

    def step(self, estimate: FruitEstimate, robot: RobotState, t: float, dt: float) -> Command:
        B = self.batch
        T = require_positive("dt", dt)
        inputs = FruitInputs(estimate, robot, timing=True)
        v = np.zeros((B, 3))
        w = np.zeros((B, 3))
        status = np.zeros(B, int)
        e_w, e_v1, e_v2 = mehta_error_buffers(B)
        for b, tr in enumerate(self.trials):
            out = self._step_one(tr, inputs.trial(b), inputs.status(b), inputs.stamp(b), t, T)
            v[b], w[b], status[b], e_w[b], e_v1[b], e_v2[b] = out
        errors = {"e_w": e_w, "e_v1": e_v1, "e_v2": e_v2}
        return Command(CommandKind.TWIST, status, twist=Twist(v, w, self.frame), phase=self.phase, errors=errors)

    # --- one trial ---------------------------------------------------------------------------------------------
    def _hand_position(self, tr: _Trial, p: np.ndarray, z: float, stamp: float) -> np.ndarray | None:
        """(5)-(6) + back-projection: the fruit in the base frame from the centroid (px) and size-based depth (m)
        with the camera pose at the capture time ``stamp`` (``None`` when that pose is no longer held)."""
        pose = tr.pose_at(stamp)
        if pose is None:
            return None
        R, c = pose
        cam = self.cam
        X = np.array([(p[0] - cam.u0) / cam.fx * z, (p[1] - cam.v0) / cam.fy * z, z])
        return R @ X + c

    def _step_one(self, tr: _Trial, trial: TrialInput, est_status: int, stamp: float, t: float, T: float
                  ) -> tuple[np.ndarray, np.ndarray, int, np.ndarray, np.ndarray, float]:
        g, cfg, cam = self.gains, self.cfg, self.cam
        R, c, m_cih, p, z, valid, prox = trial
        zero = np.zeros(3)
        nan2 = np.full(2, np.nan)
        if not trial.pose_finite:
            return zero, zero, int(Status.NON_FINITE), zero, nan2, math.nan
        invalid = False
        # the fixed camera's estimate, in the base frame (the estimator expressed it with this same pose)
        m_fixed = None
        if np.all(np.isfinite(m_cih)) and float(m_cih @ m_cih) > 0:
            m_fixed = R @ m_cih + c
        elif not np.all(np.isfinite(m_cih)):
            invalid = True
        tr.remember(t, R, c, m_fixed)
        pred = tr.predictor
        # a new hand-camera frame (the estimate holds the newest frame; a new one has a new capture time)
        if math.isfinite(stamp) and stamp != tr.last_stamp:
            tr.last_stamp = stamp
            finite = bool(np.all(np.isfinite(p))) and math.isfinite(z)
            if valid and not finite:
                invalid = True
            m = cfg.fov_margin_px
            in_view = (valid and finite and z > 0 and m <= p[0] <= cam.width - m and m <= p[1] <= cam.height - m)
            if in_view:
                m_hand = self._hand_position(tr, p, z, stamp)
                if m_hand is not None and np.all(np.isfinite(m_hand)) and self._associated(tr, m_hand, stamp):
                    self._hand_update(tr, m_hand, z, stamp, t)
        elif valid and not (bool(np.all(np.isfinite(p))) and math.isfinite(z)):
            invalid = True
        # the fixed camera (offset-compensated) feeds the predictor while the hand camera does not see the fruit
        if (m_fixed is not None and t - tr.last_hand > g.handover_s
                and t - tr.last_fixed_feed >= self.fixed_feed_period_s - 1e-12):
            try:
                pred.update(m_fixed + tr.offset, t, g.fixed_sigma_m)
                tr.last_fixed_feed = t
            except InvalidMeasurementError:  # pragma: no cover - m_fixed is finite here
                invalid = True
        if invalid:
            return zero, zero, int(Status.INVALID_ESTIMATE), zero, nan2, math.nan
        # phase: REACHED is absorbing (halt on the IR switch)
        if tr.phase == _REACHED or (prox and cfg.halt_on_proximity):
            tr.phase = _REACHED
            return zero, zero, int(Status.HALTED), zero, nan2, math.nan
        t_a = t + g.actuation_delay_s
        if pred.initialised:
            pa = pred.predict(t_a)
            pb = pred.predict(t_a + T)
            m_a, v_f = pa.position_m, (pb.position_m - pa.position_m) / T
        elif m_fixed is not None:
            m_a, v_f = m_fixed + tr.offset, np.zeros(3)
        else:
            return zero, zero, int(Status.INVALID_ESTIMATE), zero, nan2, math.nan
        if not (np.all(np.isfinite(m_a)) and np.all(np.isfinite(v_f))):
            return zero, zero, int(Status.INVALID_ESTIMATE), zero, nan2, math.nan
        X = R.T @ (m_a - c)  # predicted fruit in the camera frame at t_a
        u = R.T @ v_f  # its predicted velocity, camera frame
        # (9): rotation error of the predicted fruit direction
        s = math.hypot(X[0], X[1])
        theta = math.atan2(s, X[2])
        if s > 1e-12 * abs(X[2]):
            e_w = np.array([X[1] / s * theta, -X[0] / s * theta, 0.0])
        elif X[2] < 0:
            e_w = np.array([math.pi, 0.0, 0.0])
        else:
            e_w = np.zeros(3)
        n_ew = float(np.linalg.norm(e_w))
        recent = t - tr.last_hand <= max(g.coast_s, 1.5 * T) + 1e-9
        if tr.phase == _ROTATE and recent and n_ew <= cfg.rotation_tolerance:
            tr.phase = _TRANSLATE
        status = int(Status.OK)
        v_c = np.zeros(3)
        w_c = np.zeros(3)
        if tr.phase == _ROTATE:
            k_w, eps_w = loop_gains(g.k_w, g.gamma_w, T, g.robust_fraction, g.max_loop_gain)
            # feed-forward of the line-of-sight rate X x u / |X|^2 (pointing kept while the fruit moves), planar
            nX2 = float(X @ X)
            w_ff = np.cross(X, u) / nX2 if nX2 > 0 else np.zeros(3)
            w_ff[2] = 0.0
            w_c = w_ff - k_w * e_w - robust_term(e_w, g.gamma_w, eps_w)
        elif tr.phase == _TRANSLATE:
            if not recent:
                tr.lost_time += T
                status = int(Status.INVALID_ESTIMATE if est_status in (int(EstimateStatus.OUT_OF_RANGE),
                                                                        int(EstimateStatus.NON_FINITE))
                             else Status.TARGET_LOST)
                if tr.lost_time > cfg.lost_timeout_s:
                    tr.phase, tr.lost_time = _ROTATE, 0.0
            else:
                tr.lost_time = 0.0
                e = X - np.array([0.0, 0.0, self.z_star])
                k_l, eps_l = loop_gains(g.k_lateral, g.gamma_lateral, T, g.robust_fraction, g.max_loop_gain)
                k_z, eps_z = loop_gains(g.k_depth, g.gamma_depth, T, g.robust_fraction, g.max_loop_gain)
                exy = e[:2]
                v_xy = u[:2] + k_l * exy + robust_term(exy, g.gamma_lateral, eps_l)
                zc = X[2] if X[2] > 1e-6 else 1e-6
                ev1 = np.array([cam.fx * X[0] / zc, cam.fy * X[1] / zc])
                fb_z = k_z * e[2] + float(robust_term(e[2:], g.gamma_depth, eps_z)[0]) - g.w * float(ev1 @ ev1)
                fb_z = min(max(fb_z, -g.v_approach_max), g.v_approach_max)
                v_c = np.array([v_xy[0], v_xy[1], u[2] + fb_z])
        e_v1 = nan2
        e_v2 = math.nan
        if X[2] > 0:
            e_v1 = np.array([cam.fx * X[0] / X[2], cam.fy * X[1] / X[2]])
            e_v2 = g.alpha * X[2] - cfg.z_d
        v_c, w_c, status = limit_twist(v_c, w_c, self.limits, status)
        return v_c, w_c, status, e_w, e_v1, e_v2

    def _associated(self, tr: _Trial, m_hand: np.ndarray, stamp: float) -> bool:
        """Whether the hand frame (fruit position ``m_hand``, base frame, captured at ``stamp``) is the target's:
        its centroid's ray passes within ``association_gate_m`` of the reference at the reference's depth. The
        reference is the predictor's position at ``stamp``, or before its first update the offset-compensated
        fixed-camera estimate; with neither the frame is accepted. Only the ray is tested (the centroid is
        reliable; the size-based depth of an occluded or clipped silhouette is not), so the calibration offset's
        lateral part, not its depth part, must stay within the gate.

        Why: the estimator takes the hand detection nearest the fixed camera's projection, also while the target
        is outside the hand image (before the rotation has turned the camera to it) or hidden: that detection is a
        neighbour. Fed to the predictor, and to the first, full (``kappa = 1``) offset correction, it would move
        the pointing to the neighbour, which keeps it the detection nearest the projection: the approach locks on
        the neighbour."""
        pose = tr.pose_at(stamp)
        if pose is None:
            return True
        if tr.predictor.initialised:
            ref = tr.predictor.predict(stamp).position_m
        else:
            m_f = tr.fixed_at(stamp)
            if m_f is None:
                return True
            ref = m_f + tr.offset
        if not np.all(np.isfinite(ref)):
            return True
        R, c = pose
        X, Xh = R.T @ (ref - c), R.T @ (m_hand - c)
        if X[2] <= 0.0 or Xh[2] <= 0.0:
            return False
        miss = Xh[:2] * (X[2] / Xh[2]) - X[:2]
        return float(np.hypot(miss[0], miss[1])) <= self.gains.association_gate_m

    def _hand_update(self, tr: _Trial, m_hand: np.ndarray, z: float, stamp: float, t: float) -> None:
        """Feed a hand-camera position (captured at ``stamp``) to the predictor, and the cumulative offset
        compensation (Wang (9)-(10)) with the fixed camera's estimate at the same capture time."""
        g = self.gains
        m_f = tr.fixed_at(stamp)
        if m_f is not None:
            d = m_hand - (m_f + tr.offset)
            if tr.offset_events == 0:
                tr.offset = tr.offset + d  # the first correction in full (10)
                tr.predictor.shift_rest(d)  # what the predictor learnt from the fixed camera, corrected
            else:
                tr.offset = tr.offset + g.offset_gain * d
            tr.offset_events += 1
        cam = self.cam
        sig = g.hand_sigma_px * z / min(cam.fx, cam.fy)
        # the depth from size is noisier than the centroid; isotropic, a little above the centroid noise
        tr.predictor.update(m_hand, stamp, max(2.0 * sig, 1e-5))
        tr.last_hand = t



__all__ = ["PredictiveRobustController", "PredictiveRobustGains", "loop_gains", "robust_term"]
