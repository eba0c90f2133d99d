"""One harvesting event of Wang, Chu, Huang, Lian (Fig. 3 flowchart, Table I stages A-C) as a controller: a state
machine composed of the dual-camera IBVS law (:class:`~harvest_servo.control.dual_camera_ibvs.DualCameraIbvs`,
(1)-(8)) and the cumulative compensation memory (:class:`CumulativeErrorCompensation`, (9)-(10)), which it holds
across events (``reset`` starts a new event, not a new memory).

Phases, one or more controller ticks each (the cameras are triggered through ``Command.capture`` and their frames
arrive at the next tick):

* ``SELECT``: trigger the ETH camera; with the estimator's selection (Sect. IV-A) either end the event (no target,
  or the vehicle must move) or start it: ``m_d^F(0) = m^F + sum d`` (10) and the standoff (3) -> ``STANDOFF``
  (iteration k = 0), triggering the EIH camera. A standoff the nominal IK cannot reach ends the event.
* ``ITERATE``: per EIH measurement one iteration (4)-(8). A lost target (no box, or another fruit's box) is
  observed again up to ``lost_retries`` times first (no move, no k). Then: lost / swapped -> failed, with the cause
  of Sect. V-D; inside (8) -> converged: the event's dislocation d(tau) (9) goes to the memory and stage B starts;
  an unreachable correction -> failed; k = ``max_iterations`` -> failed (hardware when one of the last
  ``hardware_window`` moves had a joint command swallowed by the dead band); otherwise move to the new command (7).
* ``GRASP`` (stage B): from the converged command advance ``approach_m`` along +y_B and close the jaws at the
  opening for the estimated diameter (ETH diameter px x depth / f_F); an unreachable advance ends the event.
* ``RETRIEVE`` (stage C): the jaws' content decides the outcome; back to the home (x, y) keeping the believed
  height (an unreachable retrieve is skipped by the robot stage) -> ``DONE``.

Failure attribution (Sect. V-D) follows the mechanism that ended the event: a lost or swapped EIH target is cause A
when the target's main occluder is a pedicel and B when it is a leaf the gripper body has touched; C is the stem or
a leaf between the jaws; D is the iteration limit with swallowed servo commands. Anything else is ``OTHER`` with a
typed :class:`OtherReason` (never folded into the four). The occluder, the leaf contact, the swallowed commands and
the jaws' content are simulation diagnostics (estimator and arm sensors); the law never sees them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum, IntEnum
from typing import Protocol

import numpy as np

from harvest_servo.control.dual_camera_ibvs import DualCameraIbvs, IbvsStatus
from harvest_servo.control.error_compensation import CumulativeErrorCompensation
from harvest_servo.control.scara_setpoint import (
    HOME_POSITION,
    ArmFeedback,
    GraspContact,
    GripperParameters,
    ScaraCommand,
)
from harvest_servo.errors import InvalidMeasurementError, InvalidParameterError, require_range
from harvest_servo.estimation.tomato_target import TargetIdentity, TomatoTargetEstimate
from harvest_servo.perception.target_selection import EthDetection, SelectionStatus
from harvest_servo.perception.tomato_detector import OccluderKind
from harvest_servo.stages.records import ByName, Command, CommandKind, RobotState, Status


class EventPhase(ByName, IntEnum):
    SELECT = 0
    STANDOFF = 1
    ITERATE = 2
    GRASP = 3
    RETRIEVE = 4
    DONE = 5



class EventStatus(ByName, Enum):
    HARVESTED = "harvested"
    FAILED = "failed"
    NO_TARGET = "no_target"



class FailureCause(ByName, Enum):
    """Sect. V-D's four causes, plus "none" (harvested / no target) and "other"."""

    NONE = "none"
    PEDICEL_OCCLUSION = "pedicel_occlusion"  # A
    GRIPPER_MOTION = "gripper_motion"  # B (leaf moved over the target by a collision)
    FOREIGN_OBJECT = "gripping_foreign_objects"  # C
    HARDWARE = "hardware"  # D (servo resolution)
    OTHER = "other"



class EventEnd(ByName, Enum):
    """What ended the event's state machine."""

    NO_TARGET = "no_target"  # Sect. IV-A: no ripe, confident fruit
    MOVE_VEHICLE = "move_vehicle"  # Sect. IV-A: a target outside S_i (the vehicle would have to move)
    INVALID_ETH_MEASUREMENT = "invalid_eth_measurement"  # the selected target's ETH depth/pixel is unusable
    STANDOFF_UNREACHABLE = "standoff_unreachable"
    TARGET_LOST = "target_lost"
    TARGET_SWAPPED = "target_swapped"
    CORRECTION_UNREACHABLE = "correction_unreachable"
    ITERATION_LIMIT = "iteration_limit"
    CONVERGED = "converged"  # converged, no grasp requested
    STAGE_B_UNREACHABLE = "stage_b_unreachable"
    GRASPED = "grasped"
    STEM_GRIPPED = "stem_gripped"
    LEAF_GRIPPED = "leaf_gripped"
    MISSED = "missed"



class OtherReason(ByName, Enum):
    """Why an event failed with cause ``OTHER``; the values are the keys of the campaign's ``other_reasons``
    (:attr:`EventOutcome.other_key` appends the fruit of a swap and the k of the iteration limit)."""

    TARGET_LOST = "EIH target lost"
    TARGET_SWAPPED = "EIH target swapped for fruit"
    LEAF_WITHOUT_CONTACT = "leaf occlusion without contact"
    INVALID_ETH_MEASUREMENT = "invalid ETH measurement"
    STANDOFF_UNREACHABLE = "standoff unreachable"
    CORRECTION_UNREACHABLE = "correction leaves the workspace"
    NO_CONVERGENCE = "no convergence"
    STAGE_B_UNREACHABLE = "stage B unreachable"
    FRUIT_MISSED = "fruit not between the jaws at stage B"



class GraspOutcome(ByName, Enum):
    GRASPED = "grasped"
    STEM_GRIPPED = "stem_gripped"
    LEAF_GRIPPED = "leaf_gripped"
    MISSED = "missed"



def grasp_outcome(jaws: GraspContact | None, target_id: int) -> GraspOutcome:
    """Stage B's outcome from the jaws' content: the target must be between them; then the stem, then a leaf
    between them is a foreign object."""
    if jaws is None or target_id not in jaws.fruit_ids:
        return GraspOutcome.MISSED
    if jaws.stem_between:
        return GraspOutcome.STEM_GRIPPED
    if jaws.leaf_between:
        return GraspOutcome.LEAF_GRIPPED
    return GraspOutcome.GRASPED


def lost_cause(occluder: OccluderKind | None, leaf_contact: bool) -> FailureCause:
    """A pedicel hiding the target is cause A; a leaf is cause B only when the gripper touched a leaf (a leaf that
    hid the fruit without any contact is ``OTHER``)."""
    if occluder is OccluderKind.PEDICEL:
        return FailureCause.PEDICEL_OCCLUSION
    if occluder is OccluderKind.LEAF and leaf_contact:
        return FailureCause.GRIPPER_MOTION
    return FailureCause.OTHER


_OTHER_OF_END = {
    EventEnd.INVALID_ETH_MEASUREMENT: OtherReason.INVALID_ETH_MEASUREMENT,
    EventEnd.STANDOFF_UNREACHABLE: OtherReason.STANDOFF_UNREACHABLE,
    EventEnd.TARGET_LOST: OtherReason.TARGET_LOST,
    EventEnd.TARGET_SWAPPED: OtherReason.TARGET_SWAPPED,
    EventEnd.CORRECTION_UNREACHABLE: OtherReason.CORRECTION_UNREACHABLE,
    EventEnd.ITERATION_LIMIT: OtherReason.NO_CONVERGENCE,
    EventEnd.STAGE_B_UNREACHABLE: OtherReason.STAGE_B_UNREACHABLE,
    EventEnd.MISSED: OtherReason.FRUIT_MISSED,
}


def other_reason_key(reason: OtherReason | None, swapped_for: int | None, iterations: int) -> str | None:
    """The campaign's ``other_reasons`` key: the reason's value, with the fruit of a swap ("EIH target swapped for
    fruit 2") and the k of the iteration limit ("no convergence in 10 iterations"); None without a reason."""
    if reason is None:
        return None
    if reason is OtherReason.TARGET_SWAPPED:
        return f"{reason.value} {swapped_for}"
    if reason is OtherReason.NO_CONVERGENCE:
        return f"{reason.value} in {iterations} iterations"
    return reason.value


@dataclass(frozen=True, eq=False)
class EventOutcome:
    """What the controller concluded. ``iterations`` is the seed's n (EIH measurements up to and including the one
    inside (8); retries not counted); ``errors_px`` the EIH errors e(k) (px); ``commands_B`` the gripper commands
    sent in stage A, k = 0..n-1 (m, base frame); ``dislocation_px`` d(tau) of (9) when converged (px, ETH image);
    ``swapped_for`` the fruit the EIH output instead of the target; ``target_confidence`` / ``target_occluder`` the
    target's own view in the last EIH frame; ``detail`` the IK's reason for an unreachable setpoint."""

    status: EventStatus
    cause: FailureCause
    end: EventEnd
    other_reason: OtherReason | None = None
    iterations: int = 0
    converged: bool = False
    errors_px: tuple[np.ndarray, ...] = ()
    commands_B: tuple[np.ndarray, ...] = ()  # noqa: N815 (base frame)
    target: EthDetection | None = None
    dislocation_px: np.ndarray = field(default_factory=lambda: np.zeros(2))
    swallowed_moves: int = 0
    swapped_for: int | None = None
    target_confidence: float = float("nan")
    target_occluder: OccluderKind | None = None
    detail: str = ""

    @property
    def success(self) -> bool:
        return self.status is EventStatus.HARVESTED

    @property
    def other_key(self) -> str | None:
        """The campaign's ``other_reasons`` key of an ``OTHER`` failure (None otherwise)."""
        return other_reason_key(self.other_reason, self.swapped_for, self.iterations)

    @property
    def reason(self) -> str:
        """A sentence for logs and reports (built from the typed fields; never parsed)."""
        e, k = self.end, self.iterations
        if e in (EventEnd.NO_TARGET, EventEnd.MOVE_VEHICLE, EventEnd.STEM_GRIPPED, EventEnd.LEAF_GRIPPED):
            return e.value
        if e is EventEnd.INVALID_ETH_MEASUREMENT:
            return f"invalid ETH measurement of the target: {self.detail}"
        if e is EventEnd.STANDOFF_UNREACHABLE:
            return f"standoff unreachable: {self.detail}"
        if e in (EventEnd.TARGET_LOST, EventEnd.TARGET_SWAPPED):
            if self.other_reason is OtherReason.LEAF_WITHOUT_CONTACT:
                return f"leaf occlusion without contact at k={k}"
            what = "lost" if e is EventEnd.TARGET_LOST else f"swapped for fruit {self.swapped_for}"
            occ = self.target_occluder
            return (f"EIH target {what} at k={k} (target confidence {self.target_confidence:.2f}, occluder "
                    f"{occ.value if occ else 'out of view'})")
        if e is EventEnd.CORRECTION_UNREACHABLE:
            return f"correction leaves the workspace at k={k}"
        if e is EventEnd.ITERATION_LIMIT:
            if self.cause is FailureCause.HARDWARE:
                return f"no convergence in {k} iterations; servo commands below the dead band"
            return f"no convergence in {k} iterations (gain / divergence)"
        if e is EventEnd.CONVERGED:
            return "converged (no grasp)"
        if e is EventEnd.STAGE_B_UNREACHABLE:
            return f"stage B unreachable: {self.detail}"
        if e is EventEnd.GRASPED:
            return "harvested"
        return OtherReason.FRUIT_MISSED.value


@dataclass(frozen=True)
class EventConfig:
    """max_iterations: the limit on k; lost_retries: extra EIH observations of a lost target per iteration;
    do_grasp: run stages B and C after convergence; home_m: the retrieve pose's (x, y) (m, base frame, the seed's
    Table I k = 0 pose); hardware_window: how many of the last moves are checked for swallowed commands (cause D);
    eth_camera / eih_camera: the cameras to trigger."""

    max_iterations: int = 10
    lost_retries: int = 1
    do_grasp: bool = True
    home_m: tuple[float, float, float] = (float(HOME_POSITION[0]), float(HOME_POSITION[1]), float(HOME_POSITION[2]))
    hardware_window: int = 3
    eth_camera: str = "eth"
    eih_camera: str = "eih"

    def __post_init__(self) -> None:
        require_range("max_iterations", self.max_iterations, 1, 10_000)
        require_range("lost_retries", self.lost_retries, 0, 100)
        require_range("hardware_window", self.hardware_window, 1, 10_000)
        if len(self.home_m) != 3:
            raise InvalidParameterError("home_m must be a position (x, y, z) in m")
        for i, x in enumerate(self.home_m):
            require_range(f"home_m[{i}]", x, -10.0, 10.0)

    @property
    def max_ticks(self) -> int:
        """Controller ticks an event can take: select, standoff, each iteration with its retries, grasp, retrieve,
        done."""
        return 3 + self.max_iterations * (1 + self.lost_retries) + 3


class Workspace(Protocol):
    """What the controller needs of the robot's nominal model: why a position (m, base frame) is unreachable
    (None when it is reachable)."""

    def why_unreachable(self, position_m: np.ndarray) -> str | None: ...


class TomatoEventController:
    """The ``Controller`` stage of one harvesting event (see the module docstring); ``done`` once ``DONE``."""

    def __init__(self, law: DualCameraIbvs, compensation: CumulativeErrorCompensation, workspace: Workspace,
                 gripper: GripperParameters | None = None, config: EventConfig | None = None) -> None:
        self.law = law
        self.compensation = compensation
        self.workspace = workspace
        self.gripper = gripper or GripperParameters()
        self.config = config or EventConfig()
        self.reset()

    # --- state ----------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """A new event (the compensation memory is kept)."""
        self.phase = EventPhase.SELECT
        self.outcome: EventOutcome | None = None
        self._requested = False
        self._target: EthDetection | None = None
        self._k = 0
        self._tries = 0
        self._errors: list[np.ndarray] = []
        self._commands: list[np.ndarray] = []
        self._recent_swallow: list[bool] = []
        self._swallowed_moves = 0
        self._sent: EventPhase | None = None
        self._converged = False
        self._dislocation = np.zeros(2)
        self._pending: EventOutcome | None = None

    @property
    def done(self) -> bool:
        return self.phase is EventPhase.DONE

    @property
    def target(self) -> EthDetection | None:
        return self._target

    # --- commands -------------------------------------------------------------------------------------------
    def _hold(self, status: Status = Status.OK, capture: tuple[str, ...] = ()) -> Command:
        return Command(CommandKind.NONE, np.array([int(status)]), capture=capture)

    def _go(self, setpoint: np.ndarray, capture: tuple[str, ...] = (), jaw_opening_m: float | None = None,
            errors: dict[str, np.ndarray] | None = None) -> Command:
        return ScaraCommand(CommandKind.SETPOINT, np.array([int(Status.OK)]), setpoint_m=np.asarray(setpoint, float),
                            capture=capture, errors=errors or {}, jaw_opening_m=jaw_opening_m)

    def _conclude(self, status: EventStatus, cause: FailureCause, end: EventEnd, *,
                  other: OtherReason | None = None, **kw: object) -> EventOutcome:
        if cause is FailureCause.OTHER and other is None:
            other = _OTHER_OF_END.get(end)
        return EventOutcome(status, cause, end, other, self._k, self._converged, tuple(self._errors),
                            tuple(self._commands), self._target, self._dislocation.copy(), self._swallowed_moves,
                            **kw)  # type: ignore[arg-type]

    def _finish(self, status: EventStatus, cause: FailureCause, end: EventEnd, **kw: object) -> Command:
        self.outcome = self._conclude(status, cause, end, **kw)  # type: ignore[arg-type]
        self.phase = EventPhase.DONE
        return self._hold(Status.HALTED)

    # --- the Controller protocol ----------------------------------------------------------------------------
    def step(self, estimate: TomatoTargetEstimate | None, robot: RobotState, t: float, dt: float) -> Command:
        feedback = getattr(robot, "feedback", None) or ArmFeedback()
        ph = self.phase
        if ph is EventPhase.DONE:
            return self._hold(Status.HALTED)
        if ph is EventPhase.SELECT:
            return self._select(estimate)
        if ph in (EventPhase.STANDOFF, EventPhase.ITERATE):
            if self._sent is EventPhase.ITERATE and feedback.last_move is not None:
                sw = feedback.last_move.swallowed
                self._swallowed_moves += int(sw)
                self._recent_swallow.append(sw)
            self._sent = None
            self.phase = EventPhase.ITERATE
            return self._iterate(estimate, feedback)
        if ph is EventPhase.GRASP:
            return self._retrieve(robot, feedback)
        assert self._pending is not None
        self.outcome, self.phase = self._pending, EventPhase.DONE
        return self._hold(Status.HALTED)

    def _select(self, estimate: TomatoTargetEstimate | None) -> Command:
        cfg = self.config
        sel = estimate.selection if estimate is not None else None
        if sel is None:
            if self._requested:
                return self._hold()
            self._requested = True
            return self._hold(capture=(cfg.eth_camera,))
        if sel.status is not SelectionStatus.TARGET_SELECTED or sel.target is None:
            end = EventEnd.MOVE_VEHICLE if sel.status is SelectionStatus.MOVE_VEHICLE else EventEnd.NO_TARGET
            return self._finish(EventStatus.NO_TARGET, FailureCause.NONE, end)
        det = sel.target
        self._target = det
        try:
            cmd = self.law.start_event(det.m_px, det.depth_m, self.compensation.total_px)  # (10), (1)-(3)
        except (InvalidMeasurementError, InvalidParameterError) as exc:
            return self._finish(EventStatus.FAILED, FailureCause.OTHER, EventEnd.INVALID_ETH_MEASUREMENT,
                                detail=str(exc))
        why = self.workspace.why_unreachable(cmd)
        if why is not None:
            return self._finish(EventStatus.FAILED, FailureCause.OTHER, EventEnd.STANDOFF_UNREACHABLE, detail=why)
        self._commands.append(cmd)
        self.phase, self._sent = EventPhase.STANDOFF, EventPhase.STANDOFF
        return self._go(cmd, capture=(cfg.eih_camera,))

    def _iterate(self, estimate: TomatoTargetEstimate | None, feedback: ArmFeedback) -> Command:
        cfg = self.config
        m = estimate.eih if estimate is not None else None
        if m is None:
            return self._hold()  # the frame has not arrived yet
        if m.lost and self._tries < cfg.lost_retries:
            self._tries += 1
            return self._hold(Status.TARGET_LOST, capture=(cfg.eih_camera,))
        self._tries = 0
        st = self.law.step(m.m_px)  # (4)-(8)
        self._k = st.k
        if st.error_px is not None:
            self._errors.append(st.error_px)
        lost = st.status in (IbvsStatus.TARGET_LOST, IbvsStatus.INVALID_MEASUREMENT)
        if lost or m.identity is TargetIdentity.OTHER_FRUIT:
            end = EventEnd.TARGET_LOST if (lost or m.m_px is None) else EventEnd.TARGET_SWAPPED
            cause = lost_cause(m.target_occluder, feedback.leaf_contact)
            other = OtherReason.LEAF_WITHOUT_CONTACT if (cause is FailureCause.OTHER and
                                                          m.target_occluder is OccluderKind.LEAF) else None
            return self._finish(EventStatus.FAILED, cause, end, other=other,
                                swapped_for=m.chosen_id if end is EventEnd.TARGET_SWAPPED else None,
                                target_confidence=m.target_confidence, target_occluder=m.target_occluder)
        if st.status is IbvsStatus.CONVERGED:
            return self._converge()
        if st.status is IbvsStatus.UNREACHABLE:
            return self._finish(EventStatus.FAILED, FailureCause.OTHER, EventEnd.CORRECTION_UNREACHABLE)
        if st.k >= cfg.max_iterations:
            hardware = any(self._recent_swallow[-cfg.hardware_window:])
            return self._finish(EventStatus.FAILED, FailureCause.HARDWARE if hardware else FailureCause.OTHER,
                                EventEnd.ITERATION_LIMIT)
        self._commands.append(st.command_B)
        self._sent = EventPhase.ITERATE
        return self._go(st.command_B, capture=(cfg.eih_camera,), errors={"e_px": st.error_px, "u_px": st.u_px})

    def _converge(self) -> Command:
        self._converged = True
        d = self.law.dislocation_px
        self._dislocation = d
        self.compensation.record_event(d)  # (9) -> memory of (10)
        if not self.config.do_grasp:
            return self._finish(EventStatus.HARVESTED, FailureCause.NONE, EventEnd.CONVERGED)
        grasp = self.law.command_B + np.array([0.0, self.gripper.approach_m, 0.0])
        why = self.workspace.why_unreachable(grasp)
        if why is not None:
            return self._finish(EventStatus.FAILED, FailureCause.OTHER, EventEnd.STAGE_B_UNREACHABLE, detail=why)
        det = self._target
        assert det is not None
        diameter_m = det.diameter_px * det.depth_m / self.law.cam.fx
        self.phase, self._sent = EventPhase.GRASP, EventPhase.GRASP
        return self._go(grasp, jaw_opening_m=self.gripper.opening_for(diameter_m))

    def _retrieve(self, robot: RobotState, feedback: ArmFeedback) -> Command:
        det = self._target
        assert det is not None
        g = grasp_outcome(feedback.jaws, det.truth_id)
        if g is GraspOutcome.GRASPED:
            status, cause, end = EventStatus.HARVESTED, FailureCause.NONE, EventEnd.GRASPED
        elif g is GraspOutcome.MISSED:
            status, cause, end = EventStatus.FAILED, FailureCause.OTHER, EventEnd.MISSED
        else:
            end = EventEnd.STEM_GRIPPED if g is GraspOutcome.STEM_GRIPPED else EventEnd.LEAF_GRIPPED
            status, cause = EventStatus.FAILED, FailureCause.FOREIGN_OBJECT
        self._pending = self._conclude(status, cause, end)
        self.phase, self._sent = EventPhase.RETRIEVE, EventPhase.RETRIEVE
        believed = getattr(robot, "gripper_m", None)
        z = float(believed[2]) if believed is not None else float(robot.camera_pose.t[2])
        home = self.config.home_m
        return self._go(np.array([home[0], home[1], z]))


__all__ = ["EventConfig", "EventEnd", "EventOutcome", "EventPhase", "EventStatus", "FailureCause", "GraspOutcome",
           "OtherReason", "TomatoEventController", "Workspace", "grasp_outcome", "lost_cause", "other_reason_key"]
