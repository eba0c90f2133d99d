"""One harvesting event of Wang, Chu, Huang, Lian (Fig. 3 flowchart, Table I stages A-C) as a typed result.

The event runs on the stages of ``scenarios.tomato`` (one ``Runner`` per event; the state machine is
``control.tomato_event``). :func:`run_event` is a thin wrapper: it runs one event of a placement and joins the
controller's conclusion (status, cause, :class:`OtherReason`, iterations, errors, commands, d(tau)) with the
world's ground truth (true gripper positions after every move of stages A and B, leaves touched in stage A) and the
time of (11): ``time_eq11_s = t_0 + n T_k`` with the seed's averages, ``time_sim_s`` / ``t0_sim_s`` the world's
simulated time (ETH detection + zeroth move, settle per EIH observation, sway wait after a collision, move time
from the joint travel).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from harvest_servo.analysis.harvest_time import PAPER_T0_S, PAPER_TK_S, harvest_time_s
from harvest_servo.control.tomato_event import EventEnd, EventStatus, FailureCause, OtherReason, other_reason_key
from harvest_servo.scenarios.tomato import TomatoEventRun, TomatoPlacement
from harvest_servo.worlds.tomato_log import HarvestStage, moves
from harvest_servo.worlds.tomato_scene import PlantScene


@dataclass
class EventResult:
    """Outcome and trace of one event. ``iterations`` is the seed's n (EIH measurements up to and including
    the one inside (8)); ``positions_B`` are the true gripper positions (m) after each move, k = 0..n-1 and the
    stage-B move; ``commands_B`` the stage-A commands (m); ``other_reason`` (with ``swapped_for`` for a swap) says
    why an ``OTHER`` failure failed; ``reason`` is the same as a sentence."""

    status: EventStatus
    cause: FailureCause
    reason: str
    iterations: int
    converged: bool
    errors_px: list[np.ndarray] = field(default_factory=list)
    positions_B: list[np.ndarray] = field(default_factory=list)  # noqa: N815 (base frame)
    commands_B: list[np.ndarray] = field(default_factory=list)  # noqa: N815 (base frame)
    time_eq11_s: float = 0.0
    time_sim_s: float = 0.0
    t0_sim_s: float = 0.0
    leaves_hit: int = 0
    target_id: int = -1
    dislocation_px: np.ndarray = field(default_factory=lambda: np.zeros(2))
    swallowed_moves: int = 0
    end: EventEnd = EventEnd.NO_TARGET
    other_reason: OtherReason | None = None
    swapped_for: int | None = None

    @property
    def success(self) -> bool:
        return self.status is EventStatus.HARVESTED

    @property
    def other_key(self) -> str | None:
        """The campaign's ``other_reasons`` key (:func:`~harvest_servo.control.tomato_event.other_reason_key`)."""
        return other_reason_key(self.other_reason, self.swapped_for, self.iterations)


def event_result(run: TomatoEventRun) -> EventResult:
    """Join the controller's conclusion with the world's truth and the time of (11)."""
    o = run.outcome
    if o.status is EventStatus.NO_TARGET:
        return EventResult(o.status, o.cause, o.reason, 0, False, end=o.end)
    stage_a = moves(run.log, HarvestStage.A)
    positions = [m.position_m for m in stage_a + moves(run.log, HarvestStage.B)]
    return EventResult(
        o.status, o.cause, o.reason, o.iterations, o.converged, list(o.errors_px), positions, list(o.commands_B),
        time_eq11_s=harvest_time_s(o.iterations, PAPER_T0_S, PAPER_TK_S), time_sim_s=run.time.total_s,
        t0_sim_s=run.time.t0_s, leaves_hit=sum(m.leaves_hit for m in stage_a),
        target_id=o.target.truth_id if o.target is not None else -1, dislocation_px=o.dislocation_px,
        swallowed_moves=o.swallowed_moves, end=o.end, other_reason=o.other_reason, swapped_for=o.swapped_for)


def run_event(placement: TomatoPlacement, scene: PlantScene, rng: np.random.Generator) -> EventResult:
    """Run stages A-C once on ``scene`` (mutated: leaves move) with the placement's arm and compensation memory."""
    return event_result(placement.run(scene, rng))


__all__ = ["EventResult", "EventStatus", "FailureCause", "OtherReason", "event_result", "run_event"]
