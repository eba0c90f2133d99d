"""Cumulative error compensation of Wang, Chu, Huang, Lian, eqs. (9)-(10).

(9):  ``d(tau) = sum_{k=1..n} s J ^F R_E e^E(k)`` is the total correction the IBVS applied to the ETH desired
pixel during event tau (px, ETH image; the controller's ``dislocation_px``).
(10): the next event starts from ``m_hat^F(tau+1) = m^F(tau+1) + sum_{tau' <= tau} d(tau')``.
(The seed writes ``m_hat^E``/``m^E`` in (10), but the compensation is added to the ETH measurement ``m^F``, as
its text says; we follow the text.)

Sign convention: the compensation has the sign of the corrections, i.e. it is added to the raw ETH pixel.
Only events whose IBVS converged on the intended target are recorded (an event that locked onto a wrong fruit
or stalled would teach a wrong offset); ``reset()`` forgets everything (a new session or a recalibration).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from harvest_servo.errors import InvalidParameterError


@dataclass
class CumulativeErrorCompensation:
    """State: the per-event dislocations d(tau) (px) and their running sum."""

    enabled: bool = True
    history: list[np.ndarray] = field(default_factory=list)

    @property
    def total_px(self) -> np.ndarray:
        """``sum_tau d(tau)`` (px); zeros when disabled or empty."""
        if not self.enabled or not self.history:
            return np.zeros(2)
        return np.sum(self.history, axis=0)

    def apply(self, m_F_px: np.ndarray) -> np.ndarray:
        """(10): compensated ETH pixel."""
        return np.asarray(m_F_px, float) + self.total_px

    def record_event(self, d_px: np.ndarray) -> None:
        """Add d(tau) of a finished, converged event (9)."""
        d = np.asarray(d_px, float)
        if d.shape != (2,) or not np.all(np.isfinite(d)):
            raise InvalidParameterError("d_px must be a finite pixel pair (px)")
        if self.enabled:
            self.history.append(d.copy())

    def reset(self) -> None:
        self.history.clear()
