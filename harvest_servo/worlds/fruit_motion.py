"""Fruit motion disturbances (worlds layer).

:class:`PendulumSway` is Mehta 2016 eqs. (53)-(54): the fruit velocity is
``d_v(t) = d/dt [r cos(th_p) sin(th_z), r sin(th_p) sin(th_z), -r cos(th_z)]`` with
``th_p = th_z = A cos(omega t)``. The seed prints ``10 cos(7t)``; we read the amplitude 10 as **degrees**
(``A = 10 deg``, ``omega = 7 rad/s``): the fruit then hangs on a stem of length ``r`` and its centroid sweeps
``d_c = 2 r sin(10 deg) = 0.347 r``, i.e. 34.7, 69.5, ..., 208 mm for r = 100 ... 600 mm, which matches the
seed's ``d_c = {35, ..., 210} mm``. (Read as radians the sweep would exceed 2 r.) Since (53) is a velocity, the
fruit position is ``m_b(t) = m_b + P(t) - P(0)``: at ``t = 0`` the fruit is at the printed position, at one
extreme of its swing. Vectorised: every parameter may be an array of shape ``(B,)`` (one draw per trial).

Memory: :meth:`PendulumSway.max_speed` and :meth:`PendulumSway.sweep` sample a period in chunks of at most
``CHUNK_ELEMENTS`` (samples x trials), so their memory per trial is O(1) beyond the output, whatever the number
of samples; the values are those of the unchunked sampling (the same expressions, exactly).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_range

CHUNK_ELEMENTS = 1 << 16  # samples x trials evaluated at once by max_speed / sweep


@dataclass(frozen=True)
class PendulumSway:
    """Seed (53)-(54) with stem length ``r`` (m), amplitude (rad), angular frequency (rad/s), phase (rad)."""

    r: np.ndarray | float
    amplitude: np.ndarray | float = np.deg2rad(10.0)
    omega: np.ndarray | float = 7.0
    phase: np.ndarray | float = 0.0

    def __post_init__(self) -> None:
        r = np.asarray(self.r, float)
        if r.size and (not np.all(np.isfinite(r)) or np.any(r < 0)):
            raise InvalidParameterError(f"r = {r.ravel().tolist()} must be finite and in [0, inf) m")
        require_range("amplitude", float(np.max(self.amplitude)), 0.0, np.pi / 2)
        require_range("omega", float(np.min(self.omega)), 0.0)
        # per-instance constants (not fields): the parameters as arrays, -r, and P(0)
        A = np.asarray(self.amplitude, float)
        om = np.asarray(self.omega, float)
        object.__setattr__(self, "_c", (r, A, om, -r, -A * om))
        object.__setattr__(self, "_P0", self._P(0.0))

    def _P_cols(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``P(t) = [r cos(th) sin(th), r sin(th) sin(th), -r cos(th)]``, ``th = A cos(omega t + phase)``."""
        r, A, om, neg_r, _ = self._c  # type: ignore[attr-defined]
        th = A * np.cos(om * t + self.phase)
        s = np.sin(th)
        c = np.cos(th)
        return r * c * s, r * s * s, neg_r * c

    def _P(self, t: np.ndarray | float) -> np.ndarray:
        return np.stack(self._P_cols(t), -1)

    def offset(self, t: np.ndarray | float) -> np.ndarray:
        """Displacement from the printed fruit position (m), ``P(t) - P(0)``; shape ``(..., 3)``."""
        return self._P(t) - self._P0  # type: ignore[attr-defined]

    def _velocity_cols(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r, A, om, _, neg_a_om = self._c  # type: ignore[attr-defined]
        arg = om * t + self.phase
        th = A * np.cos(arg)
        thd = neg_a_om * np.sin(arg)
        c, s = np.cos(th), np.sin(th)
        # d/dt [r c s, r s s, -r c] with th_p = th_z = th
        rthd = r * thd
        return rthd * (c * c - s * s), rthd * 2 * s * c, rthd * s

    def velocity(self, t: np.ndarray | float) -> np.ndarray:
        """(53): fruit velocity (m/s) in the base frame."""
        return np.stack(self._velocity_cols(t), -1)

    def _trial_shape(self) -> tuple[int, ...]:
        return np.broadcast_shapes(np.shape(self.r), np.shape(self.amplitude), np.shape(self.omega),
                                   np.shape(self.phase))

    def _period_samples(self, samples: int) -> np.ndarray:
        shape = self._trial_shape()
        frac = np.linspace(0.0, 1.0, samples).reshape((samples,) + (1,) * len(shape))
        return frac * (2 * np.pi / np.maximum(np.asarray(self.omega, float), 1e-12))

    def _chunked_max(self, samples: int, fn: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """``max`` over ``samples`` instants of a period of ``fn(t) -> (S, ...)``, ``CHUNK_ELEMENTS`` at a time (the
        instants are those of :meth:`_period_samples`, bit for bit)."""
        shape = self._trial_shape()
        n = int(np.prod(shape)) if shape else 1
        frac = np.linspace(0.0, 1.0, samples).reshape((samples,) + (1,) * len(shape))
        period = 2 * np.pi / np.maximum(np.asarray(self.omega, float), 1e-12)
        step = max(1, CHUNK_ELEMENTS // max(n, 1))
        out: np.ndarray | None = None
        for i in range(0, samples, step):
            m = np.max(fn(frac[i:i + step] * period), axis=0)
            out = m if out is None else np.maximum(out, m)
        assert out is not None
        return out

    def max_speed(self, samples: int = 4096) -> np.ndarray:
        """Largest fruit speed over a period (m/s), per trial (``samples`` instants, chunked)."""
        def speed(t: np.ndarray) -> np.ndarray:  # ||velocity(t)||, as np.linalg.norm(axis=-1) evaluates it
            a, b, c = self._velocity_cols(t)
            return np.sqrt((a * a + b * b) + c * c)

        return self._chunked_max(samples, speed)

    def sweep(self, samples: int = 2048) -> np.ndarray:
        """``d_c``: the largest distance between two fruit positions over a period (m), per trial."""
        # the path is symmetric about the equilibrium [0, 0, -r]: its diameter is twice the largest excursion
        r = np.asarray(self.r, float)

        def excursion(t: np.ndarray) -> np.ndarray:
            a, b, c = self._P_cols(t)
            c = c - (-r)
            return np.sqrt((a * a + b * b) + c * c)

        return 2.0 * self._chunked_max(samples, excursion)


@dataclass(frozen=True, eq=False)
class GustSway:
    """A fruit motion plus the swing a gust gives it (issue 10's gust; an addition to the seed's sway (53)-(54)).

    At ``time_s`` the fruit receives the velocity step ``impulse_m_s`` (m/s, base frame, shape (3,) or (B, 3)); it
    then swings as a damped pendulum of natural frequency ``omega`` (rad/s) and damping ratio ``zeta``:
    ``g(tau) = impulse exp(-zeta omega tau) sin(omega_d tau) / omega_d``, ``omega_d = omega sqrt(1 - zeta^2)``,
    ``tau = t - time_s`` (``g = 0`` before the gust), added to ``base``'s offset; the velocity adds ``dg/dtau``.
    The largest extra excursion is below ``|impulse| / omega``."""

    base: PendulumSway
    time_s: float
    impulse_m_s: np.ndarray
    omega: float = 5.0
    zeta: float = 0.1

    def __post_init__(self) -> None:
        require_range("time_s", self.time_s, 0.0, 1e6)
        require_range("omega", self.omega, 0.0, 1e3, lo_open=True)
        require_range("zeta", self.zeta, 0.0, 1.0, hi_open=True)
        J = np.asarray(self.impulse_m_s, float)
        if J.shape[-1:] != (3,) or not np.all(np.isfinite(J)):
            raise InvalidParameterError(f"impulse_m_s = {J.tolist()} must be finite with shape (3,) or (B, 3) m/s")
        object.__setattr__(self, "_J", J)
        object.__setattr__(self, "_wd", self.omega * np.sqrt(1.0 - self.zeta**2))

    def _tau(self, t: np.ndarray | float) -> np.ndarray:
        return np.maximum(np.asarray(t, float) - self.time_s, 0.0)[..., None]

    def gust_offset(self, t: np.ndarray | float) -> np.ndarray:
        """``g(t - time_s)`` (m), shape ``(..., 3)``."""
        tau = self._tau(t)
        wd = self._wd  # type: ignore[attr-defined]
        return self._J * (np.exp(-self.zeta * self.omega * tau) * np.sin(wd * tau) / wd)  # type: ignore[attr-defined]

    def gust_velocity(self, t: np.ndarray | float) -> np.ndarray:
        """``dg/dt`` (m/s), shape ``(..., 3)``; zero before the gust, ``impulse_m_s`` just after it."""
        tau = self._tau(t)
        after = (np.asarray(t, float) >= self.time_s)[..., None]
        wd = self._wd  # type: ignore[attr-defined]
        zw = self.zeta * self.omega
        g = np.exp(-zw * tau) * (np.cos(wd * tau) - zw / wd * np.sin(wd * tau))
        return np.where(after, self._J * g, 0.0)  # type: ignore[attr-defined]

    def offset(self, t: np.ndarray | float) -> np.ndarray:
        """Displacement from the printed fruit position (m): the sway's plus the gust's."""
        return self.base.offset(t) + self.gust_offset(t)

    def velocity(self, t: np.ndarray | float) -> np.ndarray:
        """Fruit velocity (m/s): the sway's (53) plus the gust's."""
        return self.base.velocity(t) + self.gust_velocity(t)

    def max_speed(self, samples: int = 4096) -> np.ndarray:
        """An upper bound of the fruit speed (m/s): the sway's largest plus ``|impulse|`` (the gust's largest)."""
        return self.base.max_speed(samples) + np.linalg.norm(self._J, axis=-1)  # type: ignore[attr-defined]

    def sweep(self, samples: int = 2048) -> np.ndarray:
        """An upper bound of ``d_c`` (m): the sway's plus twice the gust's largest excursion bound."""
        return self.base.sweep(samples) + 2.0 * np.linalg.norm(self._J, axis=-1) / self.omega  # type: ignore[attr-defined]


def sway_for_sweep(d_c: float, amplitude: float = np.deg2rad(10.0)) -> float:
    """Stem length ``r`` (m) giving a sweep ``d_c`` (m) at the given amplitude: ``r = d_c / (2 sin A)``."""
    return d_c / (2.0 * np.sin(amplitude))
