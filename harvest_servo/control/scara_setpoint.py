"""The SCARA of Wang, Chu, Huang, Lian as a robot stage: position setpoint -> nominal IK -> joint command.

What the robot believes lives here and only here: the nominal geometry (:class:`ScaraGeometry`, the seed's Fig. 2
chain with its closed-form IK), the nominal EIH mount (``eih_setback_m`` behind the gripper reference point on the
approach axis) and its own joint positions ``q = [d (m), q1, q2, q3 (rad)]``: the last commanded joints, with the
lift rounded to whole stepper steps (``lift_step_m``; the MCU commands steps, so it knows where the lift went).
The servos' dead band and backlash, the joint offsets and link errors are the true arm's (``worlds.tomato_arm``)
and are never seen here: the robot reports the nominal-model gripper position ``FK_nominal(q)``.

A setpoint the nominal IK cannot reach is not sent: the stage holds (no joint command) with status
``UNREACHABLE``. A :class:`ScaraCommand` with ``jaw_opening_m`` closes the parallel jaws at that opening once the
setpoint is reached (stage B). The stage's state also carries what the arm's sensors report after the last command
(:class:`ArmFeedback`): dead-band-swallowed joint commands (Fig. 8d), leaf contact of the gripper body, and what lies
between the jaws after closing; the controller uses these for failure attribution (Sect. V-D), never for control.
SI units (m, rad).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from harvest_servo.errors import InvalidParameterError, UnreachableTargetError, require_positive, require_range
from harvest_servo.geometry.se3 import SE3
from harvest_servo.robots.scara import ScaraGeometry, forward_kinematics, inverse_kinematics
from harvest_servo.stages.records import Command, CommandKind, JointCommand, RobotState, Status

#: The seed's initial gripper pose (Table I, k = 0), m, base frame; stage C retrieves to its (x, y).
HOME_POSITION = np.array([-0.368, 0.141, 0.36])


@dataclass(frozen=True)
class GripperParameters:
    """Two parallel jaws opening along x_B (the gripper's y-axis). jaw_length: along the approach; jaw_height:
    vertical extent; opening = estimated diameter + margin, clipped to [min, max]; body_radius: the gripper + EIH
    housing capsule used for leaf contact; leaf_drag_max: how far a petiole lets a leaf be dragged; approach: the
    stage-B advance along +y_B beyond the standoff (3) (the seed's 5 cm). Lengths in m."""

    jaw_length_m: float = 0.08
    jaw_height_m: float = 0.03
    opening_margin_m: float = 0.02
    opening_range_m: tuple[float, float] = (0.03, 0.10)
    body_radius_m: float = 0.03
    leaf_drag_max_m: float = 0.10
    approach_m: float = 0.05

    def __post_init__(self) -> None:
        require_positive("jaw_length_m", self.jaw_length_m)
        require_positive("jaw_height_m", self.jaw_height_m)
        require_range("opening_margin_m", self.opening_margin_m, 0.0, 0.1)
        require_positive("body_radius_m", self.body_radius_m)
        require_range("approach_m", self.approach_m, 0.0, 0.5)

    def opening_for(self, diameter_m: float) -> float:
        """Jaw opening (m) for a fruit of the estimated diameter (m)."""
        lo, hi = self.opening_range_m
        return float(min(hi, max(lo, diameter_m + self.opening_margin_m)))


@dataclass(frozen=True, eq=False)
class ScaraCommand(Command):
    """A setpoint command that may also close the jaws at ``jaw_opening_m`` (m) once the setpoint is reached."""

    jaw_opening_m: float | None = None


@dataclass(frozen=True, eq=False)
class ScaraJointCommand(JointCommand):
    """Joint positions for the SCARA's joint controllers (``position = [d, q1, q2, q3]``, None = hold), the jaw
    opening to close at after the move (m, None = jaws untouched) and why (``status``)."""

    jaw_opening_m: float | None = None
    status: Status = Status.OK


@dataclass(frozen=True)
class MoveReport:
    """What the joint controllers report for one move: some joint was asked to move but stayed inside the servo
    dead band (``swallowed``), and how many leaves the gripper body touched on the way (``leaves_hit``)."""

    swallowed: bool
    leaves_hit: int


@dataclass(frozen=True)
class GraspContact:
    """What lies between the closed jaws: fruit (simulation identities), the stem, a leaf."""

    fruit_ids: tuple[int, ...]
    stem_between: bool
    leaf_between: bool


@dataclass(frozen=True)
class ArmFeedback:
    """The arm's sensors after the last command: the move's report (None when nothing moved), whether the gripper
    body has touched a leaf during this event, and the jaws' content after a close (None before)."""

    last_move: MoveReport | None = None
    leaf_contact: bool = False
    jaws: GraspContact | None = None


@dataclass(frozen=True, eq=False)
class ScaraState(RobotState):
    """The SCARA's report: ``q`` and ``camera_pose`` (EIH) from its belief, ``gripper_m`` = ``FK_nominal(q)`` (m),
    and the arm's sensors."""

    gripper_m: np.ndarray | None = None
    feedback: ArmFeedback = ArmFeedback()


class ArmSensors(Protocol):
    """What a world offers the robot's sensors."""

    def arm_feedback(self) -> ArmFeedback: ...


class ScaraSetpointRobot:
    """Robot stage: setpoint (m, base frame) -> nominal IK -> :class:`ScaraJointCommand`; reports its belief."""

    def __init__(self, nominal: ScaraGeometry, q0: np.ndarray, *, lift_step_m: float = 0.0,
                 eih_setback_m: float = 0.10) -> None:
        self.nominal = nominal
        self.lift_step_m = require_range("lift_step_m", lift_step_m, 0.0, 0.05)
        self.eih_setback_m = require_range("eih_setback_m", eih_setback_m, 0.0, 0.5)
        q = np.asarray(q0, float)
        if q.shape != (4,) or not np.all(np.isfinite(q)):
            raise InvalidParameterError("q0 must be 4 finite joint values [d (m), q1, q2, q3 (rad)]")
        self.q = q.copy()
        self.last_status = Status.OK

    # --- what the robot believes ------------------------------------------------------------------------------
    def why_unreachable(self, position_m: np.ndarray) -> str | None:
        """None when the nominal IK reaches ``position_m`` (m); otherwise the IK's reason (field and range)."""
        try:
            inverse_kinematics(self.nominal, position_m)
        except (UnreachableTargetError, InvalidParameterError) as exc:
            return str(exc)
        return None

    def reachable(self, position_m: np.ndarray) -> bool:
        return self.why_unreachable(position_m) is None

    def gripper_position(self) -> np.ndarray:
        """``FK_nominal(q)``: where the robot believes its gripper reference point is (m, base frame)."""
        return forward_kinematics(self.nominal, self.q).position

    # --- the Robot protocol ---------------------------------------------------------------------------------
    def state(self, world: Any, t: float) -> ScaraState:
        pose = forward_kinematics(self.nominal, self.q)
        cam = SE3(pose.R, pose.position - self.eih_setback_m * pose.R[:, 2])
        sensors = getattr(world, "arm_feedback", None)
        feedback = sensors() if sensors is not None else ArmFeedback()
        return ScaraState(cam, q=self.q.copy(), time_s=t, gripper_m=pose.position, feedback=feedback)

    def command(self, command: Command, state: RobotState, dt: float) -> ScaraJointCommand:
        if command.kind is not CommandKind.SETPOINT or command.setpoint_m is None:
            self.last_status = Status.OK
            return ScaraJointCommand()
        try:
            q = inverse_kinematics(self.nominal, command.setpoint_m)
        except (UnreachableTargetError, InvalidParameterError):
            self.last_status = Status.UNREACHABLE
            return ScaraJointCommand(status=Status.UNREACHABLE)
        step = self.lift_step_m
        self.q = q.copy()
        if step > 0:
            self.q[0] = round(q[0] / step) * step
        self.last_status = Status.OK
        return ScaraJointCommand(position=q, jaw_opening_m=getattr(command, "jaw_opening_m", None))


__all__ = ["HOME_POSITION", "ArmFeedback", "ArmSensors", "GraspContact", "GripperParameters", "MoveReport",
           "ScaraCommand", "ScaraJointCommand", "ScaraSetpointRobot", "ScaraState"]
