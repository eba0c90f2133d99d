"""Fruit motion disturbances (worlds layer).

:class:`PendulumSway` is Mehta 2016 eqs. (53)-(54): the fruit velocity is
``d_v(t) = d/dt [r cos(th_p) sin(th_z), r sin(th_p) sin(th_z), -r cos(th_z)]`` with
``th_p = th_z = A cos(omega t)``. The seed prints ``10 cos(7t)``; we read the amplitude 10 as **degrees**
(``A = 10 deg``, ``omega = 7 rad/s``): the fruit then hangs on a stem of length ``r`` and its centroid sweeps
``d_c = 2 r sin(10 deg) = 0.347 r``, i.e. 34.7, 69.5, ..., 208 mm for r = 100 ... 600 mm, which matches the
seed's ``d_c = {35, ..., 210} mm``. (Read as radians the sweep would exceed 2 r.) Since (53) is a velocity, the
fruit position is ``m_b(t) = m_b + P(t) - P(0)``: at ``t = 0`` the fruit is at the printed position, at one
extreme of its swing. Vectorised: every parameter may be an array of shape ``(B,)`` (one draw per trial).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_range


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

    def _P(self, t: np.ndarray | float) -> np.ndarray:
        r = np.asarray(self.r, float)
        th = np.asarray(self.amplitude, float) * np.cos(np.asarray(self.omega, float) * t + self.phase)
        s = np.sin(th)
        return np.stack([r * np.cos(th) * s, r * np.sin(th) * s, -r * np.cos(th)], -1)

    def offset(self, t: np.ndarray | float) -> np.ndarray:
        """Displacement from the printed fruit position (m), ``P(t) - P(0)``; shape ``(..., 3)``."""
        return self._P(t) - self._P(0.0)

    def velocity(self, t: np.ndarray | float) -> np.ndarray:
        """(53): fruit velocity (m/s) in the base frame."""
        r = np.asarray(self.r, float)
        A = np.asarray(self.amplitude, float)
        om = np.asarray(self.omega, float)
        arg = om * t + self.phase
        th = A * np.cos(arg)
        thd = -A * om * np.sin(arg)
        c, s = np.cos(th), np.sin(th)
        # d/dt [r c s, r s s, -r c] with th_p = th_z = th
        return np.stack([r * thd * (c * c - s * s), r * thd * 2 * s * c, r * thd * s], -1)

    def _period_samples(self, samples: int) -> np.ndarray:
        shape = np.broadcast_shapes(np.shape(self.r), np.shape(self.amplitude), np.shape(self.omega),
                                    np.shape(self.phase))
        frac = np.linspace(0.0, 1.0, samples).reshape((samples,) + (1,) * len(shape))
        return frac * (2 * np.pi / np.maximum(np.asarray(self.omega, float), 1e-12))

    def max_speed(self, samples: int = 4096) -> np.ndarray:
        """Largest fruit speed over a period (m/s), per trial."""
        v = self.velocity(self._period_samples(samples))
        return np.max(np.linalg.norm(v, axis=-1), axis=0)

    def sweep(self, samples: int = 2048) -> np.ndarray:
        """``d_c``: the largest distance between two fruit positions over a period (m), per trial."""
        P = self._P(self._period_samples(samples))  # (S, [B,] 3)
        # the path is symmetric about the equilibrium: its diameter is twice the largest excursion
        eq = np.stack([np.zeros_like(np.asarray(self.r, float))] * 2 + [-np.asarray(self.r, float)], -1)
        return 2.0 * np.max(np.linalg.norm(P - eq, axis=-1), axis=0)


def sway_for_sweep(d_c: float, amplitude: float = np.deg2rad(10.0)) -> float:
    """Stem length ``r`` (m) giving a sweep ``d_c`` (m) at the given amplitude: ``r = d_c / (2 sin A)``."""
    return d_c / (2.0 * np.sin(amplitude))
