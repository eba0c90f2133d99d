"""Classic eye-in-hand point-feature IBVS with ViSP's conventions (``vpServo::EYEINHAND_CAMERA``).

The law (ViSP ``vpServo::computeControlLaw()``, tutorial-ibvs; Chaumette & Hutchinson 2006, eq. (5))::

    e  = s - s*                       (normalized point features, ViSP's vpFeaturePoint order x1, y1, x2, ...)
    e1 = L^+ e                        (L^+: SVD pseudo-inverse, singular values <= 1e-6 sigma_max dropped)
    v  = -lambda(||e1||_inf) * e1     (camera twist [v_x, v_y, v_z, w_x, w_y, w_z], camera frame, m/s and rad/s)

with ``L`` the stacked point interaction matrix (:mod:`harvest_servo.control.point_features`) taken, as
``vpServo::setInteractionMatrixType``:

* ``CURRENT``: from the current features and the current depths (``L = L(s, Z)``), recomputed every step;
* ``DESIRED``: from the desired features and depths (``L = L(s*, Z*)``), computed once;
* ``MEAN``: ``L = (L(s, Z) + L(s*, Z*)) / 2`` (ViSP: ``L = (L + Lstar) / 2``).

Sign convention: with ``ds/dt = L v`` the closed loop is ``de/dt = -lambda e`` (exponential decrease); ``v`` is the
body twist of the camera, the one ``vpSimulatorCamera::setVelocity(vpRobot::CAMERA_FRAME, v)`` integrates as
``wMc <- wMc exp(v dt)`` (:class:`harvest_servo.worlds.simulator_camera.SimulatorCamera`). The gain is constant or
ViSP's ``vpAdaptiveGain`` evaluated on ``||e1||_inf`` (:mod:`harvest_servo.control.adaptive_gain`). Optionally the
continuous sequencing of ``vpServo::computeControlLaw(t)`` (Mansard & Chaumette 2007, eq. (17))::

    v = -lambda e1 + lambda e1(0) exp(-mu t)

Fast path. For full-column-rank ``L`` the pseudo-inverse is ``(L^T L)^{-1} L^T``, so ``e1`` is the solution of the
6x6 normal equations, solved by LAPACK's Cholesky ``dposv`` (about 1 us, against tens of us for an SVD). ``L`` itself
and ``e`` are one batched matrix product: every entry of a point's two rows of ``[L | e]`` is a polynomial of degree
2 in ``q = (x, y, 1, 1/Z)``, so they are ``(q q^T).ravel() @ C_i`` with constant ``(16, 14)`` matrices ``C_i`` (built
from ``s*``), and ``[L^T L | L^T e] = L^T [L | e]`` is one more product. When Cholesky fails or its pivots show an
ill-conditioned ``L`` (smallest/largest diagonal entry of the factor below ``1e-3``, which proves ``cond(L) > 1e3``)
the step falls back to ViSP's truncated-SVD pseudo-inverse. The command equals ViSP's up to rounding (on the fast
path a relative error of order ``cond(L)^2 * 1e-16``; ``cond(L)`` stays within 100-130 along tutorial-ibvs-4pts and the
tests compare both paths to 1e-9); a rank-deficient ``L`` gives ViSP's minimum-norm command and the status
``RANK_DEFICIENT``.

Degenerate input (a NaN or inf coordinate, a depth ``Z <= 1e-6`` m, ViSP's own limit) gives a zero command and an
explicit status, never a NaN command.
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import numpy as np
from scipy.linalg import lapack

from harvest_servo.control.adaptive_gain import AdaptiveGain, as_gain
from harvest_servo.control.point_features import (
    VISP_MIN_DEPTH_M,
    feature_vector,
    interaction_matrix,
    project_points,
)
from harvest_servo.errors import ConfigurationError, InvalidGainError, InvalidParameterError, require_range

#: ViSP's default pseudo-inverse threshold (vpServo::m_pseudo_inverse_threshold): singular values <= 1e-6 sigma_max
#: are treated as zero.
VISP_PINV_THRESHOLD = 1e-6
#: vpServo's default mu of the continuous sequencing (vpServo::mu).
VISP_DEFAULT_MU = 4.0
_PIVOT_RATIO_MIN = 1e-3
_DBL_EPSILON = float(np.finfo(float).eps)


class InteractionType(enum.StrEnum):
    """``vpServo::vpServoIteractionMatrixType`` (USER_DEFINED aside)."""

    CURRENT = "current"
    DESIRED = "desired"
    MEAN = "mean"


class ServoStatus(enum.StrEnum):
    """Outcome of one control step."""

    OK = "ok"
    #: L had rank < 6 (e.g. fewer than 3 points, or points on a critical configuration): the command is ViSP's
    #: minimum-norm one from the truncated pseudo-inverse, still applied by ViSP.
    RANK_DEFICIENT = "rank_deficient"
    #: a coordinate was NaN or infinite: zero command.
    NON_FINITE_INPUT = "non_finite_input"
    #: a point had Z <= 1e-6 m (behind or on the camera plane): zero command.
    INVALID_DEPTH = "invalid_depth"

    @property
    def commanded(self) -> bool:
        """True when the step computed a command from the features (False: the command is zero)."""
        return self in (ServoStatus.OK, ServoStatus.RANK_DEFICIENT)


class IbvsStep(NamedTuple):
    """One IBVS step. ``v``: camera twist ``[v, w]`` (6,), camera frame, m/s and rad/s; ``e = s - s*`` (2N,);
    ``error_sq = ||e||^2`` (ViSP's ``getError().sumSquare()``; ``inf`` when the input was unusable); ``status``;
    ``gain``: the lambda applied (1/s). A NamedTuple: cheap to build in a fast loop, and unpackable."""

    v: np.ndarray
    e: np.ndarray
    error_sq: float
    status: ServoStatus
    gain: float


def pseudo_inverse(L: object, threshold: float = VISP_PINV_THRESHOLD) -> tuple[np.ndarray, int]:
    """ViSP's ``vpMatrix::pseudoInverse(Ap, sv, svThreshold)``: SVD, singular values ``<= threshold * sigma_max``
    dropped. Returns ``(L^+, rank)``; batched over leading dimensions is not supported (one matrix)."""
    L = np.asarray(L, float)
    U, sv, Vt = np.linalg.svd(L, full_matrices=False)
    keep = sv > threshold * (sv[0] if sv.size else 0.0)
    inv = np.where(keep, 1.0 / np.where(keep, sv, 1.0), 0.0)
    return (Vt.T * inv) @ U.T, int(np.count_nonzero(keep))


def ibvs_velocity(L: object, e: object, gain: float | AdaptiveGain | tuple[float, float, float] = 0.5
                  ) -> tuple[np.ndarray, float, int]:
    """Reference law ``v = -lambda(||L^+ e||_inf) L^+ e`` with ViSP's SVD pseudo-inverse.

    Returns ``(v (6,), lambda, rank of L)``. Pure, slow (SVD), used by the tests to check the fast path.
    """
    g = as_gain(gain)
    Lp, rank = pseudo_inverse(L)
    e1 = Lp @ np.asarray(e, float)
    lam = g.of_vector(e1)
    return -lam * e1, lam, rank


def select_interaction_matrix(L_current: np.ndarray | None, L_desired: np.ndarray | None,
                              kind: InteractionType | str) -> np.ndarray:
    """``vpServo::computeInteractionMatrix()``: CURRENT -> ``L``, DESIRED -> ``L*``, MEAN -> ``(L + L*) / 2``."""
    k = InteractionType(kind)
    if k is InteractionType.CURRENT:
        assert L_current is not None
        return L_current
    if k is InteractionType.DESIRED:
        assert L_desired is not None
        return L_desired
    assert L_current is not None and L_desired is not None
    return 0.5 * (L_current + L_desired)


def _monomial_map(s_star: np.ndarray) -> np.ndarray:
    """Per-point constant ``C_i`` (N, 16, 14) with ``[L_i | e_i] = (q_i q_i^T).ravel() @ C_i``, ``q = (x, y, 1, 1/Z)``.

    ``L_i`` is point ``i``'s two interaction rows (2, 6) and ``e_i = (x - x*_i, y - y*_i)``, laid out row by row as
    ``[Lx | ex, Ly | ey]`` so that the (N, 14) product reshapes to the (2N, 7) matrix ``[L | e]``.
    """
    X, Y, O, IZ = 0, 1, 2, 3

    def k(a: int, b: int) -> int:
        return 4 * a + b

    C = np.zeros((16, 2, 7))
    # Lx = [-1/Z, 0, x/Z, x y, -(1 + x^2), y];  ex = x - x*
    C[k(O, IZ), 0, 0] = -1.0
    C[k(X, IZ), 0, 2] = 1.0
    C[k(X, Y), 0, 3] = 1.0
    C[k(O, O), 0, 4] = -1.0
    C[k(X, X), 0, 4] = -1.0
    C[k(Y, O), 0, 5] = 1.0
    C[k(X, O), 0, 6] = 1.0
    # Ly = [0, -1/Z, y/Z, 1 + y^2, -x y, -x];  ey = y - y*
    C[k(O, IZ), 1, 1] = -1.0
    C[k(Y, IZ), 1, 2] = 1.0
    C[k(O, O), 1, 3] = 1.0
    C[k(Y, Y), 1, 3] = 1.0
    C[k(X, Y), 1, 4] = -1.0
    C[k(X, O), 1, 5] = -1.0
    C[k(Y, O), 1, 6] = 1.0
    sd = np.asarray(s_star, float).reshape(-1, 2)
    Cn = np.repeat(C[None], sd.shape[0], axis=0)
    Cn[:, k(O, O), :, 6] -= sd
    return Cn.reshape(sd.shape[0], 16, 14)


class ClassicIbvs:
    """Stateful eye-in-hand point IBVS (ViSP's ``vpServo`` set up with ``EYEINHAND_CAMERA``).

    ``s_star``: desired features ``(x*_1, y*_1, ..., x*_N, y*_N)`` (normalized, (2N,) or (N, 2)); ``Z_star``: the
    desired depths (m; scalar or (N,)), needed for DESIRED and MEAN. Build it from the desired camera-frame points
    with :meth:`from_desired_points` (what tutorial-ibvs-4pts does with ``point[i].track(cdMo)``). ``gain``: a
    constant lambda (1/s), an ``(l0, linf, l0')`` triple or an :class:`AdaptiveGain`. ``continuous_mu``: enable the
    continuous sequencing of ``computeControlLaw(t)`` with this ``mu`` (1/s); then :meth:`step` needs ``t``.

    Not thread-safe (it keeps scratch buffers for the fast path).
    """

    def __init__(self, s_star: object, Z_star: object | None = None, *,
                 interaction: InteractionType | str = InteractionType.CURRENT,
                 gain: float | AdaptiveGain | tuple[float, float, float] = 0.5,
                 continuous_mu: float | None = None) -> None:
        try:
            self.interaction = InteractionType(interaction)
        except ValueError as exc:
            raise ConfigurationError(f"interaction = {interaction!r} is not a valid option; choose one of "
                                     f"{[k.value for k in InteractionType]}") from exc
        sd = np.array(s_star, dtype=float)
        if sd.ndim == 2 and sd.shape[1] == 2:
            sd = sd.reshape(-1)
        if sd.ndim != 1 or sd.size < 2 or sd.size % 2:
            raise InvalidParameterError(f"s_star must hold N >= 1 points as (2N,) or (N, 2); got shape {sd.shape}")
        if not np.all(np.isfinite(sd)):
            raise InvalidParameterError("s_star contains NaN or inf; every desired feature must be finite")
        self.n_points = sd.size // 2
        self.s_star = sd
        self._sd2 = sd.reshape(self.n_points, 2)
        self.Z_star: np.ndarray | None = None
        self.L_star: np.ndarray | None = None
        if Z_star is not None:
            Zs = np.broadcast_to(np.asarray(Z_star, float), (self.n_points,)).copy()
            if not np.all(np.isfinite(Zs)) or np.any(Zs <= VISP_MIN_DEPTH_M):
                raise InvalidParameterError(f"Z_star must be finite depths > {VISP_MIN_DEPTH_M:g} m; got {Zs}")
            self.Z_star = Zs
            self.L_star = interaction_matrix(self._sd2[:, 0], self._sd2[:, 1], Zs)
        elif self.interaction is not InteractionType.CURRENT:
            raise ConfigurationError(f"interaction = {self.interaction.value!r} needs the desired depths Z_star")
        self.gain = as_gain(gain)
        self._const_gain = self.gain.gain_at_zero if self.gain.is_constant else None
        if continuous_mu is not None:
            continuous_mu = require_range("continuous_mu", continuous_mu, 0.0, math.inf, hi_open=True,
                                          error=InvalidGainError)
        self.continuous_mu = continuous_mu
        self._e1_initial: np.ndarray | None = None
        # DESIRED: ViSP computes L* (and its pseudo-inverse) once.
        self._Lp_star: np.ndarray | None = None
        self._rank_star = 6
        if self.interaction is InteractionType.DESIRED:
            assert self.L_star is not None
            self._Lp_star, self._rank_star = pseudo_inverse(self.L_star)
        # scratch buffers and fixed views of the fast path (no allocation, no view creation per step)
        n = self.n_points
        self._Cn = _monomial_map(sd)
        self._H = np.ones((n, 4))  # (X, Y, Z, 1)
        self._H3, self._Hz = self._H[:, :3], self._H[:, 2:3]
        self._Q = np.empty((n, 4))  # q = (x, y, 1, 1/Z)
        self._Qrow, self._Qcol = self._Q[:, None, :], self._Q[:, :, None]
        self._W = np.empty((n, 4, 4))  # q q^T
        self._W16 = self._W.reshape(n, 1, 16)
        self._M3 = np.empty((n, 1, 14))
        self._M = self._M3.reshape(2 * n, 7)  # [L | e]
        self._Lv, self._ev = self._M[:, :6], self._M[:, 6]
        self._LTv = self._Lv.T
        self._G = np.empty((6, 7))  # [L^T L | L^T e]
        self._Av, self._bv = self._G[:, :6], self._G[:, 6]
        self._shape = (self.n_points, 3)
        self._zero = np.zeros(6)

    @classmethod
    def from_desired_points(cls, points_cam_desired: object, **kwargs: object) -> ClassicIbvs:
        """Desired features and depths from the points seen at the desired pose (camera frame, (N, 3) m)."""
        P = np.asarray(points_cam_desired, float)
        if P.ndim != 2 or P.shape[1] != 3:
            raise InvalidParameterError(f"points_cam_desired must have shape (N, 3); got {P.shape}")
        x, y, Z = project_points(P)
        return cls(feature_vector(x, y), Z, **kwargs)  # type: ignore[arg-type]

    def reset(self) -> None:
        """Forget the first-iteration state (the continuous-sequencing ``e1(0)``), as a new vpServo task."""
        self._e1_initial = None

    # -- slow, explicit pieces (tests, diagnostics) ------------------------------------------------------------
    def interaction_matrix(self, points_cam: object) -> np.ndarray:
        """The ``L`` this controller uses at camera-frame points ``points_cam`` ((N, 3))."""
        x, y, Z = project_points(points_cam)
        Lc = interaction_matrix(x, y, Z) if self.interaction is not InteractionType.DESIRED else None
        return select_interaction_matrix(Lc, self.L_star, self.interaction)

    def error(self, points_cam: object) -> np.ndarray:
        """``e = s - s*`` at camera-frame points."""
        x, y, _ = project_points(points_cam)
        return feature_vector(x, y) - self.s_star

    # -- the control step --------------------------------------------------------------------------------------
    def _invalid(self, P: np.ndarray) -> IbvsStep:
        with np.errstate(all="ignore"):
            e = (P[:, :2] / P[:, 2:3] - self._sd2).reshape(-1)
        if np.all(np.isfinite(P)) and not np.all(P[:, 2] > VISP_MIN_DEPTH_M):
            status = ServoStatus.INVALID_DEPTH
        else:  # a NaN/inf coordinate, or features that overflow
            status = ServoStatus.NON_FINITE_INPUT
        return IbvsStep(self._zero.copy(), e, math.inf, status, 0.0)

    def step(self, points_cam: object, t: float | None = None) -> IbvsStep:
        """One control step at the current camera-frame points ``(N, 3)`` (m).

        ``t`` (s): the time since the start of the task, for the continuous sequencing only (ViSP's
        ``computeControlLaw(t)``; ``e1(0)`` is memorised at the first step or whenever ``t == 0``).
        """
        P = points_cam if type(points_cam) is np.ndarray else np.asarray(points_cam, float)
        if P.shape != self._shape:
            raise InvalidParameterError(f"points_cam must have shape {self._shape}; got {P.shape}")
        flat = P.ravel().tolist()
        # min() may skip a NaN depth; the sum of all coordinates catches it (and any inf).
        if not (min(flat[2::3]) > VISP_MIN_DEPTH_M and math.isfinite(sum(flat))):
            return self._invalid(P)
        self._H3[...] = P
        q = np.divide(self._H, self._Hz, out=self._Q)  # (x, y, 1, 1/Z) per point
        status = ServoStatus.OK
        if self.interaction is InteractionType.DESIRED:
            e = (q[:, :2] - self._sd2).reshape(-1)
            err2 = float(e.dot(e))
            if not math.isfinite(err2):
                return self._invalid(P)
            e1 = self._Lp_star @ e  # type: ignore[operator]
            if self._rank_star < 6:
                status = ServoStatus.RANK_DEFICIENT
        else:
            np.multiply(self._Qrow, self._Qcol, out=self._W)
            np.matmul(self._W16, self._Cn, out=self._M3)  # [L | e], one (16, 14) product per point
            e = self._ev.copy()
            err2 = float(e.dot(e))
            if not math.isfinite(err2):
                return self._invalid(P)
            if self.interaction is InteractionType.CURRENT:
                L = self._Lv
                np.matmul(self._LTv, self._M, out=self._G)  # [L^T L | L^T e]
                c, e1, info = lapack.dposv(self._Av, self._bv)
            else:  # MEAN
                L = 0.5 * (self._Lv + self.L_star)
                LT = L.T
                c, e1, info = lapack.dposv(LT @ L, LT @ e)
            d = c.diagonal().tolist()
            if info != 0 or not min(d) > _PIVOT_RATIO_MIN * max(d):
                Lp, rank = pseudo_inverse(L)
                e1 = Lp @ e
                if rank < 6:
                    status = ServoStatus.RANK_DEFICIENT
        lam = self._const_gain
        if lam is None:
            lam = self.gain.value(max(map(abs, e1.tolist())))
        if self.continuous_mu is None:
            v = -lam * e1
        else:
            if t is None or not t >= 0.0 or not math.isfinite(t):
                raise InvalidParameterError(f"t = {t!r} s: step() needs a finite time t >= 0 when continuous_mu "
                                            f"is set")
            if self._e1_initial is None or abs(t) < _DBL_EPSILON:
                self._e1_initial = e1.copy()
            v = -lam * e1 + (lam * math.exp(-self.continuous_mu * t)) * self._e1_initial
        return IbvsStep(v, e, err2, status, lam)


def ibvs_step(points_cam: object, s_star: object, gain: float | AdaptiveGain | tuple[float, float, float] = 0.5,
              interaction: InteractionType | str = InteractionType.CURRENT, Z_star: object | None = None
              ) -> IbvsStep:
    """Stateless one-shot step (builds a :class:`ClassicIbvs`); convenient, not fast."""
    return ClassicIbvs(s_star, Z_star, interaction=interaction, gain=gain).step(points_cam)


__all__ = [
    "VISP_DEFAULT_MU",
    "VISP_PINV_THRESHOLD",
    "ClassicIbvs",
    "IbvsStep",
    "InteractionType",
    "ServoStatus",
    "ibvs_step",
    "ibvs_velocity",
    "pseudo_inverse",
    "select_interaction_matrix",
]
