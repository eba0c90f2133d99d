"""Time cost of one harvesting event: Wang, Chu, Huang, Lian, eq. (11), and a simulated-time variant.

(11):  ``t = t_0 + sum_{k=1..n} t_k = t_0 + n T_k``, with ``t_0`` the zeroth iteration (ETH detection and the
move to the standoff pose (3)) and ``t_k`` one IBVS iteration (EIH detection, (4)-(7), the move). The seed's
greenhouse averages are ``t_0 = 6.26 s`` and ``T_k = 4.82 s`` (Sect. V-D); with n = 3.10 they give 21.20 s.

The simulated variant builds ``t_0`` and ``t_k`` from joint travel and speeds (a move lasts as long as its
slowest joint) plus the time to get a stable detection, lengthened when the fruit swings after a collision
(an exponentially decaying swing must fall below the detector's stability tolerance). All times in s.
Pure functions and a frozen parameter record; no state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from harvest_servo.errors import require_positive, require_range

PAPER_T0_S = 6.26
PAPER_TK_S = 4.82


def harvest_time_s(n_iterations: float, t0_s: float = PAPER_T0_S, tk_s: float = PAPER_TK_S) -> float:
    """(11) with the average iteration time: ``t = t_0 + n T_k`` (s)."""
    n = require_range("n_iterations", n_iterations, 0.0)
    return require_range("t0_s", t0_s, 0.0) + n * require_range("tk_s", tk_s, 0.0)


def harvest_time_from_iterations_s(t0_s: float, tk_s: Sequence[float]) -> float:
    """(11) with the individual iteration times: ``t = t_0 + sum t_k`` (s)."""
    t = require_range("t0_s", t0_s, 0.0)
    for i, tk in enumerate(tk_s):
        t += require_range(f"tk_s[{i}]", tk, 0.0)
    return t


def iterations_from_time(t_s: float, t0_s: float = PAPER_T0_S, tk_s: float = PAPER_TK_S) -> float:
    """Inverse of (11): ``n = (t - t_0) / T_k``."""
    return (require_range("t_s", t_s, 0.0) - t0_s) / require_positive("tk_s", tk_s)


@dataclass(frozen=True)
class SimulatedTimeModel:
    """Parameters of the simulated-time variant of (11).

    joint_speed: revolute servo speed (rad/s) as commanded by the MCU's incremental moves (smooth, slow);
    lift_speed_m_s: stepper lift speed; eth_detection_s: ETH detection + depth read-out before the first move;
    eih_settle_s: time for a stable EIH detection (several consecutive YOLO frames agreeing) after a move;
    sway_amplitude_m / sway_decay_s / sway_tolerance_m: swing after a collision, ``A(t) = A0 exp(-t/tau)``,
    waited out until ``A < tolerance``.
    """

    joint_speed_rad_s: float = math.radians(15.0)
    lift_speed_m_s: float = 0.06
    eth_detection_s: float = 2.0
    eih_settle_s: float = 4.3
    sway_amplitude_m: float = 0.02
    sway_decay_s: float = 1.5
    sway_tolerance_m: float = 0.003

    def __post_init__(self) -> None:
        require_positive("joint_speed_rad_s", self.joint_speed_rad_s)
        require_positive("lift_speed_m_s", self.lift_speed_m_s)
        require_range("eth_detection_s", self.eth_detection_s, 0.0)
        require_range("eih_settle_s", self.eih_settle_s, 0.0)
        require_range("sway_amplitude_m", self.sway_amplitude_m, 0.0)
        require_positive("sway_decay_s", self.sway_decay_s)
        require_positive("sway_tolerance_m", self.sway_tolerance_m)

    def move_time_s(self, dq: np.ndarray) -> float:
        """Duration of a joint move ``dq = [d_lift (m), dq1, dq2, dq3 (rad)]``: the slowest joint."""
        dq = np.abs(np.asarray(dq, float))
        return float(max(dq[0] / self.lift_speed_m_s, float(np.max(dq[1:])) / self.joint_speed_rad_s))

    def sway_wait_s(self, collided: bool) -> float:
        """Extra wait for the swing to decay below tolerance after a collision (0 without one)."""
        if not collided or self.sway_amplitude_m <= self.sway_tolerance_m:
            return 0.0
        return self.sway_decay_s * math.log(self.sway_amplitude_m / self.sway_tolerance_m)

    def zeroth_iteration_s(self, dq: np.ndarray) -> float:
        """``t_0``: ETH detection and the move to the standoff pose (3)."""
        return self.eth_detection_s + self.move_time_s(dq)

    def iteration_s(self, dq: np.ndarray, collided: bool = False) -> float:
        """``t_k``: EIH settle (plus swing) and the correction move."""
        return self.eih_settle_s + self.sway_wait_s(collided) + self.move_time_s(dq)
