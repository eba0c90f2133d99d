"""The node's watchdog (issue 11, safety on the wire): a camera stream that stops, a command that would be older
than its timeout, and a clock that jumps give a smooth halt and a status, never a stale command.

Rules, checked at every step (an image or a timer tick) with ``now`` the node clock (s):

1. **Time jump**: ``now`` earlier than the previous step (by more than ``backward_tolerance_s``), or later by
   more than ``max_step_s``: :attr:`~harvest_servo.node.records.NodeStatus.TIME_JUMP`; the stages are reset and
   the last command is halted smoothly.
2. **Stale**: the newest hand-camera image's stamp is older than ``timeout_s`` (the stream stopped, or an image
   arrived late): the controller is not run; the last published twist is decelerated to zero by ``v_decel dt``
   (m/s) and ``w_decel dt`` (rad/s) per step along its own direction (the safety stage's
   :func:`~harvest_servo.safety.stage.decelerate`, the same smooth halt as its staleness rule), status
   :attr:`~harvest_servo.stages.records.Status.STALE`, node status ``HALTING``; once zero, one zero command is
   published and then nothing (``HALTED``) until a fresh image arrives.

Sign convention: the twist is the camera twist in the camera frame (as the laws (12), (20), (23) of Mehta 2016);
the halt changes its norm only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest_servo.errors import require_range
from harvest_servo.safety.stage import decelerate


@dataclass(frozen=True)
class WatchdogLimits:
    """``timeout_s`` image age beyond which no command is computed (s); ``v_decel`` (m/s^2) and ``w_decel``
    (rad/s^2) of the smooth halt; ``max_step_s`` the largest forward clock step that is not a jump (s; default
    ``None``: ``timeout_s``); ``backward_tolerance_s`` the clock may go back this much without being a jump."""

    timeout_s: float = 0.5
    v_decel: float = 2.0
    w_decel: float = 4.0
    max_step_s: float | None = None
    backward_tolerance_s: float = 1e-3

    def __post_init__(self) -> None:
        require_range("timeout_s", self.timeout_s, 0.0, 3600.0, lo_open=True)
        require_range("v_decel", self.v_decel, 0.0, 1e4, lo_open=True)
        require_range("w_decel", self.w_decel, 0.0, 1e4, lo_open=True)
        if self.max_step_s is not None:
            require_range("max_step_s", self.max_step_s, 0.0, 3600.0, lo_open=True)
        require_range("backward_tolerance_s", self.backward_tolerance_s, 0.0, 60.0)

    @property
    def jump_s(self) -> float:
        return self.timeout_s if self.max_step_s is None else self.max_step_s


class Watchdog:
    """State of the clock and of the smooth halt (one robot)."""

    def __init__(self, limits: WatchdogLimits) -> None:
        self.limits = limits
        self.reset()

    def reset(self) -> None:
        self.last_now: float | None = None

    def time_jump(self, now: float) -> bool:
        """Rule 1 (and remembers ``now``)."""
        last, self.last_now = self.last_now, now
        if last is None:
            return False
        return now < last - self.limits.backward_tolerance_s or now - last > self.limits.jump_s

    def stale(self, image_stamp_s: float, now: float) -> bool:
        """Rule 2: no image yet counts as stale (nothing to command from)."""
        return not np.isfinite(image_stamp_s) or now - image_stamp_s > self.limits.timeout_s

    def halt(self, v: np.ndarray, w: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """One step of the smooth halt from ``(v, w)`` over ``dt`` s."""
        dt = float(np.clip(dt, 0.0, self.limits.timeout_s))
        return (decelerate(np.asarray(v, float)[None], self.limits.v_decel * dt)[0],
                decelerate(np.asarray(w, float)[None], self.limits.w_decel * dt)[0])


__all__ = ["Watchdog", "WatchdogLimits"]
