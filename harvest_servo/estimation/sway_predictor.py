"""Fruit-sway predictor: an extended Kalman filter on the fruit's 3-D position with a harmonic-oscillator model of
the fruit on its stem and the swing frequency identified on line.

What it builds on. Mehta 2016 models the fruit motion as a pendulum sway, eqs. (53)-(54): ``th = A cos(omega t)``
drives ``[r cos th sin th, r sin^2 th, -r cos th]``. To second order in ``A`` the horizontal swing moves at the
fundamental ``omega`` and the lift (and, for (53), the lateral ``sin^2`` term) at ``2 omega``; a real fruit on a
stem swings the same way, at one natural frequency set by the stem, damped. The model here is that structure
without the seed's constants: per base-frame axis ``a``

    ``m_a(t) = b_a + sum_h x_{h,a}(t)``,   ``x_h'' = -(h omega)^2 x_h - 2 zeta (h omega) x_h'``,  ``h in harmonics``

with a slowly varying rest position ``b`` (random walk), the harmonic offsets ``x_h`` and velocities ``x_h'``
(driven by white acceleration noise, so amplitudes and phases can drift) and **one** natural frequency ``omega``
shared by all axes and harmonics (random walk, clipped to ``omega_bounds_rad_s``) -- the extended state
``[b (3), (x_h (3), v_h (3)) per harmonic, omega]``. ``omega`` enters the transition non-linearly (the EKF uses
the exact transition of the linear part for the current ``omega`` and its derivative in ``omega``), so it is
identified from the measurements as soon as the fruit swings.

Why 3-D in the base frame, not the image: the fruit's motion is simple (a fixed oscillator) only in the base
frame; in the image it is mixed with the camera's own motion, which the robot knows exactly. Measurements are
therefore fruit positions in the base frame: the hand camera's centroid and size-based depth (5)-(6) back-
projected with the robot's camera pose **at the capture time**, or the fixed camera's estimate before the hand
camera sees the fruit. Each carries its capture time ``stamp_s``.

Latency. :meth:`SwayPredictor.predict` propagates the mean to any time, so the controller asks for the fruit's
position and velocity at the time its command is applied (capture -> now -> + actuation delay). Measurements may
arrive out of sequence (a hand-camera frame captured 100 ms ago after fixed-camera updates stamped "now"): the
filter keeps its last ``history_s`` of updates and re-filters from the newest update not after the late stamp
(rollback and replay, exact for the EKF's linearisation sequence). A measurement older than the history is
dropped (``update`` returns ``False``).

Gating: an update whose normalised innovation ``nu^T S^-1 nu`` exceeds ``gate`` (chi-square, 3 dof) is rejected;
after ``max_rejections`` consecutive rejections the filter restarts on the measurement (the fruit was swapped, or
the prior was wrong).

Units: m, s, rad/s; base frame. Sign convention: ``velocity = d/dt position`` in the base frame.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from harvest_servo.errors import InvalidMeasurementError, InvalidParameterError, require_positive, require_range


@dataclass(frozen=True)
class SwayModel:
    """Parameters of the predictor (SI).

    ``omega0_rad_s`` prior natural frequency and its standard deviation ``omega_sigma_rad_s``; ``omega_bounds_rad_s``
    the identified frequency is clipped into; ``harmonics`` multiples of ``omega`` modelled on every axis;
    ``damping`` the modal damping ratio ``zeta`` in ``[0, 0.9]``; ``amplitude_sigma_m`` prior std of each harmonic
    offset; ``accel_noise`` white-acceleration spectral density of each harmonic (m^2/s^3); ``rest_noise`` of the
    rest position's random walk (m^2/s); ``omega_noise`` of the frequency's random walk (rad^2/s^3);
    ``history_s`` how far back out-of-sequence measurements are accepted; ``gate`` the chi-square gate (3 dof);
    ``max_rejections`` consecutive gated measurements before a restart."""

    omega0_rad_s: float = 5.0
    omega_sigma_rad_s: float = 2.0
    omega_bounds_rad_s: tuple[float, float] = (0.5, 40.0)
    harmonics: tuple[int, ...] = (1, 2)
    damping: float = 0.0
    amplitude_sigma_m: float = 0.15
    accel_noise: float = 1e-4
    rest_noise: float = 1e-5
    omega_noise: float = 1e-3
    history_s: float = 2.0
    gate: float = 400.0
    max_rejections: int = 10
    bank_window_s: float = 2.0
    bank_min_span_s: float = 0.5
    reseed_tolerance: float = 0.08

    def __post_init__(self) -> None:
        lo, hi = self.omega_bounds_rad_s
        require_range("omega_bounds_rad_s[0]", lo, 0.0, 1e4, lo_open=True)
        require_range("omega_bounds_rad_s[1]", hi, lo, 1e4, lo_open=True)
        require_range("omega0_rad_s", self.omega0_rad_s, lo, hi)
        require_positive("omega_sigma_rad_s", self.omega_sigma_rad_s)
        if not self.harmonics or len(set(self.harmonics)) != len(self.harmonics) or any(
                not isinstance(h, int) or not 1 <= h <= 10 for h in self.harmonics):
            raise InvalidParameterError(f"harmonics = {self.harmonics!r} must be distinct integers in [1, 10]")
        require_range("damping", self.damping, 0.0, 0.9)
        require_positive("amplitude_sigma_m", self.amplitude_sigma_m)
        for name in ("accel_noise", "rest_noise", "omega_noise"):
            require_range(name, getattr(self, name), 0.0, 1e6)
        require_positive("history_s", self.history_s)
        require_positive("gate", self.gate)
        require_range("max_rejections", self.max_rejections, 1, 1e6)
        require_positive("bank_window_s", self.bank_window_s)
        require_range("bank_min_span_s", self.bank_min_span_s, 0.0, 1e3)
        require_range("reseed_tolerance", self.reseed_tolerance, 0.0, 10.0, lo_open=True)


class SwayPrediction(NamedTuple):
    """The fruit at one time: position (m) and velocity (m/s), base frame."""

    position_m: np.ndarray
    velocity_m_s: np.ndarray


def oscillator_transition(Omega: float, zeta: float, dt: float) -> tuple[float, float, float, float]:
    """Exact transition ``[[a, b], [c, d]]`` of ``x'' = -Omega^2 x - 2 zeta Omega x'`` over ``dt`` (s), ``0 <= zeta
    < 1`` (underdamped), ``Omega > 0`` (rad/s); ``dt`` may be negative (backwards in time)."""
    if zeta == 0.0:
        c, s = math.cos(Omega * dt), math.sin(Omega * dt)
        return c, s / Omega, -Omega * s, c
    wd = Omega * math.sqrt(1.0 - zeta * zeta)
    sg = zeta * Omega
    e = math.exp(-sg * dt)
    c, s = math.cos(wd * dt), math.sin(wd * dt)
    return e * (c + sg / wd * s), e * s / wd, -e * Omega * Omega / wd * s, e * (c - sg / wd * s)


class FrequencyBank:
    """Global (coarse) identification of the swing frequency: a bank of linear Kalman filters, one per candidate
    ``omega_i`` on a log-spaced grid over ``bounds``, each with the single-harmonic model ``m_a = b_a + x_a``,
    ``x'' = -omega_i^2 x`` per axis (isotropic measurement noise, so one 3x3 covariance serves the three axes). Each
    candidate scores the log-likelihood of its innovations, forgotten with time constant ``window_s``; the estimate is
    the best candidate refined by a parabola through its neighbours' scores (in ``log omega``).

    Why a bank beside the EKF: frequency estimation by an EKF is local (started far from the truth it locks onto a
    sub-harmonic, ``omega / 2``, whose second harmonic explains the swing); the bank has no such basin, and a
    single-harmonic candidate at ``omega / 2`` cannot explain a swing at ``omega``."""

    def __init__(self, bounds: tuple[float, float] = (0.5, 40.0), n: int = 48, window_s: float = 2.0,
                 accel_noise: float = 1e-3, amplitude_sigma_m: float = 0.15) -> None:
        lo, hi = bounds
        require_range("bounds[0]", lo, 0.0, 1e4, lo_open=True)
        require_range("bounds[1]", hi, lo, 1e4, lo_open=True)
        require_range("n", n, 3, 1e4)
        self.omegas = np.geomspace(lo, hi, int(n))
        self.window_s = require_positive("window_s", window_s)
        self.q = require_range("accel_noise", accel_noise, 0.0, 1e6)
        self.a0 = require_positive("amplitude_sigma_m", amplitude_sigma_m)
        self.reset()

    def reset(self) -> None:
        N = self.omegas.size
        self.s: np.ndarray | None = None  # (N, 3 states, 3 axes)
        self.P = np.zeros((N, 3, 3))
        self.score = np.zeros(N)
        self.t = -math.inf
        self.updates = 0

    def update(self, z: np.ndarray, stamp_s: float, var_m2: float) -> None:
        """One measurement ``z`` (m, base frame) at ``stamp_s`` (s, in sequence; an older one is ignored) with
        variance ``var_m2`` (m^2) per axis."""
        om = self.omegas
        N = om.size
        if self.s is None:
            self.s = np.zeros((N, 3, 3))
            self.s[:, 0, :] = z
            a0 = self.a0
            self.P[:] = np.diag([var_m2 + a0 * a0, a0 * a0, 0.0])
            self.P[:, 0, 1] = self.P[:, 1, 0] = -a0 * a0
            self.P[:, 2, 2] = (a0 * om) ** 2
            self.t, self.updates = stamp_s, 1
            return
        dt = stamp_s - self.t
        if dt < 0:
            return
        if dt > 0:
            c, sn = np.cos(om * dt), np.sin(om * dt)
            F = np.zeros((N, 3, 3))
            F[:, 0, 0] = 1.0
            F[:, 1, 1], F[:, 1, 2], F[:, 2, 1], F[:, 2, 2] = c, sn / om, -om * sn, c
            self.s = F @ self.s
            q = self.q
            Q = np.array([[0.0, 0.0, 0.0], [0.0, q * dt ** 3 / 3, q * dt ** 2 / 2], [0.0, q * dt ** 2 / 2, q * dt]])
            self.P = F @ self.P @ np.swapaxes(F, 1, 2) + Q
            self.score *= math.exp(-dt / self.window_s)
        nu = z[None, :] - (self.s[:, 0, :] + self.s[:, 1, :])  # (N, 3)
        Ph = self.P[:, :, 0] + self.P[:, :, 1]  # P H^T, H = [1, 1, 0]
        S = Ph[:, 0] + Ph[:, 1] + var_m2
        K = Ph / S[:, None]
        self.s = self.s + K[:, :, None] * nu[:, None, :]
        self.P = self.P - K[:, :, None] * Ph[:, None, :]
        self.P = 0.5 * (self.P + np.swapaxes(self.P, 1, 2))
        self.score += -0.5 * (np.sum(nu * nu, axis=1) / S + 3.0 * np.log(S))
        self.t = stamp_s
        self.updates += 1

    def shift_rest(self, d: np.ndarray) -> None:
        """Add ``d`` (m) to every candidate's rest position (see :meth:`SwayPredictor.shift_rest`)."""
        if self.s is not None:
            self.s[:, 0, :] += d

    def estimate(self) -> float:
        """The best candidate, refined by a parabola in ``log omega`` (rad/s); NaN before two updates."""
        if self.updates < 2:
            return math.nan
        sc = self.score
        i = int(np.argmax(sc))
        lw = np.log(self.omegas)
        if 0 < i < sc.size - 1:
            a, b, c = sc[i - 1], sc[i], sc[i + 1]
            den = a - 2 * b + c
            if den < 0:
                off = 0.5 * (a - c) / den
                return float(math.exp(lw[i] + off * (lw[i + 1] - lw[i])))
        return float(self.omegas[i])


class SwayPredictor:
    """EKF of the module docstring for one fruit. ``update(position_b, stamp_s, sigma_m)`` ingests a measurement;
    ``predict(t)`` gives the position and velocity at ``t``; ``omega`` the identified frequency (rad/s)."""

    def __init__(self, model: SwayModel | None = None) -> None:
        self.model = model or SwayModel()
        m = self.model
        self.bank = FrequencyBank(m.omega_bounds_rad_s, window_s=m.bank_window_s,
                                  amplitude_sigma_m=m.amplitude_sigma_m)
        self._H = len(self.model.harmonics)
        self.n = 3 + 6 * self._H + 1
        Hm = np.zeros((3, self.n))
        Hm[:, :3] = np.eye(3)
        for j in range(self._H):
            Hm[:, 3 + 6 * j:6 + 6 * j] = np.eye(3)
        self._Hm = Hm
        self.reset()

    # --- state -----------------------------------------------------------------------------------------------
    def reset(self) -> None:
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.t = -math.inf
        self.updates = 0
        self.rejections = 0
        self.reseeds = 0
        self._bank_t0 = math.inf
        if hasattr(self, "bank"):
            self.bank.reset()
        # (stamp, z, R, x after, P after) of each update, the last history_s of them
        self._history: deque[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = deque()

    @property
    def initialised(self) -> bool:
        return self.x is not None

    @property
    def omega(self) -> float:
        """Identified natural frequency (rad/s); the prior before the first measurement."""
        return float(self.x[-1]) if self.x is not None else self.model.omega0_rad_s

    @property
    def omega_sigma(self) -> float:
        """Standard deviation of the frequency estimate (rad/s)."""
        return float(math.sqrt(self.P[-1, -1])) if self.P is not None else self.model.omega_sigma_rad_s

    @property
    def rest_m(self) -> np.ndarray:
        """Estimated rest (mean) position of the fruit (m, base frame); NaN before the first measurement."""
        return self.x[:3].copy() if self.x is not None else np.full(3, np.nan)

    def shift_rest(self, delta_m: np.ndarray) -> None:
        """Add ``delta_m`` (m) to the rest position, in the current state and the history (a change of the frame
        the past measurements were expressed in, e.g. a calibration offset learned between two cameras)."""
        d = np.asarray(delta_m, float).reshape(3)
        if not np.all(np.isfinite(d)):
            raise InvalidMeasurementError("delta_m must be finite (m)")
        if self.x is None:
            return
        self.bank.shift_rest(d)
        self.x[:3] += d
        for i, (st, z, R, x, P) in enumerate(self._history):
            x2 = x.copy()
            x2[:3] += d
            self._history[i] = (st, z + d, R, x2, P)

    def _initial(self, z: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        x = np.zeros(self.n)
        x[:3] = z
        x[-1] = m.omega0_rad_s
        P = np.zeros((self.n, self.n))
        P[:3, :3] = R + np.eye(3) * sum((m.amplitude_sigma_m / h ** 2) ** 2 for h in m.harmonics)
        for j, h in enumerate(m.harmonics):
            i = 3 + 6 * j
            sa = m.amplitude_sigma_m / h ** 2  # a higher harmonic is a second-order effect of the swing
            P[i:i + 3, i:i + 3] = np.eye(3) * sa ** 2
            P[i + 3:i + 6, i + 3:i + 6] = np.eye(3) * (sa * h * m.omega0_rad_s) ** 2
            # the offsets sum to the measurement: b and the offsets are correlated (b = z - sum x)
            P[:3, i:i + 3] = P[i:i + 3, :3] = -np.eye(3) * sa ** 2
        P[-1, -1] = m.omega_sigma_rad_s ** 2
        return x, P

    # --- model -----------------------------------------------------------------------------------------------
    def _propagate_mean(self, x: np.ndarray, dt: float) -> np.ndarray:
        m = self.model
        out = x.copy()
        om = float(x[-1])
        for j, h in enumerate(m.harmonics):
            i = 3 + 6 * j
            a, b, c, d = oscillator_transition(h * om, m.damping, dt)
            p, v = x[i:i + 3], x[i + 3:i + 6]
            out[i:i + 3] = a * p + b * v
            out[i + 3:i + 6] = c * p + d * v
        return out

    def _propagate(self, x: np.ndarray, P: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """EKF prediction over ``dt >= 0`` (s)."""
        if dt <= 0.0:
            return x, P
        m = self.model
        n = self.n
        om = float(x[-1])
        F = np.eye(n)
        Q = np.zeros((n, n))
        Q[:3, :3] = np.eye(3) * m.rest_noise * dt
        dom = 1e-6 * max(om, 1.0)
        xn = x.copy()
        for j, h in enumerate(m.harmonics):
            q = m.accel_noise / h ** 2
            q11, q12, q22 = q * dt ** 3 / 3.0, q * dt ** 2 / 2.0, q * dt
            i = 3 + 6 * j
            a, b, c, d = oscillator_transition(h * om, m.damping, dt)
            ap, bp, cp, dp = oscillator_transition(h * (om + dom), m.damping, dt)
            am, bm, cm, dm = oscillator_transition(h * (om - dom), m.damping, dt)
            p, v = x[i:i + 3], x[i + 3:i + 6]
            xn[i:i + 3] = a * p + b * v
            xn[i + 3:i + 6] = c * p + d * v
            ix, iv = slice(i, i + 3), slice(i + 3, i + 6)
            F[ix, ix] = np.eye(3) * a
            F[ix, iv] = np.eye(3) * b
            F[iv, ix] = np.eye(3) * c
            F[iv, iv] = np.eye(3) * d
            F[ix, -1] = ((ap - am) * p + (bp - bm) * v) / (2 * dom)
            F[iv, -1] = ((cp - cm) * p + (dp - dm) * v) / (2 * dom)
            Q[ix, ix] = np.eye(3) * q11
            Q[ix, iv] = Q[iv, ix] = np.eye(3) * q12
            Q[iv, iv] = np.eye(3) * q22
        Q[-1, -1] = m.omega_noise * dt
        return xn, F @ P @ F.T + Q

    def _correct(self, x: np.ndarray, P: np.ndarray, z: np.ndarray, R: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, bool]:
        H = self._Hm
        nu = z - H @ x
        PHt = P @ H.T
        S = H @ PHt + R
        try:
            Sinv_nu = np.linalg.solve(S, nu)
        except np.linalg.LinAlgError:
            return x, P, False
        if float(nu @ Sinv_nu) > self.model.gate:
            return x, P, False
        K = np.linalg.solve(S, PHt.T).T
        xn = x + K @ nu
        IKH = np.eye(self.n) - K @ H
        Pn = IKH @ P @ IKH.T + K @ R @ K.T  # Joseph form: stays symmetric positive definite
        lo, hi = self.model.omega_bounds_rad_s
        xn[-1] = min(max(xn[-1], lo), hi)
        return xn, 0.5 * (Pn + Pn.T), True

    # --- public API --------------------------------------------------------------------------------------------
    def update(self, position_b: np.ndarray, stamp_s: float, sigma_m: float | np.ndarray) -> bool:
        """Ingest a fruit position (m, base frame) captured at ``stamp_s`` (s) with standard deviation ``sigma_m``
        (m; a scalar, a per-axis triple or a 3x3 covariance in m^2). Returns whether it was used (``False``: gated,
        or older than the history). A non-finite input raises :class:`InvalidMeasurementError`."""
        z = np.asarray(position_b, float).reshape(-1)
        if z.shape != (3,) or not np.all(np.isfinite(z)):
            raise InvalidMeasurementError(f"position_b = {z.tolist()} must be 3 finite numbers (m, base frame)")
        if not math.isfinite(stamp_s):
            raise InvalidMeasurementError(f"stamp_s = {stamp_s!r} must be finite (s)")
        s = np.asarray(sigma_m, float)
        if s.shape == (3, 3):
            R = 0.5 * (s + s.T)
        elif s.size in (1, 3):
            R = np.diag(np.broadcast_to(s.reshape(-1), (3,)) ** 2)
        else:
            raise InvalidMeasurementError(f"sigma_m has shape {s.shape}; expected a scalar, (3,) or (3, 3)")
        if not np.all(np.isfinite(R)) or np.any(np.linalg.eigvalsh(R) <= 0):
            raise InvalidMeasurementError("sigma_m must give a finite, positive definite covariance (m)")
        self._bank_update(z, stamp_s, R)
        if self.x is None:
            self.x, self.P = self._initial(z, R)
            self.t = stamp_s
            self.updates = 1
            self._history.append((stamp_s, z, R, self.x.copy(), self.P.copy()))
            return True
        replay: list[tuple[float, np.ndarray, np.ndarray]] = []
        if stamp_s < self.t:  # out of sequence: roll back to the newest update not after the stamp, then replay
            while self._history and self._history[-1][0] > stamp_s:
                st, zz, RR, _, _ = self._history.pop()
                replay.append((st, zz, RR))
            if not self._history:  # older than the history: drop it, keep the state as it was
                for st, zz, RR in reversed(replay):
                    self._apply(zz, st, RR)
                return False
            st0, _, _, x0, P0 = self._history[-1]
            self.x, self.P, self.t = x0.copy(), P0.copy(), st0
        used = self._apply(z, stamp_s, R)
        for st, zz, RR in reversed(replay):
            self._apply(zz, st, RR)
        return used

    def _bank_update(self, z: np.ndarray, stamp_s: float, R: np.ndarray) -> None:
        """Feed the frequency bank (in-sequence measurements only) and re-seed the EKF's frequency where the bank,
        with at least ``bank_min_span_s`` of data, disagrees with it by more than ``reseed_tolerance``."""
        m = self.model
        bank = self.bank
        if bank.updates == 0:
            self._bank_t0 = stamp_s
        bank.update(z, stamp_s, float(np.trace(R)) / 3.0)
        if self.x is None or self.P is None or stamp_s - self._bank_t0 < m.bank_min_span_s:
            return
        w = bank.estimate()
        if math.isfinite(w) and abs(self.x[-1] / w - 1.0) > m.reseed_tolerance:
            self.x[-1] = w
            self.P[-1, :] = 0.0
            self.P[:, -1] = 0.0
            self.P[-1, -1] = (0.05 * w) ** 2
            self.reseeds += 1

    def _apply(self, z: np.ndarray, stamp_s: float, R: np.ndarray) -> bool:
        assert self.x is not None and self.P is not None
        x, P = self._propagate(self.x, self.P, stamp_s - self.t)
        xn, Pn, ok = self._correct(x, P, z, R)
        if not ok:
            self.rejections += 1
            if self.rejections >= self.model.max_rejections:  # the model lost the fruit: restart on it
                self.reset()
                self.update(z, stamp_s, np.sqrt(np.diag(R)))
                return True
            # keep the predicted state (time moves on) so that later stamps stay in sequence
            self.x, self.P = x, P
            self.t = max(self.t, stamp_s)
            return False
        self.rejections = 0
        self.x, self.P = xn, Pn
        self.t = stamp_s
        self.updates += 1
        self._history.append((stamp_s, z, R, xn.copy(), Pn.copy()))
        h = self.model.history_s
        while len(self._history) > 1 and self._history[0][0] < stamp_s - h:
            self._history.popleft()
        return True

    def predict(self, t: float) -> SwayPrediction:
        """Position (m) and velocity (m/s) of the fruit at time ``t`` (s, base frame); the mean of the model
        propagated from the last update (NaN before the first measurement)."""
        if self.x is None or not math.isfinite(t):
            return SwayPrediction(np.full(3, np.nan), np.full(3, np.nan))
        x = self._propagate_mean(self.x, t - self.t)
        H = self._Hm
        vel = np.zeros(3)
        for j in range(self._H):
            i = 3 + 6 * j
            vel += x[i + 3:i + 6]
        return SwayPrediction(H @ x, vel)

    def position_sigma_m(self, t: float) -> float:
        """RMS standard deviation (m) of the predicted position at ``t`` (covariance propagated); inf before the
        first measurement."""
        if self.x is None or self.P is None or not math.isfinite(t):
            return math.inf
        _, P = self._propagate(self.x, self.P, max(t - self.t, 0.0))
        H = self._Hm
        return float(math.sqrt(max(np.trace(H @ P @ H.T) / 3.0, 0.0)))


__all__ = ["FrequencyBank", "SwayModel", "SwayPrediction", "SwayPredictor", "oscillator_transition"]
