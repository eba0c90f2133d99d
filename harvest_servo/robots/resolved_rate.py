"""Resolved-rate differential inverse kinematics for redundant serial chains, and a pose IK built on it.

Conventions
-----------
* The desired tool twist is a 6-vector ``[v; w]`` (linear first) EXPRESSED IN THE BASE FRAME: ``v`` (m/s) is
  the velocity of the tool-frame origin, ``w`` (rad/s) the angular velocity of the tool frame. This matches
  :func:`harvest_servo.robots.dh.geometric_jacobian`.
* Joint rates ``qdot`` in rad/s; the controller period ``dt`` in s.

Method (one call of :meth:`ResolvedRateSolver.solve`)
-----------------------------------------------------
1. Damped least squares (DLS): ``J# = V diag(s_i / (s_i^2 + lambda^2)) U^T`` with the damping adapted on the
   smallest singular value ``s_min`` (Nakamura & Hanafusa 1986; Chiaverini 1997):
   ``lambda^2 = lambda_max^2 (1 - (s_min / eps)^2)`` if ``s_min < eps`` else ``0`` (exact pseudo-inverse away
   from singularities, bounded joint rates at them).
2. Null-space posture task: ``qdot = J# xdot + (I - J# J) k_p (q_posture - q)``; it pulls the redundant joint(s)
   toward the home posture without disturbing the tool twist (exactly, when ``lambda = 0``).
3. Joint position limits as velocity bounds: ``q + qdot dt`` must stay in ``[q_min + m, q_max - m]``
   (``m`` = margin; a joint already inside the margin may only move away from its limit). Bounds are enforced
   by saturation in the null space (Flacco, De Luca & Khatib 2012, simplified): the worst violating joint is fixed
   at its bound, removed from the Jacobian, and the task is re-solved with the remaining joints.
4. Joint velocity limits by uniform scaling ``qdot <- s qdot``, ``s = min(1, min_i qdot_max_i / |qdot_i|)``:
   the direction of ``qdot`` (hence of the achieved tool twist) is preserved. Scaling toward zero keeps the
   position bounds satisfied because ``qdot = 0`` is always inside them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from harvest_servo.errors import (
    InvalidGainError,
    InvalidParameterError,
    UnreachableTargetError,
    require_finite_array,
    require_option,
    require_positive,
    require_range,
)
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import log_so3
from harvest_servo.robots.dh import DHChain, forward_kinematics, geometric_jacobian


def damping_factor(sigma_min: float, damping_max: float, threshold: float) -> float:
    """Adaptive damping ``lambda`` (same units as the singular values) from the smallest singular value.

    ``lambda^2 = damping_max^2 (1 - (sigma_min/threshold)^2)`` for ``sigma_min < threshold``, else 0.
    """
    if threshold <= 0.0 or sigma_min >= threshold:
        return 0.0
    r = sigma_min / threshold
    return damping_max * math.sqrt(max(0.0, 1.0 - r * r))


def dls_pseudoinverse(J: np.ndarray, damping_max: float, threshold: float
                      ) -> tuple[np.ndarray, float, float, np.ndarray]:
    """Damped pseudo-inverse of ``J`` (m x k) with adaptive damping.

    Returns ``(J_pinv (k x m), sigma_min, lambda, singular values)``. ``sigma_min`` is the smallest of the
    ``min(m, k)`` singular values (0 for an empty Jacobian).
    """
    J = np.asarray(J, float)
    m, k = J.shape
    if k == 0:
        return np.zeros((0, m)), 0.0, damping_max, np.zeros(0)
    U, S, Vt = np.linalg.svd(J, full_matrices=False)
    s_min = float(S[-1])
    lam = damping_factor(s_min, damping_max, threshold)
    denom = S * S + lam * lam
    inv = np.divide(S, denom, out=np.zeros_like(S), where=denom > 1e-300)
    return (Vt.T * inv) @ U.T, s_min, lam, S


NULL_PROJECTORS = ("dls", "exact")
#: Largest accepted twist component (m/s or rad/s); beyond it the arithmetic could overflow to inf/NaN.
MAX_TWIST = 1e6


def null_projector(J: np.ndarray, J_pinv: np.ndarray, kind: str = "dls") -> np.ndarray:
    """Null-space projector (k x k) of ``J`` (m x k).

    ``"dls"``: ``I - J# J`` with the damped pseudo-inverse (symmetric positive semi-definite; equals the exact
    projector when the damping is zero, but near a singularity it lets part of the secondary task through).
    ``"exact"``: ``V0 V0^T`` onto the numerical kernel of ``J`` (singular values below ``1e-10 s_max``), which
    never disturbs the task.
    """
    k = J.shape[1]
    if kind == "dls":
        return np.eye(k) - J_pinv @ J
    require_option("null_projector", kind, NULL_PROJECTORS)
    if k == 0:
        return np.zeros((0, 0))
    _, S, Vt = np.linalg.svd(J, full_matrices=True)
    rank = int(np.sum(S > 1e-10 * max(float(S[0]), 1e-300)))
    V0 = Vt[rank:].T
    return V0 @ V0.T


@dataclass(frozen=True)
class ResolvedRateConfig:
    """Settings of the resolved-rate solver.

    Attributes:
        damping_max: ``lambda_max`` of the adaptive DLS, >= 0 (units of the Jacobian's singular values).
        singular_threshold: ``eps``: damping starts when the smallest singular value drops below it, >= 0.
            The result is flagged ``near_singular`` below this value.
        posture_gain: null-space posture gain ``k_p`` (1/s), >= 0; 0 disables the posture task.
        position_margin: margin ``m`` (rad) kept from each joint position limit, >= 0.
        posture: posture target (rad, shape (n,)); None means the chain's ``q_home``.
        null_projector: ``"dls"`` (``I - J# J``, default) or ``"exact"`` (kernel of ``J``), see
            :func:`null_projector`.
    """

    damping_max: float = 0.05
    singular_threshold: float = 0.04
    posture_gain: float = 1.0
    position_margin: float = 0.0
    posture: np.ndarray | None = field(default=None)
    null_projector: str = "dls"

    def __post_init__(self) -> None:
        require_option("null_projector", self.null_projector, NULL_PROJECTORS)
        require_range("damping_max", self.damping_max, 0.0, math.inf, hi_open=True, error=InvalidGainError)
        require_range("singular_threshold", self.singular_threshold, 0.0, math.inf, hi_open=True,
                      error=InvalidGainError)
        require_range("posture_gain", self.posture_gain, 0.0, math.inf, hi_open=True, error=InvalidGainError)
        require_range("position_margin", self.position_margin, 0.0, math.inf, hi_open=True)


@dataclass(frozen=True)
class ResolvedRateResult:
    """Output of one resolved-rate step.

    Attributes:
        qdot: commanded joint rates (rad/s), finite, inside the velocity and position-derived bounds.
        qdot_null: the null-space posture contribution before limiting (rad/s); ``J @ qdot_null ~ 0``.
        twist_desired: requested tool twist ``[v; w]`` in the base frame.
        twist_achieved: ``J(q) @ qdot``, the tool twist the command produces (base frame).
        velocity_scale: uniform scale applied for the velocity limits, in (0, 1].
        velocity_limited: True if ``velocity_scale < 1``.
        at_position_limit: True if any joint was saturated at a position-derived bound.
        saturated_joints: indices of the joints saturated at a position bound.
        near_singular: True if the smallest singular value of ``J`` is below ``singular_threshold``.
        manipulability: ``sqrt(det(J J^T))``.
        sigma_min: smallest singular value of the full Jacobian.
        damping: DLS damping ``lambda`` used in the final (possibly reduced) solve.
    """

    qdot: np.ndarray
    qdot_null: np.ndarray
    twist_desired: np.ndarray
    twist_achieved: np.ndarray
    velocity_scale: float
    velocity_limited: bool
    at_position_limit: bool
    saturated_joints: tuple[int, ...]
    near_singular: bool
    manipulability: float
    sigma_min: float
    damping: float

    @property
    def twist_error(self) -> np.ndarray:
        """``twist_desired - twist_achieved`` (base frame)."""
        return self.twist_desired - self.twist_achieved


class ResolvedRateSolver:
    """Resolved-rate (velocity) IK of ``chain`` for the tool frame ``tool`` (pose in the flange frame).

    Stateless apart from its settings; :meth:`solve` is a pure function of ``(q, twist, dt)``.
    """

    def __init__(self, chain: DHChain, tool: SE3 | None = None, config: ResolvedRateConfig | None = None):
        self.chain = chain
        self.tool = SE3.identity() if tool is None else SE3.checked(tool.R, tool.t, name="tool")
        self.config = ResolvedRateConfig() if config is None else config
        if self.config.posture is None:
            self.posture = chain.q_home.copy()
        else:
            self.posture = chain.check_limits(self.config.posture, "config.posture")
        span = chain.q_max - chain.q_min
        if np.any(2.0 * self.config.position_margin >= span):
            raise InvalidParameterError(
                f"position_margin = {self.config.position_margin:g} rad is outside the valid range "
                f"[0, {0.5 * float(np.min(span)):g}) (half the narrowest joint range)"
            )

    def position_bounds(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint-rate bounds ``(lo, hi)`` (rad/s) keeping ``q + qdot dt`` inside the margin-shrunk limits.

        Always ``lo <= 0 <= hi``: a joint inside the margin (or beyond a limit) may only move back.
        """
        m = self.config.position_margin
        lo = np.minimum(0.0, (self.chain.q_min + m - q) / dt)
        hi = np.maximum(0.0, (self.chain.q_max - m - q) / dt)
        return lo, hi

    def solve(self, q: object, twist: object, dt: float) -> ResolvedRateResult:
        """Joint rates realising the base-frame tool twist ``[v; w]`` over the period ``dt`` (s)."""
        chain, cfg = self.chain, self.config
        qq = chain.validate_q(q)
        xd = require_finite_array("twist", twist, (6,))
        if np.any(np.abs(xd) > MAX_TWIST):
            i = int(np.argmax(np.abs(xd)))
            raise InvalidParameterError(
                f"twist[{i}] = {xd[i]:g} is outside the valid range [-{MAX_TWIST:g}, {MAX_TWIST:g}] (m/s or rad/s)"
            )
        dt = require_positive("dt", dt)
        n = chain.n
        J = geometric_jacobian(chain, qq, self.tool)
        S_full = np.linalg.svd(J, compute_uv=False)
        sigma_min_full = float(S_full[-1]) if S_full.size >= 6 else 0.0
        z = cfg.posture_gain * (self.posture - qq)
        lo, hi = self.position_bounds(qq, dt)

        sat = np.zeros(n, dtype=bool)
        qdot_sat = np.zeros(n)
        qdot_null = np.zeros(n)
        lam = 0.0
        tol = 1e-12 / dt
        qdot = np.zeros(n)
        for _ in range(n + 1):
            free = ~sat
            if not np.any(free):
                qdot = qdot_sat.copy()
                break
            Jf = J[:, free]
            Jf_pinv, _, lam, _ = dls_pseudoinverse(Jf, cfg.damping_max, cfg.singular_threshold)
            residual = xd - J[:, sat] @ qdot_sat[sat]
            Nf = null_projector(Jf, Jf_pinv, cfg.null_projector)
            null_f = Nf @ z[free]
            if not np.any(sat):
                qdot_null = null_f.copy()
            qdot = qdot_sat.copy()
            qdot[free] = Jf_pinv @ residual + null_f
            excess = np.maximum(qdot - hi, lo - qdot)
            excess[sat] = 0.0
            worst = int(np.argmax(excess / chain.qdot_max))
            if excess[worst] <= tol:
                break
            sat[worst] = True
            qdot_sat[worst] = min(max(qdot[worst], lo[worst]), hi[worst])
        qdot = np.clip(qdot, lo, hi)

        ratio = np.max(np.abs(qdot) / chain.qdot_max)
        scale = 1.0 if ratio <= 1.0 else float(1.0 / ratio)
        qdot = qdot * scale
        # guard the last ulp so the command is strictly inside the velocity box
        qdot = np.clip(qdot, -chain.qdot_max, chain.qdot_max)
        return ResolvedRateResult(
            qdot=qdot,
            qdot_null=qdot_null,
            twist_desired=xd.copy(),
            twist_achieved=J @ qdot,
            velocity_scale=scale,
            velocity_limited=scale < 1.0,
            at_position_limit=bool(np.any(sat)),
            saturated_joints=tuple(int(i) for i in np.nonzero(sat)[0]),
            near_singular=sigma_min_full < cfg.singular_threshold,
            manipulability=float(np.prod(S_full)),
            sigma_min=sigma_min_full,
            damping=lam,
        )


@dataclass(frozen=True)
class IKSolution:
    """Result of :func:`solve_pose`.

    Attributes:
        q: joint configuration (rad), inside the position limits.
        position_error: ``|p_target - p(q)|`` (m) of the tool origin.
        rotation_error: angle (rad) of ``R_target R(q)^T``.
        iterations: DLS iterations used (over all restarts).
        restarts: number of restarts from other seeds that were needed (0 = converged from ``q0``).
    """

    q: np.ndarray
    position_error: float
    rotation_error: float
    iterations: int
    restarts: int


def pose_error(current: SE3, target: SE3) -> np.ndarray:
    """Base-frame error twist ``[p_t - p; log(R_t R^T)]`` taking ``current`` to ``target`` (m, rad)."""
    return np.concatenate([target.t - current.t, log_so3(target.R @ current.R.T)])


def solve_pose(
    chain: DHChain,
    target_pose: SE3,
    q0: object | None = None,
    tool: SE3 | None = None,
    *,
    position_tol: float = 1e-6,
    rotation_tol: float = 1e-5,
    max_iterations: int = 100,
    restarts: int = 10,
    max_step: float = 0.3,
    config: ResolvedRateConfig | None = None,
    seed: int = 0,
    finish_below: float = 1e-2,
) -> IKSolution:
    """Joint configuration placing the tool frame at ``target_pose`` (both in the base frame).

    Iterates the resolved-rate solver with a unit period: ``q <- q + solve(q, e, dt=1 s).qdot`` where
    ``e = [p_t - p; log(R_t R^T)]`` is the base-frame pose error, so each step is the same adaptive DLS with the
    null-space posture task and the joint-limit saturation (``q`` never leaves the limits); each step is further
    limited to ``max_step`` rad per joint. ``config`` defaults to a light adaptive damping (``lambda_max = 0.02``
    below ``s_min = 0.01``, so convergence stays quadratic except very close to a singularity), the exact null
    projector and a weak posture gain (0.05 per iteration); once ``|e_p| + 0.1 |e_w| < finish_below`` the posture
    task is switched off so the last iterations are plain (quadratically converging) Gauss-Newton steps.
    Starts from ``q0`` (default ``chain.q_home``); if that does not converge, restarts from up to ``restarts``
    random configurations inside the limits (deterministic given ``seed``).

    Raises:
        UnreachableTargetError: no start converged to ``position_tol`` (m) and ``rotation_tol`` (rad).
        InvalidParameterError: bad ``target_pose``, ``q0`` (outside the limits) or settings.
    """
    target = SE3.checked(target_pose.R, target_pose.t, name="target_pose")
    q_start = chain.q_home.copy() if q0 is None else chain.check_limits(q0, "q0", tol=1e-12)
    require_positive("position_tol", position_tol)
    require_positive("rotation_tol", rotation_tol)
    require_range("max_iterations", max_iterations, 1, math.inf)
    require_range("restarts", restarts, 0, math.inf)
    require_positive("max_step", max_step)
    if config is None:
        cfg = ResolvedRateConfig(damping_max=0.02, singular_threshold=0.01, posture_gain=0.05,
                                 null_projector="exact")
    else:
        cfg = config
    solver = ResolvedRateSolver(chain, tool, cfg)
    # Final (Newton) phase without the posture task: self-motion would keep re-creating second-order errors.
    finisher = ResolvedRateSolver(chain, tool, replace(cfg, posture_gain=0.0))

    def errors(q: np.ndarray) -> tuple[np.ndarray, float, float]:
        e = pose_error(forward_kinematics(chain, q, solver.tool), target)
        return e, float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))

    rng = np.random.default_rng(seed)
    best_ep, best_er = math.inf, math.inf
    total_iter = 0
    for attempt in range(int(restarts) + 1):
        q = chain.clamp(q_start if attempt == 0 else rng.uniform(chain.q_min, chain.q_max))
        for it in range(int(max_iterations) + 1):
            e, ep, er = errors(q)
            if ep + 0.1 * er < best_ep + 0.1 * best_er:
                best_ep, best_er = ep, er
            if ep <= position_tol and er <= rotation_tol:
                return IKSolution(q=q, position_error=ep, rotation_error=er, iterations=total_iter,
                                  restarts=attempt)
            if it == max_iterations:
                break
            total_iter += 1
            phase = finisher if ep + 0.1 * er < finish_below else solver
            dq = phase.solve(q, e, 1.0).qdot
            big = float(np.max(np.abs(dq)))
            if big > max_step:
                dq = dq * (max_step / big)
            q = chain.clamp(q + dq)
    raise UnreachableTargetError(
        f"target_pose (t = {np.round(target.t, 4).tolist()} m) is not reachable by {chain.name}: best position "
        f"error {best_ep:.3g} m (valid range [0, {position_tol:g}]) and rotation error {best_er:.3g} rad "
        f"(valid range [0, {rotation_tol:g}]) after {int(restarts) + 1} starts"
    )
