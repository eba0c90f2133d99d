"""The Franka Emika Panda (7-DOF, kinematically redundant) as a modified-DH :class:`KinematicChain` (all revolute).

Parameters from Franka's published robot-and-interface specification ("Denavit-Hartenberg parameters",
Craig/modified convention, frames 1..7 plus the flange ``F`` with ``d = 0.107 m``). Joint position and velocity
limits are Franka's datasheet values. Mehta, MacKunis & Burks 2016 used a Robotics Research K-1607 7-DOF arm;
the Panda is our default redundant arm.

At ``q = 0`` the flange is at ``[0.088, 0, 0.926] m`` in the base frame with its z axis pointing down
(``R = diag(1, -1, -1)``). Note ``q = 0`` itself is outside joint 4's range (``q4 <= -0.0698 rad``).
"""

from __future__ import annotations

import numpy as np

from harvest_servo.geometry.se3 import SE3
from harvest_servo.robots.chain import JointType, KinematicChain

# Modified DH rows i = 1..7: (a_{i-1} [m], d_i [m], alpha_{i-1} [rad]); theta_i = q_i.
PANDA_A = np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088])
PANDA_D = np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0])
PANDA_ALPHA = np.array([0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2])
#: Flange frame F relative to frame 7: a = 0, d = 0.107 m, alpha = 0, theta = 0.
PANDA_FLANGE_D = 0.107

#: Joint position limits (rad), Franka datasheet.
PANDA_Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
PANDA_Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
#: Joint velocity limits (rad/s), Franka datasheet.
PANDA_QDOT_MAX = np.array([2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100])
#: Franka's neutral "ready" posture (rad).
PANDA_Q_HOME = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])


def panda(base: SE3 | None = None) -> KinematicChain:
    """The Panda chain (modified DH, flange offset 0.107 m), with its datasheet limits and home posture.

    ``base`` is the pose of the robot's base (link-0) frame in the world frame (identity by default).
    """
    return KinematicChain(
        a=PANDA_A.copy(),
        d=PANDA_D.copy(),
        alpha=PANDA_ALPHA.copy(),
        q_min=PANDA_Q_MIN.copy(),
        q_max=PANDA_Q_MAX.copy(),
        qdot_max=PANDA_QDOT_MAX.copy(),
        q_home=PANDA_Q_HOME.copy(),
        convention="modified",
        flange=SE3(np.eye(3), np.array([0.0, 0.0, PANDA_FLANGE_D])),
        base=SE3.identity() if base is None else base,
        name="franka_panda",
        joint_types=(JointType.REVOLUTE,) * 7,
        joint_names=tuple(f"panda_joint{i}" for i in range(1, 8)),
    )
