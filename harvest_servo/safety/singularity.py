"""Singularity handling: slow down, then stop, as the arm's Jacobian condition number grows; move away freely.

The seeds command camera twists (Mehta 2016 (12), (20), (23); Wang's SCARA setpoints have no such test) that an arm
resolves through its Jacobian; near a singularity the joint rates of a finite twist blow up. The rule is MoveIt
Servo's ``velocityScalingFactorForSingularity`` (moveit_servo ``utils/common.cpp``; its Panda example uses
``lower_singularity_threshold: 17``, ``hard_stop_singularity_threshold: 30``,
``leaving_singularity_threshold_multiplier: 2``):

* ``J`` (6 x n) maps joint rates to the camera twist ``[v; w]`` *in the frame of the commanded twist* (the camera
  frame; :func:`camera_jacobian`). Its SVD ``J = U S V^T`` gives the condition number ``c = s_max / s_min`` and the
  least responsive twist direction ``u = U[:, 5]``. ``c`` is invariant to the frame's rotation, so a base-frame and
  a camera-frame Jacobian of the same point agree.
* **Direction test** (``direction``). ``"motion"`` (default): a finite difference along the joint motion the twist
  asks for, ``dq = J^+ xi``: the twist approaches when ``c(q + h dq / |dq|) > c(q)`` with ``h = probe_rad``
  (1e-4 rad). ``"moveit"``: MoveIt's test; the sign of ``u`` is arbitrary, so a probe step
  ``dq = J^+ (u * probe)`` (``probe`` = 0.01, MoveIt's ``1 / 100``) is taken and the sign flipped if
  ``c(q + dq) <= c(q)`` (``u`` then points *towards* the singularity); the twist ``xi = [v; w]`` approaches when
  ``u . xi > 0`` (m/s and rad/s mixed). Close to the hard stop ``1 / s_min`` is large and MoveIt's probe step
  overshoots: on the Panda near its straight elbow it then reads an approaching twist as leaving (tested), which
  the default test does not.
* **Approaching**: scale ``1`` for ``c <= lower``, ``1 - (c - lower) / (hard_stop - lower)`` between, ``0`` at and
  above ``hard_stop`` (statuses ``DECELERATE_SINGULARITY``, ``HALT_SINGULARITY``).
* **Leaving** (``u . xi <= 0``): scale ``1 - (c - lower) / ((hard_stop - lower) m)``, clipped to ``[0, 1]``, with
  ``m = leaving_multiplier``; the default ``None`` (``m = inf``) lets a twist that moves away go unscaled ("move away
  freely", the project's issue 10), ``m = 2`` is MoveIt's gentler slope (status ``LEAVING_SINGULARITY`` where it
  scales). Deviation from MoveIt: MoveIt halts above the hard stop whichever the direction, which can trap the arm
  there; here a twist that leaves is never halted by this rule.
* Non-finite ``q`` or a Jacobian that is not finite: scale 0 and ``HALT_SINGULARITY`` (a zero smallest singular
  value is ``c = inf``: at the singularity, approached in any direction).

The scale multiplies the whole twist (``v`` and ``w`` alike), so its direction is kept.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_option, require_range
from harvest_servo.stages.records import Status

JacobianFn = Callable[[np.ndarray], np.ndarray]  # q (n,) -> J (6, n), the commanded twist's frame

_OK, _DEC, _HALT, _LEAVE = int(Status.OK), int(Status.DECELERATE_SINGULARITY), int(Status.HALT_SINGULARITY), \
    int(Status.LEAVING_SINGULARITY)


@dataclass(frozen=True)
class SingularityLimits:
    """Condition-number thresholds (dimensionless): decelerate above ``lower``, halt at ``hard_stop`` when
    approaching; ``leaving_multiplier`` (>= 1; ``None`` = unscaled) for twists that move away; the direction test
    ``"motion"`` (step ``probe_rad``, rad) or ``"moveit"`` (step ``probe`` in twist units)."""

    lower: float = 17.0
    hard_stop: float = 30.0
    leaving_multiplier: float | None = None
    direction: str = "motion"
    probe: float = 0.01
    probe_rad: float = 1e-4

    def __post_init__(self) -> None:
        require_range("lower", self.lower, 1.0, 1e12)
        require_range("hard_stop", self.hard_stop, 1.0, 1e12)
        if not self.hard_stop > self.lower:
            raise InvalidParameterError(f"hard_stop = {self.hard_stop!r} must be > lower = {self.lower!r}")
        if self.leaving_multiplier is not None:
            require_range("leaving_multiplier", self.leaving_multiplier, 1.0, 1e12)
        require_option("direction", self.direction, ("motion", "moveit"))
        require_range("probe", self.probe, 0.0, 1.0, lo_open=True)
        require_range("probe_rad", self.probe_rad, 0.0, 0.1, lo_open=True)


def condition_number(J: np.ndarray) -> float:
    """``s_max / s_min`` of ``J`` (inf when ``s_min`` is 0 or ``J`` is not finite)."""
    J = np.asarray(J, float)
    if not np.all(np.isfinite(J)):
        return math.inf
    s = np.linalg.svd(J, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else math.inf


def singularity_scale(limits: SingularityLimits, jacobian: JacobianFn, q: np.ndarray, twist: np.ndarray
                      ) -> tuple[float, int, float]:
    """One robot: ``(scale in [0, 1], Status value, condition number)`` for the twist ``[v; w]`` (6,) at ``q``."""
    q = np.asarray(q, float)
    twist = np.asarray(twist, float)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(twist))):
        return 0.0, _HALT, math.inf
    J = np.asarray(jacobian(q), float)
    if J.shape[0] != 6 or not np.all(np.isfinite(J)):
        return 0.0, _HALT, math.inf
    U, S, Vt = np.linalg.svd(J, full_matrices=False)
    if not S[-1] > 0:
        return 0.0, _HALT, math.inf
    c = float(S[0] / S[-1])
    if c <= limits.lower:
        return 1.0, _OK, c
    if limits.direction == "moveit":
        u = U[:, -1]
        dq = Vt.T @ ((U.T @ (u * limits.probe)) / S)
        if condition_number(jacobian(q + dq)) <= c:
            u = -u
        towards = float(u @ twist) > 0.0
    else:
        dq = Vt.T @ ((U.T @ twist) / S)
        n = float(np.linalg.norm(dq))
        towards = n > 0 and condition_number(jacobian(q + dq * (limits.probe_rad / n))) > c
    span = limits.hard_stop - limits.lower
    if towards:
        if c >= limits.hard_stop:
            return 0.0, _HALT, c
        return 1.0 - (c - limits.lower) / span, _DEC, c
    m = limits.leaving_multiplier
    if m is None:
        return 1.0, _OK, c
    s = min(max(1.0 - (c - limits.lower) / (span * m), 0.0), 1.0)
    return s, (_LEAVE if s < 1.0 else _OK), c


class SingularityMonitor:
    """The singularity rule for a batch of robots: ``scale(q (B, n), twist (B, 6)) -> (scale (B,), status (B,))``.

    ``jacobian(q) -> (6, n)`` maps joint rates to the commanded twist's frame (:func:`camera_jacobian` for an eye-in-
    hand camera). The last condition numbers are kept in :attr:`last_condition`."""

    def __init__(self, jacobian: JacobianFn, limits: SingularityLimits | None = None) -> None:
        if not callable(jacobian):
            raise InvalidParameterError("jacobian must be a callable q -> J (6, n)")
        self.jacobian = jacobian
        self.limits = limits or SingularityLimits()
        self.last_condition = np.zeros(0)

    def scale(self, q: np.ndarray, twist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tw = np.asarray(twist, float).reshape(-1, 6)
        B = tw.shape[0]
        qq = np.asarray(q, float)
        qq = np.broadcast_to(qq.reshape(-1, qq.shape[-1]), (B, qq.shape[-1]))
        scale, status, cond = np.ones(B), np.full(B, _OK), np.zeros(B)
        for b in range(B):
            scale[b], status[b], cond[b] = singularity_scale(self.limits, self.jacobian, qq[b], tw[b])
        self.last_condition = cond
        return scale, status


def camera_jacobian(chain: Any, cam_in_flange: Any) -> JacobianFn:
    """``q -> J_c`` (6 x n): the camera twist ``[v_c; w_c]`` in the camera frame per joint rate, from any chain
    with ``tool_constants(pose)`` and ``kinematics(q, tool) -> (pose, J_base)``
    (:class:`~harvest_servo.robots.chain.KinematicChain`): ``J_c = diag(R^T, R^T) J_base`` with ``R`` the camera's
    rotation in the base frame and ``J_base`` the geometric Jacobian of the camera origin."""
    tool = chain.tool_constants(cam_in_flange)

    def jac(q: np.ndarray) -> np.ndarray:
        pose, J = chain.kinematics(q, tool)
        Rt = np.asarray(pose.R, float).T
        return np.vstack([Rt @ J[:3], Rt @ J[3:]])

    return jac
