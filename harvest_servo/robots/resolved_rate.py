"""Resolved-rate differential inverse kinematics for redundant serial chains, and a pose IK built on it.

Conventions
-----------
* The desired tool twist is a 6-vector ``[v; w]`` (linear first) EXPRESSED IN THE BASE FRAME: ``v`` (m/s) is
  the velocity of the tool-frame origin, ``w`` (rad/s) the angular velocity of the tool frame. This matches
  :func:`harvest_servo.robots.chain.geometric_jacobian`.
* Joint rates ``qdot`` in rad/s (m/s for prismatic joints); the controller period ``dt`` in s.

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
from scipy.linalg.lapack import dgesdd as _dgesdd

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
from harvest_servo.robots.chain import KinematicChain, ToolConstants


def damping_factor(sigma_min: float, damping_max: float, threshold: float) -> float:
    """Adaptive damping ``lambda`` (same units as the singular values) from the smallest singular value.

    ``lambda^2 = damping_max^2 (1 - (sigma_min/threshold)^2)`` for ``sigma_min < threshold``, else 0.
    """
    if threshold <= 0.0 or sigma_min >= threshold:
        return 0.0
    r = sigma_min / threshold
    return damping_max * math.sqrt(max(0.0, 1.0 - r * r))


def svd_reduced(J: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reduced SVD ``J = U diag(S) Vt`` of a non-empty ``J`` (m x k): LAPACK ``dgesdd`` called directly (the
    ``numpy.linalg.svd`` wrapper costs more than the decomposition of a 6 x 7 matrix), ``numpy`` as fallback."""
    u, s, vt, info = _dgesdd(J, 1, 0)  # compute_uv=1, full_matrices=0 (positional: f2py keywords are slow)
    if info != 0:
        u, s, vt = np.linalg.svd(J, full_matrices=False)
    return u, s, vt


def _damped_pinv(U: np.ndarray, S: np.ndarray, Vt: np.ndarray, lam: float) -> np.ndarray:
    """``V diag(s_i / (s_i^2 + lambda^2)) U^T`` (a zero weight where ``s_i^2 + lambda^2`` underflows)."""
    denom = S * S + lam * lam
    if float(denom[-1]) > 1e-300:  # S is sorted: the last denominator is the smallest
        inv = S / denom
    else:
        inv = np.divide(S, denom, out=np.zeros_like(S), where=denom > 1e-300)
    return (Vt.T * inv) @ U.T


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
    U, S, Vt = svd_reduced(J)
    s_min = float(S[-1])
    lam = damping_factor(s_min, damping_max, threshold)
    return _damped_pinv(U, S, Vt, lam), s_min, lam, S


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

    @classmethod
    def _make(cls, qdot: np.ndarray, qdot_null: np.ndarray, twist_desired: np.ndarray, twist_achieved: np.ndarray,
              velocity_scale: float, velocity_limited: bool, at_position_limit: bool,
              saturated_joints: tuple[int, ...], near_singular: bool, manipulability: float, sigma_min: float,
              damping: float) -> ResolvedRateResult:
        """The record from positional fields, without the frozen-dataclass ``__init__`` (a few us on the arm tick:
        it sets each field through ``object.__setattr__``); the fields are stored exactly as ``__init__`` would."""
        r = object.__new__(cls)
        r.__dict__.update(qdot=qdot, qdot_null=qdot_null, twist_desired=twist_desired, twist_achieved=twist_achieved,
                          velocity_scale=velocity_scale, velocity_limited=velocity_limited,
                          at_position_limit=at_position_limit, saturated_joints=saturated_joints,
                          near_singular=near_singular, manipulability=manipulability, sigma_min=sigma_min,
                          damping=damping)
        return r


class ResolvedRateSolver:
    """Resolved-rate (velocity) IK of ``chain`` for the tool frame ``tool`` (pose in the flange frame).

    Stateless apart from its settings, which are fixed at construction (``chain``, ``tool``, ``config`` and
    ``posture`` are read-only); :meth:`solve` is a pure function of ``(q, twist, dt)``.

    Implementation (the arm tick): one pass of the chain loop (:meth:`KinematicChain.frames`) gives the
    Jacobian; ONE reduced SVD of it gives the singular values (``sigma_min``, manipulability) and the damped
    pseudo-inverse of the unsaturated first pass; the per-joint bookkeeping (bounds, excess, clipping, velocity
    scaling) runs on Python floats. Only when a joint has to be saturated are the reduced Jacobians decomposed
    again (step 3 of the module doc). Every operation that feeds ``qdot`` is the one of the straightforward array
    formulation (same operands, order and BLAS/LAPACK routines), so the results are identical to it bit for bit;
    ``sigma_min`` and ``manipulability`` come from that single SVD (equal to rounding).
    """

    def __init__(self, chain: KinematicChain, tool: SE3 | None = None, config: ResolvedRateConfig | None = None):
        self._chain = chain
        self._tool = SE3.identity() if tool is None else SE3.checked(tool.R, tool.t, name="tool")
        self._config = ResolvedRateConfig() if config is None else config
        if self._config.posture is None:
            posture = chain.q_home.copy()
        else:
            posture = chain.check_limits(self._config.posture, "config.posture").copy()
        posture.setflags(write=False)
        self._posture = posture
        span = chain.q_max - chain.q_min
        m = self._config.position_margin
        if np.any(2.0 * m >= span):
            raise InvalidParameterError(
                f"position_margin = {m:g} rad is outside the valid range "
                f"[0, {0.5 * float(np.min(span)):g}) (half the narrowest joint range)"
            )
        # constants of the hot path
        self._tool_c = chain.tool_constants(self._tool)
        self._lo_lim = chain.q_min + m
        self._hi_lim = chain.q_max - m
        self._lo_lim_l = self._lo_lim.tolist()
        self._hi_lim_l = self._hi_lim.tolist()
        self._qdot_max_l = chain.qdot_max.tolist()
        self._eye = np.eye(chain.n)

    @property
    def chain(self) -> KinematicChain:
        """The arm."""
        return self._chain

    @property
    def tool(self) -> SE3:
        """Pose of the controlled tool frame in the flange frame."""
        return self._tool

    @property
    def config(self) -> ResolvedRateConfig:
        """The solver settings."""
        return self._config

    @property
    def posture(self) -> np.ndarray:
        """Null-space posture target (rad / m), read-only."""
        return self._posture

    def position_bounds(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint-rate bounds ``(lo, hi)`` (rad/s) keeping ``q + qdot dt`` inside the margin-shrunk limits.

        Always ``lo <= 0 <= hi``: a joint inside the margin (or beyond a limit) may only move back.
        """
        lo = np.minimum(0.0, (self._lo_lim - q) / dt)
        hi = np.maximum(0.0, (self._hi_lim - q) / dt)
        return lo, hi

    @property
    def tool_constants(self) -> ToolConstants:
        """The tool frame prepared for the chain loop (:meth:`KinematicChain.tool_constants`)."""
        return self._tool_c

    def tool_kinematics(self, q: object) -> tuple[SE3, np.ndarray]:
        """Pose of the tool frame in the base frame and the tool Jacobian (6 x n, base frame) at ``q``."""
        return self._chain.kinematics(q, self._tool_c)

    def solve(self, q: object, twist: object, dt: float) -> ResolvedRateResult:
        """Joint rates realising the base-frame tool twist ``[v; w]`` over the period ``dt`` (s)."""
        chain = self._chain
        qq, qs = chain.validate_q_floats(q)
        return self._solve(qq, qs, twist, dt, chain.jacobian_from_frames(chain.frames(qs), self._tool_c))

    def solve_with_jacobian(self, q: object, twist: object, dt: float, jacobian: np.ndarray) -> ResolvedRateResult:
        """:meth:`solve` with the tool Jacobian at ``q`` already computed by the caller.

        ``jacobian`` must be ``geometric_jacobian(chain, q, tool)`` (6 x n, base frame; e.g. from
        :meth:`tool_kinematics` or :meth:`KinematicChain.jacobian_from_frames` with :attr:`tool_constants`); it is
        not recomputed or checked. This lets a caller that also needs the tool pose run the chain loop once.
        """
        qq, qs = self._chain.validate_q_floats(q)
        return self._solve(qq, qs, twist, dt, jacobian)

    def _twist(self, twist: object) -> np.ndarray:
        xd = np.asarray(twist, dtype=float)
        if xd.shape == (6,):
            xl = xd.tolist()
            if all(map(math.isfinite, xl)) and max(map(abs, xl)) <= MAX_TWIST:
                return xd
        xd = require_finite_array("twist", twist, (6,))
        i = int(np.argmax(np.abs(xd)))
        raise InvalidParameterError(
            f"twist[{i}] = {xd[i]:g} is outside the valid range [-{MAX_TWIST:g}, {MAX_TWIST:g}] (m/s or rad/s)"
        )

    def _solve(self, qq: np.ndarray, qs: list[float], twist: object, dt: float, J: np.ndarray
               ) -> ResolvedRateResult:
        cfg = self._config
        xd = self._twist(twist)
        if not (type(dt) is float and 0.0 < dt < math.inf):
            dt = require_positive("dt", dt)
        U, S, Vt = svd_reduced(J)
        Sl = S.tolist()
        s_min = Sl[-1]
        sigma_min_full = s_min if len(Sl) >= 6 else 0.0
        z = self._posture - qq
        if cfg.posture_gain != 1.0:  # (1.0 * x is x: the multiply is skipped for the default gain)
            z = cfg.posture_gain * z

        # first pass, no joint saturated: the full Jacobian and its SVD (the weights s / (s^2 + lambda^2) as in
        # _damped_pinv, on floats)
        lam = damping_factor(s_min, cfg.damping_max, cfg.singular_threshold)
        l2 = lam * lam
        inv = np.array([x / (x * x + l2) if x * x + l2 > 1e-300 else 0.0 for x in Sl], float)
        J_pinv = np.dot(Vt.T * inv, U.T)
        if cfg.null_projector == "dls":
            N = self._eye - np.dot(J_pinv, J)
        else:
            N = null_projector(J, J_pinv, cfg.null_projector)
        qdot_null = np.dot(N, z)
        qdot = np.dot(J_pinv, xd) + qdot_null

        # position-derived bounds (position_bounds on floats), whether any joint exceeds them by more than tol and,
        # for the common case that none needs saturating, the clipped rates and max_i |qdot_i| / qdot_max_i
        qdm = self._qdot_max_l
        tol = 1e-12 / dt
        lo_l: list[float] = []
        hi_l: list[float] = []
        qc: list[float] = []
        ratio = 0.0
        over = False
        for x, qi, bl, bh, m in zip(qdot.tolist(), qs, self._lo_lim_l, self._hi_lim_l, qdm, strict=True):
            lo = (bl - qi) / dt
            lo = lo if lo < 0.0 else 0.0
            hi = (bh - qi) / dt
            hi = hi if hi > 0.0 else 0.0
            lo_l.append(lo)
            hi_l.append(hi)
            if x - hi > tol or lo - x > tol:
                over = True
            x = lo if x < lo else (hi if x > hi else x)
            qc.append(x)
            r = abs(x) / m
            if r > ratio:
                ratio = r
        saturated: tuple[int, ...] = ()
        if over:
            # the worst joint is the one of largest excess / qdot_max; it is saturated if its excess exceeds tol
            lo_a, hi_a = np.array(lo_l, float), np.array(hi_l, float)
            excess = np.maximum(qdot - hi_a, lo_a - qdot)
            worst = int(np.argmax(excess / self._chain.qdot_max))
            if excess[worst] > tol:
                qd, lam, saturated = self._saturate(J, xd, z, lo_a, hi_a, tol, worst, qdot, lam)
                qc = [lo if x < lo else (hi if x > hi else x) for x, lo, hi in zip(qd, lo_l, hi_l, strict=True)]
                ratio = max([abs(x) / m for x, m in zip(qc, qdm, strict=True)])

        # uniform velocity scaling (direction preserving)
        if ratio <= 1.0:
            scale = 1.0
            qdot = np.array(qc, float)  # ratio <= 1 implies |qdot_i| <= qdot_max_i: nothing to clip
        else:
            scale = 1.0 / ratio
            # guard the last ulp so the command is strictly inside the velocity box
            qdot = np.array([min(max(x * scale, -m), m) for x, m in zip(qc, qdm, strict=True)], float)
        return ResolvedRateResult._make(
            qdot, qdot_null, xd.copy(), np.dot(J, qdot), scale, scale < 1.0, bool(saturated), saturated,
            sigma_min_full < cfg.singular_threshold, math.prod(Sl), sigma_min_full, lam,
        )

    def _saturate(self, J: np.ndarray, xd: np.ndarray, z: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float,
                  worst: int, qdot: np.ndarray, lam: float) -> tuple[list[float], float, tuple[int, ...]]:
        """Saturation in the null space (module doc, step 3) after the first pass found joint ``worst`` over its
        bound: fix the worst violating joint at its bound, re-solve the task with the remaining joints, repeat.

        Returns the joint rates (before the final clip), the damping of the last solve and the saturated joints.
        """
        cfg, qdot_max = self._config, self._chain.qdot_max
        n = J.shape[1]
        sat = np.zeros(n, dtype=bool)
        qdot_sat = np.zeros(n)
        sat[worst] = True
        qdot_sat[worst] = min(max(qdot[worst], lo[worst]), hi[worst])
        for _ in range(n):
            free = ~sat
            if not np.any(free):
                qdot = qdot_sat.copy()
                break
            Jf = J[:, free]
            Jf_pinv, _, lam, _ = dls_pseudoinverse(Jf, cfg.damping_max, cfg.singular_threshold)
            residual = xd - J[:, sat] @ qdot_sat[sat]
            Nf = null_projector(Jf, Jf_pinv, cfg.null_projector)
            null_f = Nf @ z[free]
            qdot = qdot_sat.copy()
            qdot[free] = Jf_pinv @ residual + null_f
            excess = np.maximum(qdot - hi, lo - qdot)
            excess[sat] = 0.0
            worst = int(np.argmax(excess / qdot_max))
            if excess[worst] <= tol:
                break
            sat[worst] = True
            qdot_sat[worst] = min(max(qdot[worst], lo[worst]), hi[worst])
        return qdot.tolist(), lam, tuple(int(i) for i in np.nonzero(sat)[0])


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
    chain: KinematicChain,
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
        e = pose_error(chain.tool_pose(chain.frames(q.tolist()), solver.tool_constants), target)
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
