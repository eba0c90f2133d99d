"""The harvest mission as a state machine over a robot's skills: survey -> map -> order -> per fruit (align,
approach, grip, detach, retrieve, drop) -> next, with retries and every failure recorded with its cause.

The mission does not move anything itself: a :class:`Skills` object (one per world and robot: the MuJoCo grove with
the arm and the citrus controller, the greenhouse with the SCARA and the dual-camera IBVS, or a real robot) carries
out each step and reports a :class:`SkillResult` (success, the failure cause, the time it took, the fruit it saw on
the way). Sequence per fruit, in the planned order::

    ALIGN -> APPROACH -> GRIP -> DETACH -> RETRIEVE -> DROP -> (next fruit)

A failed step ends the attempt; the fruit is retried (from ALIGN, after the robot backs off with
:meth:`Skills.recover`) until ``max_attempts``, then marked FAILED with the last cause. Unripe fruit are left on the
plant. What a skill sees on the way (``SkillResult.observations``) is merged into the map, and new ripe fruit join
the end of the order. Times in s.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol

import numpy as np

from harvest_servo.errors import require_range
from harvest_servo.mission.fruit_map import FruitMap, FruitStatus, MappedFruit, Observation
from harvest_servo.mission.harvest_order import TravelTime, plan_harvest_order


class MissionStep(Enum):
    """The steps of one fruit's harvest, the survey, and the back-off after a failed step (:meth:`Skills.recover`;
    not one of :data:`HARVEST_STEPS`)."""

    SURVEY = "survey"
    ALIGN = "align"
    APPROACH = "approach"
    GRIP = "grip"
    DETACH = "detach"
    RETRIEVE = "retrieve"
    DROP = "drop"
    RECOVER = "recover"


class MissionFailure(Enum):
    """Why an attempt failed. The Wang causes are among them (A pedicel occlusion, B leaf pushed over the fruit,
    C leaf gripped, D hardware); the others are the citrus and general ones."""

    NOT_DETECTED = "not_detected"  # the hand camera never saw the mapped fruit
    TARGET_LOST = "target_lost"  # lost during the approach
    UNREACHABLE = "unreachable"
    COLLISION = "collision"  # with a branch or the trunk
    GRIP_MISSED = "grip_missed"
    DETACH_FAILED = "detach_failed"  # the stem held (pull below the detachment force) or the fruit slipped
    DROPPED = "dropped"  # lost on the way to the drop point
    TIMEOUT = "timeout"
    PEDICEL_OCCLUSION = "pedicel_occlusion"  # Wang A
    LEAF_OVER_FRUIT = "leaf_over_fruit"  # Wang B
    LEAF_GRIPPED = "leaf_gripped"  # Wang C
    HARDWARE = "hardware"  # Wang D
    OTHER = "other"


@dataclass(frozen=True)
class SkillResult:
    """One step's outcome: ``ok``, ``cause`` when not, ``duration_s``, the fruit seen on the way, damage events
    (overshoot into the fruit, branch collisions) counted by the skill."""

    ok: bool
    duration_s: float = 0.0
    cause: MissionFailure | None = None
    observations: tuple[Observation, ...] = ()
    damage: int = 0


class Skills(Protocol):
    """What a robot can do for the mission (one implementation per world)."""

    def survey(self) -> SkillResult: ...

    def step(self, step: MissionStep, fruit: MappedFruit) -> SkillResult: ...

    def recover(self, fruit: MappedFruit) -> SkillResult: ...


@dataclass(frozen=True)
class Attempt:
    """One try at one fruit: the steps done, how it ended, its time; ``start_s`` its start on the mission's clock
    and ``step_s`` each step's duration (same order as ``steps``; their sum is ``duration_s``)."""

    fruit_id: int
    attempt: int
    steps: tuple[MissionStep, ...]
    ok: bool
    cause: MissionFailure | None
    duration_s: float
    start_s: float = 0.0
    step_s: tuple[float, ...] = ()


@dataclass(frozen=True)
class MissionReport:
    """The mission's metrics (JSON via :meth:`to_json`): fruit present (ground truth, if the caller knows it),
    detected (mapped ripe + unripe), attempted, harvested, success rate (harvested / attempted), cycle time per
    harvested fruit (mean, p95; from the start of its first attempt to the drop), failures by cause, damage events,
    the total time, and every attempt."""

    present: int | None
    detected: int
    detected_ripe: int
    attempted: int
    harvested: int
    cycle_s: tuple[float, ...]
    failures: dict[str, int]
    damage: int
    total_s: float
    attempts: tuple[Attempt, ...]

    @property
    def success_rate(self) -> float | None:
        return self.harvested / self.attempted if self.attempted else None

    def to_json(self) -> dict[str, object]:
        c = np.array(self.cycle_s)
        return {"present": self.present, "detected": self.detected, "detected_ripe": self.detected_ripe,
                "attempted": self.attempted, "harvested": self.harvested, "success_rate": self.success_rate,
                "cycle_s_mean": float(c.mean()) if c.size else None,
                "cycle_s_p95": float(np.percentile(c, 95)) if c.size else None,
                "failures": dict(self.failures), "damage_events": self.damage, "total_s": self.total_s,
                "attempts": [{"fruit_id": a.fruit_id, "attempt": a.attempt, "steps": [s.value for s in a.steps],
                              "ok": a.ok, "cause": None if a.cause is None else a.cause.value,
                              "duration_s": a.duration_s, "start_s": a.start_s, "step_s": list(a.step_s)}
                             for a in self.attempts]}


HARVEST_STEPS = (MissionStep.ALIGN, MissionStep.APPROACH, MissionStep.GRIP, MissionStep.DETACH, MissionStep.RETRIEVE,
                 MissionStep.DROP)


@dataclass
class Mission:
    """Run :meth:`run` once. ``start_m`` the tool's position for the order's first leg; ``travel`` the travel time
    between fruit for the order (default straight line at 0.25 m/s); ``max_attempts`` per fruit; ``max_fruit`` a
    cap on attempts in all (a safety net against a map that keeps growing)."""

    skills: Skills
    start_m: Sequence[float] = (0.0, 0.0, 0.0)
    travel: TravelTime | None = None
    max_attempts: int = 2
    max_fruit: int = 100
    map: FruitMap = field(default_factory=FruitMap)
    log: list[tuple[float, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        require_range("max_attempts", self.max_attempts, 1, 100)
        require_range("max_fruit", self.max_fruit, 1, 10_000)

    def run(self, present: int | None = None) -> MissionReport:
        t = 0.0
        damage = 0
        s = self.skills.survey()
        t += s.duration_s
        damage += s.damage
        self.map.add_view(s.observations)
        self.log.append((t, f"survey: {len(self.map.fruit)} fruit mapped"))
        order = self._order()
        attempts: list[Attempt] = []
        causes: Counter[str] = Counter()
        cycle: list[float] = []
        first_start: dict[int, float] = {}
        done = 0
        while order and done < self.max_fruit:
            f = self.map.get(order.pop(0))
            if f.status is not FruitStatus.MAPPED:
                continue
            done += 1
            first_start.setdefault(f.id, t)
            f.status = FruitStatus.ATTEMPTED
            while True:
                f.attempts += 1
                steps: list[MissionStep] = []
                step_s: list[float] = []
                t_att = t
                ok, cause = True, None
                for step in HARVEST_STEPS:
                    r = self.skills.step(step, f)
                    steps.append(step)
                    step_s.append(r.duration_s)
                    t += r.duration_s
                    damage += r.damage
                    new = self.map.add_view(r.observations)
                    order += [i for i in dict.fromkeys(new) if i >= 0 and i not in order and i != f.id
                              and self.map.get(i).status is FruitStatus.MAPPED]
                    if not r.ok:
                        ok, cause = False, r.cause or MissionFailure.OTHER
                        break
                attempts.append(Attempt(f.id, f.attempts, tuple(steps), ok, cause, t - t_att, t_att, tuple(step_s)))
                if ok:
                    f.status = FruitStatus.HARVESTED
                    cycle.append(t - first_start[f.id])
                    self.log.append((t, f"fruit {f.id}: harvested"))
                    break
                assert cause is not None
                self.log.append((t, f"fruit {f.id}: {steps[-1].value} failed ({cause.value})"))
                rec = self.skills.recover(f)
                t += rec.duration_s
                damage += rec.damage
                if f.attempts >= self.max_attempts:
                    f.status = FruitStatus.FAILED
                    causes[cause.value] += 1
                    break
        ripe = [f for f in self.map.fruit if f.ripe]
        attempted = sum(1 for f in self.map.fruit if f.attempts > 0)
        harvested = sum(1 for f in self.map.fruit if f.status is FruitStatus.HARVESTED)
        return MissionReport(present, len(self.map.fruit), len(ripe), attempted, harvested, tuple(cycle),
                             dict(causes), damage, t, tuple(attempts))

    def _order(self) -> list[int]:
        todo = self.map.to_pick()
        if not todo:
            return []
        o = plan_harvest_order(self.start_m, np.array([f.mean for f in todo]), self.travel)
        return [todo[i].id for i in o.order]


__all__ = ["HARVEST_STEPS", "Attempt", "Mission", "MissionFailure", "MissionReport", "MissionStep", "SkillResult",
           "Skills"]
