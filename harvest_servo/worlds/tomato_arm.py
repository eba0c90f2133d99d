"""The true SCARA arm of the tomato world: what is real about the robot (Wang et al., Sect. I/V "low hardware
precision"), kept apart from the robot stage's belief (``control.scara_setpoint``).

The true geometry is the nominal one with the link-length errors; the link angles are the actuators' outputs plus
the joint zero offsets (and the lift homing offset), ``pose = FK_true(q_out + offsets)``. The actuators are
swappable (:class:`Actuators`): :class:`~harvest_servo.robots.scara.ScaraActuators` (servo dead band, backlash,
lift steps) or :class:`IdealActuators` (every command realised exactly). The EIH camera sits ``eih_setback_m``
behind the gripper reference point on the approach axis (``z_X``), yawed about it by the mount error. SI units.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import rot_z
from harvest_servo.robots.scara import (
    DislocationSources,
    GripperPose,
    ScaraActuators,
    ScaraGeometry,
    forward_kinematics,
)


class Actuation(NamedTuple):
    """One joint command realised: joint outputs after it, and the joints that were asked to move but stayed put."""

    q_output: np.ndarray
    swallowed: np.ndarray


class ActuationLike(Protocol):
    @property
    def q_output(self) -> np.ndarray: ...

    @property
    def swallowed(self) -> np.ndarray: ...


class Actuators(Protocol):
    """Joint drives: ``output`` (the realised joints, without zero offsets) after each ``command``."""

    output: np.ndarray

    def reset(self, q: np.ndarray) -> None: ...

    def command(self, q_cmd: np.ndarray) -> ActuationLike: ...


class IdealActuators:
    """Drives that realise every joint command exactly (no dead band, backlash or steps)."""

    def __init__(self) -> None:
        self.output = np.zeros(4)

    def reset(self, q: np.ndarray) -> None:
        self.output = np.array(q, float)

    def command(self, q_cmd: np.ndarray) -> Actuation:
        self.output = np.array(q_cmd, float)
        return Actuation(self.output.copy(), np.zeros(4, bool))


class TrueScaraArm:
    """The real arm: true geometry, zero offsets, actuators, the EIH mount (setback, yaw error)."""

    def __init__(self, geometry: ScaraGeometry, offsets: np.ndarray, actuators: Actuators, *,
                 eih_setback_m: float = 0.10, eih_yaw_error_rad: float = 0.0) -> None:
        self.geometry = geometry
        self.offsets = np.asarray(offsets, float)
        self.actuators = actuators
        self.eih_setback_m = float(eih_setback_m)
        self.eih_yaw_error_rad = float(eih_yaw_error_rad)

    @staticmethod
    def build(nominal: ScaraGeometry, dislocation: DislocationSources, q0: np.ndarray, *,
              eih_setback_m: float = 0.10, actuators: Actuators | None = None) -> TrueScaraArm:
        """The real arm behind the nominal model: links plus their errors, offsets, and the actuators (default:
        the dead-band / backlash / step model of ``dislocation``) started at the joints ``q0``."""
        act = actuators if actuators is not None else ScaraActuators(dislocation)
        act.reset(np.asarray(q0, float))
        offsets = np.array([dislocation.lift_offset_m, *dislocation.joint_offset_rad])
        return TrueScaraArm(dislocation.true_geometry(nominal), offsets, act, eih_setback_m=eih_setback_m,
                            eih_yaw_error_rad=dislocation.eih_yaw_error_rad)

    @property
    def q_output(self) -> np.ndarray:
        return self.actuators.output.copy()

    def actuate(self, q_cmd: np.ndarray) -> Actuation:
        res = self.actuators.command(q_cmd)
        return Actuation(np.asarray(res.q_output, float), np.asarray(res.swallowed, bool))

    def pose(self) -> GripperPose:
        """The true gripper pose (reference point, heading, frame {X})."""
        return forward_kinematics(self.geometry, self.actuators.output + self.offsets)

    def body(self, q_output: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gripper reference point and EIH optical centre (m) at the joint outputs ``q_output``: the end points of
        the gripper-body capsule."""
        pose = forward_kinematics(self.geometry, q_output + self.offsets)
        return pose.position, pose.position - self.eih_setback_m * pose.R[:, 2]

    def eih_pose(self) -> SE3:
        """The true EIH camera pose (optical frame, ``x_B = R x_E + t``)."""
        pose = self.pose()
        R = pose.R @ rot_z(self.eih_yaw_error_rad)
        return SE3(R, pose.position - self.eih_setback_m * pose.R[:, 2])


__all__ = ["Actuation", "ActuationLike", "Actuators", "IdealActuators", "TrueScaraArm"]
