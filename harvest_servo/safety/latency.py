"""Camera latency, measured: image capture stamp -> command time, per hand-camera frame.

The seeds assume it away (Mehta 2016 runs the camera at the control rate; Wang's SCARA waits for each image), but a
real loop acts on images that are ``latency + processing`` old. The safety stage samples, on every tick whose
estimate carries a *new* finite capture stamp ``stamp_s`` (s) (the first command computed from that image), the
age ``t - stamp_s`` (s, ``t`` the command time); :meth:`LatencyMonitor.summary` gives the count, median, 95th
percentile and maximum (s; NaN with no sample). Stamps from the future (``t < stamp_s``) are recorded as they are
(negative), so a clock error shows instead of being hidden.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LatencySummary:
    """Capture-to-command latency (s) over ``n`` frames."""

    n: int
    median_s: float
    p95_s: float
    max_s: float


class LatencyMonitor:
    """Per-trial new-frame detection and the latency samples (s)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._last: np.ndarray | float | None = None
        self._samples: list[np.ndarray] = []

    def update(self, stamp: object, t: float) -> None:
        """One tick: the estimate's ``stamp_s`` (scalar or (B,)) at command time ``t`` (s)."""
        if stamp is None:
            return
        if np.ndim(stamp) == 0:
            st = float(stamp)  # type: ignore[arg-type]
            if np.isfinite(st) and st != self._last:
                self._samples.append(np.array([t - st]))
            self._last = st
            return
        s = np.asarray(stamp, float).reshape(-1)
        last = self._last if isinstance(self._last, np.ndarray) and self._last.shape == s.shape else None
        with np.errstate(invalid="ignore"):
            new = np.isfinite(s) if last is None else np.isfinite(s) & ~(s == last)
        if new.any():
            self._samples.append(t - s[new])
        self._last = s.copy()

    @property
    def samples_s(self) -> np.ndarray:
        return np.concatenate(self._samples) if self._samples else np.zeros(0)

    def summary(self) -> LatencySummary:
        x = self.samples_s
        if x.size == 0:
            return LatencySummary(0, float("nan"), float("nan"), float("nan"))
        return LatencySummary(int(x.size), float(np.median(x)), float(np.percentile(x, 95)), float(np.max(x)))
