"""A kinematic world: a camera rigidly carried by a velocity-controlled redundant arm (eye-in-hand).

The controller commands the camera twist ``[v_c; w_c]`` expressed in the CAMERA frame (Mehta, MacKunis &
Burks 2016, eq. (8) convention: linear velocity of the camera origin and angular velocity, both in camera
coordinates). The world maps it to the end-effector twist with the inverse of (8), expresses it in the base
frame, solves the joint rates with :class:`~harvest_servo.robots.resolved_rate.ResolvedRateSolver`, holds them
for ``dt`` and integrates the joints.

Frames: ``base`` (world) -> arm flange -> camera, with ``cam_in_flange`` the pose of the camera in the flange
frame (``x_flange = R x_cam + t``). In (8), ``(R_e, t_e)`` is the pose of the end-effector (the solver's tool
frame, the flange by default) expressed in the camera frame, ``x_cam = R_e x_ee + t_e``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_finite_array, require_positive
from harvest_servo.geometry.se3 import SE3, inverse_twist_transform, twist_transform
from harvest_servo.robots.dh import DHChain, forward_kinematics
from harvest_servo.robots.resolved_rate import ResolvedRateResult, ResolvedRateSolver, solve_pose


@dataclass(frozen=True)
class ArmStepInfo:
    """What one :meth:`ArmCameraWorld.apply_camera_twist` call did.

    Attributes:
        q: joint configuration after the step (rad).
        qdot: joint rates held over the step (rad/s).
        twist_desired_c: requested camera twist ``[v_c; w_c]`` (camera frame, m/s and rad/s).
        twist_achieved_c: camera twist the joint rates produce at the start of the step (camera frame).
        twist_error_c: ``twist_desired_c - twist_achieved_c``.
        velocity_limited: the joint rates were scaled down to respect the joint speed limits.
        at_position_limit: a joint was held at a position-derived bound.
        near_singular: the arm was close to a singular configuration (damped solution).
        clamped: the integrated ``q`` had to be clipped to the joint limits (should not happen).
        manipulability: ``sqrt(det(J J^T))`` at the start of the step.
        solver: the full solver record.
    """

    q: np.ndarray
    qdot: np.ndarray
    twist_desired_c: np.ndarray
    twist_achieved_c: np.ndarray
    twist_error_c: np.ndarray
    velocity_limited: bool
    at_position_limit: bool
    near_singular: bool
    clamped: bool
    manipulability: float
    solver: ResolvedRateResult

    @property
    def tracking_error(self) -> float:
        """Euclidean norm of ``twist_error_c`` (mixed m/s and rad/s)."""
        return float(np.linalg.norm(self.twist_error_c))


class ArmCameraWorld:
    """Eye-in-hand camera on a serial arm, driven by camera-frame twists (kinematic, joint-velocity control).

    Args:
        chain: the arm.
        q0: initial joint configuration (rad), inside the position limits.
        cam_in_flange: pose of the camera frame in the flange frame.
        dt: default step (s), > 0.
        solver: resolved-rate solver for ``chain``; its ``tool`` is the end-effector frame of eq. (8).
            Defaults to a solver of the flange frame with default settings.
    """

    def __init__(self, chain: DHChain, q0: object, cam_in_flange: SE3, dt: float,
                 solver: ResolvedRateSolver | None = None):
        self.chain = chain
        self._q = chain.check_limits(q0, "q0").copy()
        self.cam_in_flange = SE3.checked(cam_in_flange.R, cam_in_flange.t, name="cam_in_flange")
        self.dt = require_positive("dt", dt)
        self.solver = ResolvedRateSolver(chain) if solver is None else solver
        if self.solver.chain is not chain:
            raise InvalidParameterError("solver.chain must be the world's chain (the same DHChain object)")
        # (R_e, t_e) of eq. (8): end-effector (solver tool) frame expressed in the camera frame. Constant.
        ee_in_cam = self.cam_in_flange.inverse().compose(self.solver.tool)
        self.ee_in_cam = ee_in_cam
        self._W = twist_transform(ee_in_cam.R, ee_in_cam.t)  # ee twist -> camera twist
        self._W_inv = inverse_twist_transform(ee_in_cam.R, ee_in_cam.t)  # camera twist -> ee twist
        self.time = 0.0

    @property
    def q(self) -> np.ndarray:
        """Current joint configuration (rad); a copy."""
        return self._q.copy()

    def set_q(self, q: object) -> None:
        """Teleport the arm to ``q`` (rad, inside the limits)."""
        self._q = self.chain.check_limits(q, "q").copy()

    def camera_pose(self) -> SE3:
        """SE3 of the camera frame in the base frame (``x_base = R x_cam + t``)."""
        return forward_kinematics(self.chain, self._q, self.cam_in_flange)

    def flange_pose(self) -> SE3:
        """SE3 of the flange frame in the base frame."""
        return forward_kinematics(self.chain, self._q)

    def apply_camera_twist(self, v_c: object, w_c: object, dt: float | None = None) -> ArmStepInfo:
        """Drive the camera with the camera-frame twist ``[v_c; w_c]`` for ``dt`` s (default ``self.dt``).

        ``[v_ee; w_ee] = (8)^-1 [v_c; w_c]`` (end-effector body twist), rotated into the base frame, solved for
        ``qdot`` by the resolved-rate solver and integrated as ``q <- q + qdot dt``. The arm is joint-velocity
        controlled with ``qdot`` held over the step (zero-order hold), so this joint-space update is exact.
        """
        v = require_finite_array("v_c", v_c, (3,))
        w = require_finite_array("w_c", w_c, (3,))
        h = self.dt if dt is None else require_positive("dt", dt)
        xi_c = np.concatenate([v, w])
        xi_ee = self._W_inv @ xi_c
        R_b_ee = forward_kinematics(self.chain, self._q, self.solver.tool).R
        xi_base = np.concatenate([R_b_ee @ xi_ee[:3], R_b_ee @ xi_ee[3:]])
        res = self.solver.solve(self._q, xi_base, h)
        ach_b = res.twist_achieved
        ach_c = self._W @ np.concatenate([R_b_ee.T @ ach_b[:3], R_b_ee.T @ ach_b[3:]])
        q_new = self._q + res.qdot * h
        q_clamped = self.chain.clamp(q_new)
        clamped = bool(np.any(np.abs(q_clamped - q_new) > 1e-12))
        self._q = q_clamped
        self.time += h
        return ArmStepInfo(
            q=self._q.copy(),
            qdot=res.qdot,
            twist_desired_c=xi_c,
            twist_achieved_c=ach_c,
            twist_error_c=xi_c - ach_c,
            velocity_limited=res.velocity_limited,
            at_position_limit=res.at_position_limit,
            near_singular=res.near_singular,
            clamped=clamped,
            manipulability=res.manipulability,
            solver=res,
        )


def place_arm_for_camera(chain: DHChain, cam_in_flange: SE3, desired_camera_pose: SE3,
                         q_seed: object | None = None, **ik_options: Any) -> np.ndarray:
    """Joint configuration (rad) putting the camera at ``desired_camera_pose`` (camera in the base frame).

    Uses :func:`~harvest_servo.robots.resolved_rate.solve_pose` with the camera as the tool, seeded from
    ``q_seed`` (default ``chain.q_home``); ``ik_options`` are passed on to ``solve_pose`` (tolerances,
    ``restarts``, ``max_iterations`` ...). Raises ``UnreachableTargetError`` if the pose cannot be reached.
    """
    sol = solve_pose(chain, desired_camera_pose, q_seed, tool=cam_in_flange, **ik_options)
    return sol.q
