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

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_finite_array, require_positive
from harvest_servo.geometry.se3 import SE3, inverse_twist_transform, twist_transform
from harvest_servo.robots.chain import ChainFrames, KinematicChain
from harvest_servo.robots.resolved_rate import ResolvedRateResult, ResolvedRateSolver, solve_pose


def _vec3(name: str, x: object) -> np.ndarray:
    """``x`` as a finite float 3-vector (fast path of ``require_finite_array``, same errors)."""
    a = np.asarray(x, dtype=float)
    if a.shape == (3,) and all(map(math.isfinite, a.tolist())):
        return a
    return require_finite_array(name, x, (3,))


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

    @classmethod
    def _make(cls, q: np.ndarray, qdot: np.ndarray, twist_desired_c: np.ndarray, twist_achieved_c: np.ndarray,
              twist_error_c: np.ndarray, velocity_limited: bool, at_position_limit: bool, near_singular: bool,
              clamped: bool, manipulability: float, solver: ResolvedRateResult) -> ArmStepInfo:
        """The record from positional fields without the frozen-dataclass ``__init__`` (which sets each field
        through ``object.__setattr__``: microseconds on every arm step); stored exactly as ``__init__`` would."""
        r = object.__new__(cls)
        r.__dict__.update(q=q, qdot=qdot, twist_desired_c=twist_desired_c, twist_achieved_c=twist_achieved_c,
                          twist_error_c=twist_error_c, velocity_limited=velocity_limited,
                          at_position_limit=at_position_limit, near_singular=near_singular, clamped=clamped,
                          manipulability=manipulability, solver=solver)
        return r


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

    def __init__(self, chain: KinematicChain, q0: object, cam_in_flange: SE3, dt: float,
                 solver: ResolvedRateSolver | None = None):
        self.chain = chain
        self._set_q(chain.check_limits(q0, "q0"))
        self.cam_in_flange = SE3.checked(cam_in_flange.R, cam_in_flange.t, name="cam_in_flange")
        self.dt = require_positive("dt", dt)
        self.solver = ResolvedRateSolver(chain) if solver is None else solver
        if self.solver.chain is not chain:
            raise InvalidParameterError("solver.chain must be the world's chain (the same KinematicChain object)")
        # (R_e, t_e) of eq. (8): end-effector (solver tool) frame expressed in the camera frame. Constant.
        ee_in_cam = self.cam_in_flange.inverse().compose(self.solver.tool)
        self.ee_in_cam = ee_in_cam
        self._W = twist_transform(ee_in_cam.R, ee_in_cam.t)  # ee twist -> camera twist
        self._W_inv = inverse_twist_transform(ee_in_cam.R, ee_in_cam.t)  # camera twist -> ee twist
        # the camera and end-effector frames prepared for the chain loop, and the frames at the current q
        self._cam_c = chain.tool_constants(self.cam_in_flange, "cam_in_flange")
        self._ee_c = self.solver.tool_constants
        self._fr: ChainFrames | None = None
        self._q_min_l = chain.q_min.tolist()
        self._q_max_l = chain.q_max.tolist()
        self.time = 0.0

    def _set_q(self, q: np.ndarray) -> None:
        self._q = np.array(q, dtype=float)
        self._q_l: list[float] = self._q.tolist()
        self._fr = None

    def _frames(self) -> ChainFrames:
        """The chain frames at the current ``q`` (one chain pass per configuration)."""
        if self._fr is None:
            self._fr = self.chain.frames(self._q_l)
        return self._fr

    @property
    def q(self) -> np.ndarray:
        """Current joint configuration (rad); a copy."""
        return self._q.copy()

    def set_q(self, q: object) -> None:
        """Teleport the arm to ``q`` (rad, inside the limits)."""
        self._set_q(self.chain.check_limits(q, "q"))

    def camera_pose(self) -> SE3:
        """SE3 of the camera frame in the base frame (``x_base = R x_cam + t``)."""
        return self.chain.tool_pose(self._frames(), self._cam_c)

    def flange_pose(self) -> SE3:
        """SE3 of the flange frame in the base frame."""
        return self.chain.tool_pose(self._frames())

    def apply_camera_twist(self, v_c: object, w_c: object, dt: float | None = None) -> ArmStepInfo:
        """Drive the camera with the camera-frame twist ``[v_c; w_c]`` for ``dt`` s (default ``self.dt``).

        ``[v_ee; w_ee] = (8)^-1 [v_c; w_c]`` (end-effector body twist), rotated into the base frame, solved for
        ``qdot`` by the resolved-rate solver and integrated as ``q <- q + qdot dt``. The arm is joint-velocity
        controlled with ``qdot`` held over the step (zero-order hold), so this joint-space update is exact.
        One pass of the chain loop gives both the end-effector orientation and the Jacobian the solver needs.
        """
        h = self.dt if dt is None else require_positive("dt", dt)
        res, xi_c, ach_c = self.resolve_camera_twist(v_c, w_c, h)
        clamped = self.integrate(res.qdot, h)
        return ArmStepInfo._make(self._q.copy(), res.qdot, xi_c, ach_c, xi_c - ach_c, res.velocity_limited,
                                 res.at_position_limit, res.near_singular, clamped, res.manipulability, res)

    def resolve_camera_twist(self, v_c: object, w_c: object, dt: float
                             ) -> tuple[ResolvedRateResult, np.ndarray, np.ndarray]:
        """The joint rates for the camera twist at the current ``q`` (nothing moves): the solver's result, the
        requested and the achievable camera twist ``[v_c; w_c]`` (camera frame)."""
        v = _vec3("v_c", v_c)
        w = _vec3("w_c", w_c)
        xi_c = np.concatenate([v, w])
        xi_ee = self._W_inv @ xi_c
        chain, fr = self.chain, self._frames()
        R_b_ee = chain.tool_rotation(fr, self._ee_c)
        # [R v; R w] as one batched product (the same matrix-vector kernel as R @ v, R @ w)
        xi_base = np.matmul(R_b_ee, xi_ee.reshape(2, 3, 1)).reshape(6)
        res = self.solver.solve_with_jacobian(self._q, xi_base, dt, chain.jacobian_from_frames(fr, self._ee_c))
        ach_b = res.twist_achieved
        ach_c = self._W @ np.matmul(R_b_ee.T, ach_b.reshape(2, 3, 1)).reshape(6)
        return res, xi_c, ach_c

    def integrate(self, qdot: np.ndarray, dt: float) -> bool:
        """Hold ``qdot`` (rad/s) for ``dt`` s: ``q <- clip(q + qdot dt, q_min, q_max)`` on floats; True when the
        clip moved a joint by more than 1e-12 rad (it should not: the solver respects the bounds)."""
        q_l: list[float] = []
        clamped = False
        for x, y, lo, hi in zip(self._q_l, np.asarray(qdot, float).tolist(), self._q_min_l, self._q_max_l,
                                strict=True):
            x = x + y * dt
            c = lo if x < lo else (hi if x > hi else x)
            if c != x and abs(c - x) > 1e-12:
                clamped = True
            q_l.append(c)
        self._q = np.array(q_l, float)
        self._q_l = q_l
        self._fr = None
        self.time += dt
        return clamped


def place_arm_for_camera(chain: KinematicChain, cam_in_flange: SE3, desired_camera_pose: SE3,
                         q_seed: object | None = None, **ik_options: Any) -> np.ndarray:
    """Joint configuration (rad) putting the camera at ``desired_camera_pose`` (camera in the base frame).

    Uses :func:`~harvest_servo.robots.resolved_rate.solve_pose` with the camera as the tool, seeded from
    ``q_seed`` (default ``chain.q_home``); ``ik_options`` are passed on to ``solve_pose`` (tolerances,
    ``restarts``, ``max_iterations`` ...). Raises ``UnreachableTargetError`` if the pose cannot be reached.
    """
    sol = solve_pose(chain, desired_camera_pose, q_seed, tool=cam_in_flange, **ik_options)
    return sol.q
