"""Serial revolute chains from Denavit-Hartenberg parameters: forward kinematics and the geometric Jacobian.

Pure functions on a frozen :class:`DHChain` description (no state).

Conventions
-----------
* SI units: metres, radians, rad/s.
* A pose ``(R, t)`` of frame B in frame A maps B-coordinates to A-coordinates, ``x_A = R x_B + t``
  (:class:`harvest_servo.geometry.se3.SE3`).
* Frames: ``base`` (world-fixed) -> link frames ``1..n`` -> ``flange`` (fixed offset after the last link) ->
  optional ``tool`` (a fixed transform expressed in the flange frame, e.g. a camera or a gripper TCP).
* ``convention="modified"`` (Craig; used by Franka's published Panda table): row ``i`` holds
  ``(a_{i-1}, d_i, alpha_{i-1}, theta_offset_i)`` and the link transform is
  ``T_{i-1,i} = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i) TransZ(d_i)``; joint ``i`` turns about
  ``z_i`` (the z axis of frame ``i``).
* ``convention="standard"`` (classic DH): row ``i`` holds ``(a_i, d_i, alpha_i, theta_offset_i)`` and
  ``T_{i-1,i} = RotZ(theta_i) TransZ(d_i) TransX(a_i) RotX(alpha_i)``; joint ``i`` turns about ``z_{i-1}``.
* ``theta_i = q_i + theta_offset_i``; every joint is revolute; positive ``q_i`` is a right-handed rotation
  about the joint axis.
* Geometric Jacobian ``J`` (6 x n): ``[v; w] = J(q) qdot`` with ``v`` the linear velocity of the tool-frame
  origin and ``w`` the angular velocity of the tool frame, BOTH expressed in the base frame (linear rows first).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_finite_array, require_option
from harvest_servo.geometry.se3 import SE3

DH_CONVENTIONS = ("modified", "standard")


def _as_pose(pose: SE3 | None, name: str) -> SE3:
    if pose is None:
        return SE3.identity()
    return SE3.checked(pose.R, pose.t, name=name)


@dataclass(frozen=True, eq=False)
class DHChain:
    """A serial chain of ``n`` revolute joints described by DH parameters, with joint limits.

    Attributes (arrays of shape ``(n,)``):
        a: link lengths (m). ``a[i]`` is ``a_{i-1}`` (modified) or ``a_i`` (standard), see the module doc.
        d: link offsets along the joint axis (m).
        alpha: link twists (rad), same indexing as ``a``.
        theta_offset: constant added to ``q`` to obtain the DH angle ``theta`` (rad).
        q_min, q_max: joint position limits (rad), ``q_min < q_max``.
        qdot_max: joint speed limits (rad/s, > 0); the allowed speed of joint ``i`` is ``|qdot_i| <= qdot_max[i]``.
        q_home: a neutral posture inside the limits (rad), used as the default null-space posture target.
        convention: ``"modified"`` (Craig) or ``"standard"``.
        flange: pose of the flange frame in the last link frame (``SE3``).
        base: pose of the chain's link-0 frame in the world/base frame (``SE3``).
        name: a label.
    """

    a: np.ndarray
    d: np.ndarray
    alpha: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    qdot_max: np.ndarray
    q_home: np.ndarray | None = None
    theta_offset: np.ndarray | None = None
    convention: str = "modified"
    flange: SE3 = field(default_factory=SE3.identity)
    base: SE3 = field(default_factory=SE3.identity)
    name: str = "dh_chain"

    def __post_init__(self) -> None:
        require_option("convention", self.convention, DH_CONVENTIONS)
        a = require_finite_array("a", self.a)
        if a.ndim != 1 or a.size < 1:
            raise InvalidParameterError(
                f"a must be a 1-D array with n >= 1 entries (one per joint); got shape {a.shape}"
            )
        n = a.size
        set_ = object.__setattr__
        set_(self, "a", a.copy())
        for nm in ("d", "alpha", "q_min", "q_max"):
            set_(self, nm, require_finite_array(nm, getattr(self, nm), (n,)).copy())
        qdm = np.asarray(self.qdot_max, dtype=float)
        if qdm.shape != (n,) or np.any(np.isnan(qdm)) or np.any(qdm <= 0.0):
            raise InvalidParameterError(
                f"qdot_max must have shape ({n},) with every entry in the valid range (0, inf] rad/s; got {qdm}"
            )
        set_(self, "qdot_max", qdm.copy())
        off = (np.zeros(n) if self.theta_offset is None
               else require_finite_array("theta_offset", self.theta_offset, (n,)))
        set_(self, "theta_offset", np.array(off, dtype=float))
        bad = np.nonzero(self.q_min >= self.q_max)[0]
        if bad.size:
            i = int(bad[0])
            raise InvalidParameterError(
                f"q_min[{i}] = {self.q_min[i]:g} must be < q_max[{i}] = {self.q_max[i]:g} rad"
            )
        home = 0.5 * (self.q_min + self.q_max) if self.q_home is None else self.q_home
        home = require_finite_array("q_home", home, (n,)).copy()
        set_(self, "q_home", home)
        self.check_limits(home, "q_home")
        set_(self, "flange", _as_pose(self.flange, "flange"))
        set_(self, "base", _as_pose(self.base, "base"))

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.a.size)

    @property
    def q_mid(self) -> np.ndarray:
        """Middle of the joint ranges (rad)."""
        return 0.5 * (self.q_min + self.q_max)

    def validate_q(self, q: object, name: str = "q") -> np.ndarray:
        """Return ``q`` as a finite float array of shape ``(n,)`` (rad) or raise ``InvalidParameterError``."""
        return require_finite_array(name, q, (self.n,))

    def check_limits(self, q: object, name: str = "q", tol: float = 0.0) -> np.ndarray:
        """Validate ``q`` and require ``q_min - tol <= q <= q_max + tol``; the message names joint and range."""
        qq = self.validate_q(q, name)
        out = np.nonzero((qq < self.q_min - tol) | (qq > self.q_max + tol))[0]
        if out.size:
            i = int(out[0])
            raise InvalidParameterError(
                f"{name}[{i}] = {qq[i]:g} rad is outside the valid range "
                f"[{self.q_min[i]:g}, {self.q_max[i]:g}] (joint {i + 1} position limit)"
            )
        return qq

    def within_limits(self, q: np.ndarray, tol: float = 0.0) -> bool:
        """True if every joint of ``q`` lies inside its position limits (within ``tol``)."""
        q = np.asarray(q, float)
        return bool(np.all(q >= self.q_min - tol) and np.all(q <= self.q_max + tol))

    def clamp(self, q: np.ndarray) -> np.ndarray:
        """``q`` clipped joint-wise to ``[q_min, q_max]``."""
        return np.clip(np.asarray(q, float), self.q_min, self.q_max)


def _rot_x(al: float) -> np.ndarray:
    c, s = math.cos(al), math.sin(al)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(th: float) -> np.ndarray:
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def link_transform(convention: str, a: float, d: float, alpha: float, theta: float) -> SE3:
    """One DH link transform ``T_{i-1,i}`` (see the module doc for both conventions)."""
    if convention == "modified":
        Rx = _rot_x(alpha)
        R = Rx @ _rot_z(theta)
        t = np.array([a, 0.0, 0.0]) + Rx @ np.array([0.0, 0.0, d])
        return SE3(R, t)
    if convention == "standard":
        Rz = _rot_z(theta)
        R = Rz @ _rot_x(alpha)
        t = Rz @ np.array([a, 0.0, 0.0]) + np.array([0.0, 0.0, d])
        return SE3(R, t)
    require_option("convention", convention, DH_CONVENTIONS)
    raise AssertionError("unreachable")  # pragma: no cover


def link_poses(chain: DHChain, q: object) -> list[SE3]:
    """Poses in the base frame of ``[frame 0, frame 1, ..., frame n, flange]`` (``n + 2`` poses).

    Frame 0 is the chain's base (``chain.base``); frame ``i`` is the DH frame of link ``i``.
    """
    qq = chain.validate_q(q)
    theta = qq + chain.theta_offset
    T = chain.base
    out = [T]
    for i in range(chain.n):
        T = T.compose(link_transform(chain.convention, chain.a[i], chain.d[i], chain.alpha[i], theta[i]))
        out.append(T)
    out.append(T.compose(chain.flange))
    return out


def forward_kinematics(chain: DHChain, q: object, tool: SE3 | None = None) -> SE3:
    """SE3 of the tool frame (the flange if ``tool`` is None) in the base frame.

    ``tool`` is the pose of the tool frame expressed in the flange frame (``x_flange = R_tool x_tool + t_tool``).
    """
    flange = link_poses(chain, q)[-1]
    if tool is None:
        return flange
    return flange.compose(_as_pose(tool, "tool"))


def joint_axes(chain: DHChain, q: object) -> tuple[np.ndarray, np.ndarray, list[SE3]]:
    """Unit axes ``z`` (n, 3) and a point ``o`` (n, 3) on each joint axis, in the base frame, plus the link poses."""
    poses = link_poses(chain, q)
    n = chain.n
    # modified: joint i moves frame i about its own z; standard: about z of frame i-1.
    idx = range(1, n + 1) if chain.convention == "modified" else range(n)
    z = np.array([poses[k].R[:, 2] for k in idx])
    o = np.array([poses[k].t for k in idx])
    return z, o, poses


def geometric_jacobian(chain: DHChain, q: object, tool: SE3 | None = None) -> np.ndarray:
    """Geometric Jacobian (6 x n) of the tool frame, expressed in the base frame.

    Rows ``[0:3]`` map ``qdot`` to the linear velocity (m/s) of the tool-frame origin, rows ``[3:6]`` to the
    angular velocity (rad/s) of the tool frame, both in base coordinates: column ``i`` is
    ``[z_i x (p_tool - o_i); z_i]`` for revolute joint ``i`` with axis ``z_i`` through ``o_i``.
    """
    z, o, poses = joint_axes(chain, q)
    flange = poses[-1]
    p = flange.t if tool is None else flange.apply(_as_pose(tool, "tool").t)
    J = np.empty((6, chain.n))
    J[:3] = np.cross(z, p - o).T
    J[3:] = z.T
    return J


def manipulability(J: np.ndarray) -> float:
    """Yoshikawa's measure ``sqrt(det(J J^T))`` (product of the singular values of ``J``; 0 at a singularity)."""
    s = np.linalg.svd(np.asarray(J, float), compute_uv=False)
    return float(np.prod(s))

