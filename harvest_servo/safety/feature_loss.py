"""Feature loss: hold, then back off and search, then abort -- a small state machine over the estimate's validity.

The seeds' laws need the hand-camera feature (Mehta 2016 (17)-(23) use the fruit's image point; Wang's (1)-(8) the
tomato's): without it the controller outputs a zero (hold) command, ``TARGET_LOST``, and would wait forever. This
monitor, per trial, once the feature has been seen (``estimate.image_valid`` true, a finite ``image_px``), does:

* **TRACKING** while the feature is present (and before it was ever seen: the approach may start without it);
  the controller's command passes.
* **HOLD** for the first ``hold_s`` after the loss: zero twist, status ``FEATURE_HOLD`` (a short occlusion by a
  leaf or a swinging fruit usually ends by itself).
* **SEARCH** after ``hold_s``: back off along the camera's ``-z`` (the optical axis, away from the fruit: a wider
  view) at ``backoff_speed_m_s`` until ``backoff_distance_m`` has been commanded, then a zero twist while waiting;
  status ``FEATURE_SEARCH``.
* **ABORT** once the loss has lasted ``abort_s`` or ``abort_frames`` hand-camera frames without the feature (a frame
  is a new finite ``stamp_s``): zero twist, status ``ABORTED``, latched until :meth:`FeatureLossMonitor.reset` (the
  mission decides what comes next).

The feature coming back (in HOLD or SEARCH) returns the trial to TRACKING at once. A trial whose controller says
``HALTED`` (the approach ended, e.g. the IR switch fired) is left alone. Twists are camera-frame ``(v, w)`` in m/s
and rad/s; the back-off is ``v = (0, 0, -backoff_speed_m_s)``, ``w = 0``. Times in s, from the stage's ``t``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_range
from harvest_servo.stages.records import ByName, Status


class FeatureState(ByName, IntEnum):
    """Where a trial's feature-loss state machine is."""

    TRACKING = 0
    HOLD = 1
    SEARCH = 2
    ABORT = 3


#: The safety stage's status for each state (TRACKING leaves the controller's status).
STATE_STATUS = {FeatureState.HOLD: Status.FEATURE_HOLD, FeatureState.SEARCH: Status.FEATURE_SEARCH,
                FeatureState.ABORT: Status.ABORTED}


@dataclass(frozen=True)
class FeatureLossLimits:
    """``hold_s`` (s) of holding, then searching until ``abort_s`` (s, > ``hold_s``) or ``abort_frames`` lost
    frames (``None``: no frame limit); the back-off speed (m/s) and distance (m) along the camera's ``-z``."""

    hold_s: float = 0.5
    abort_s: float = 5.0
    abort_frames: int | None = None
    backoff_speed_m_s: float = 0.05
    backoff_distance_m: float = 0.15

    def __post_init__(self) -> None:
        require_range("hold_s", self.hold_s, 0.0, 3600.0)
        require_range("abort_s", self.abort_s, 0.0, 86400.0, lo_open=True)
        if not self.abort_s > self.hold_s:
            raise InvalidParameterError(f"abort_s = {self.abort_s!r} must be > hold_s = {self.hold_s!r}")
        if self.abort_frames is not None and not (isinstance(self.abort_frames, int) and self.abort_frames >= 1):
            raise InvalidParameterError(f"abort_frames = {self.abort_frames!r} must be None or an integer >= 1")
        require_range("backoff_speed_m_s", self.backoff_speed_m_s, 0.0, 1.0)
        require_range("backoff_distance_m", self.backoff_distance_m, 0.0, 2.0)


def feature_present(estimate: object, batch: int) -> np.ndarray | None:
    """Per trial: the estimate's hand-camera feature is valid and finite; ``None`` when the estimate says nothing
    about it (no ``image_valid``)."""
    valid = getattr(estimate, "image_valid", None)
    if valid is None:
        return None
    ok = np.broadcast_to(np.asarray(valid, bool).reshape(-1), (batch,))
    px = getattr(estimate, "image_px", None)
    if px is not None:
        p = np.asarray(px, float)
        if p.size:
            fin = np.all(np.isfinite(p.reshape(-1, p.shape[-1] if p.ndim else 1)), axis=-1)
            ok = ok & np.broadcast_to(fin, (batch,))
    return ok


class FeatureLossMonitor:
    """The state machine for a batch of trials (module docstring). :meth:`update` advances it one tick and returns
    the states; :meth:`twist` the override twist of the trials not TRACKING."""

    def __init__(self, limits: FeatureLossLimits | None = None) -> None:
        self.limits = limits or FeatureLossLimits()
        self._B = 0
        self.reset()

    def reset(self) -> None:
        self._B = 0
        self.state = np.zeros(0, int)
        self._seen = np.zeros(0, bool)
        self._lost_since = np.zeros(0)
        self._frames = np.zeros(0, int)
        self._stamp = np.zeros(0)
        self._backed = np.zeros(0)

    def _resize(self, B: int) -> None:
        if self._B == B:
            return
        self._B = B
        self.state = np.zeros(B, int)
        self._seen = np.zeros(B, bool)
        self._lost_since = np.full(B, np.nan)
        self._frames = np.zeros(B, int)
        self._stamp = np.full(B, np.nan)
        self._backed = np.zeros(B)

    def update(self, present: np.ndarray, stamp: np.ndarray | float | None, t: float,
               halted: np.ndarray | None = None) -> np.ndarray:
        """One tick: ``present`` (B,) bool, the estimate's ``stamp_s`` (frame capture times, NaN before any),
        ``halted`` (B,) trials whose controller halted. Returns the states (B,) (:class:`FeatureState` values)."""
        lim = self.limits
        present = np.asarray(present, bool).reshape(-1)
        B = present.shape[0]
        self._resize(B)
        st = np.full(B, np.nan) if stamp is None else np.broadcast_to(np.asarray(stamp, float).reshape(-1), (B,))
        with np.errstate(invalid="ignore"):
            new_frame = np.isfinite(st) & ~(st == self._stamp)
        self._stamp = np.array(st, copy=True)
        aborted = self.state == FeatureState.ABORT
        self._seen |= present
        idle = present | ~self._seen
        if halted is not None:
            idle |= np.broadcast_to(np.asarray(halted, bool).reshape(-1), (B,))
        reset = idle & ~aborted
        self._lost_since[reset] = np.nan
        self._frames[reset] = 0
        self._backed[reset] = 0.0
        lost = ~idle & ~aborted
        start = lost & np.isnan(self._lost_since)
        self._lost_since[start] = t
        self._frames[lost & new_frame] += 1
        elapsed = t - self._lost_since
        with np.errstate(invalid="ignore"):
            abort = lost & (elapsed >= lim.abort_s)
            if lim.abort_frames is not None:
                abort |= lost & (self._frames >= lim.abort_frames)
            search = lost & ~abort & (elapsed >= lim.hold_s)
        state = np.where(aborted | abort, FeatureState.ABORT,
                         np.where(search, FeatureState.SEARCH,
                                  np.where(lost, FeatureState.HOLD, FeatureState.TRACKING))).astype(int)
        self.state = state
        return state

    def twist(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The override ``(v, w)`` (B, 3) for the current states (zero except the SEARCH back-off), advancing the
        back-off distance by ``backoff_speed dt``."""
        B = self._B
        v, w = np.zeros((B, 3)), np.zeros((B, 3))
        lim = self.limits
        back = (self.state == FeatureState.SEARCH) & (self._backed < lim.backoff_distance_m)
        if lim.backoff_speed_m_s > 0 and back.any():
            step = np.minimum(lim.backoff_speed_m_s, (lim.backoff_distance_m - self._backed) / dt)
            v[:, 2] = np.where(back, -step, 0.0)
            self._backed = np.where(back, self._backed + step * dt, self._backed)
        return v, w
