"""Collision monitoring against the scene: decelerate, then halt, as the robot nears an obstacle it approaches.

Neither seed monitors collisions (Mehta 2016 stops on the IR switch at ``z_d``; Wang's SCARA plans around the
plant). The rule follows MoveIt Servo's collision monitor (``scene_collision_proximity_threshold`` 0.02 m,
``self_collision_proximity_threshold`` 0.01 m, statuses ``DECELERATE_FOR_COLLISION`` / ``HALT_FOR_COLLISION``) with
two changes the project's issue 10 asks for: the scale is linear rather than MoveIt's ``exp(-ln(1000) (th - d) /
th)``, between two configured distances, and a twist that moves *away* from the obstacle is not scaled.

* A **distance provider** (:class:`DistanceProvider`) reports, for a robot state, the smallest signed distance
  ``d`` (m, negative when penetrating) between the robot and the scene, the unit ``normal`` pointing from the
  obstacle to the robot and the robot's witness ``point_m`` (both base frame): :class:`Proximity`. Two providers:
  :class:`CapsuleDistance` here (pure numpy: capsules and spheres, for the kinematic worlds) and
  :class:`harvest_servo.worlds.mj.distance.MjDistance` (``mujoco.mj_geomDistance`` in the MuJoCo worlds).
* **Scale** (:func:`collision_scale`): ``1`` for ``d >= decelerate_m``, ``(d - halt_m) / (decelerate_m - halt_m)``
  between, ``0`` at and below ``halt_m`` (statuses ``DECELERATE_COLLISION``, ``HALT_COLLISION``) -- unless the twist
  moves the witness point away: its velocity, taken as rigidly attached to the camera,
  ``p_dot = R (v + w x p_c)`` with ``p_c = R^T (p - t)`` the witness point in the camera frame, satisfies
  ``p_dot . normal >= 0``; then the scale is 1. (Exact for geoms on the camera's body, the gripper; an
  approximation for links further up the arm.) A non-finite distance is treated as "nothing within range".

Sign convention: ``normal`` points from the obstacle towards the robot, so ``p_dot . normal > 0`` increases the
distance. Camera twists ``(v, w)`` are in the camera frame (Mehta (12), (20), (23)), poses ``x_base = R x_cam + t``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_range
from harvest_servo.stages.records import RobotState, Status

_OK, _DEC, _HALT = int(Status.OK), int(Status.DECELERATE_COLLISION), int(Status.HALT_COLLISION)


class Proximity(NamedTuple):
    """The robot's nearest obstacle per trial: ``distance_m`` (B,) signed (inf when none within the cutoff),
    ``normal`` (B, 3) unit, obstacle -> robot, ``point_m`` (B, 3) the robot's witness point (base frame)."""

    distance_m: np.ndarray
    normal: np.ndarray
    point_m: np.ndarray


class DistanceProvider(Protocol):
    def min_distance(self, robot: RobotState) -> Proximity: ...


@dataclass(frozen=True)
class CollisionLimits:
    """Decelerate below ``decelerate_m`` (m), halt at ``halt_m`` (m, ``0 <= halt_m < decelerate_m``)."""

    decelerate_m: float = 0.10
    halt_m: float = 0.02

    def __post_init__(self) -> None:
        require_range("decelerate_m", self.decelerate_m, 0.0, 10.0, lo_open=True)
        require_range("halt_m", self.halt_m, 0.0, 10.0)
        if not self.halt_m < self.decelerate_m:
            raise InvalidParameterError(f"halt_m = {self.halt_m!r} must be < decelerate_m = {self.decelerate_m!r}")


# ------------------------------------------------------------------------------------------------ geometry
def closest_points_segments(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments ``[p0, p1]`` and ``[q0, q1]`` (broadcast over leading axes, (..., 3)); a segment
    of zero length is a point. Ericson, Real-Time Collision Detection (2005) Sect. 5.1.9. Returns ``(c_p, c_q)``."""
    p0, p1, q0, q1 = (np.asarray(x, float) for x in (p0, p1, q0, q1))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.sum(d1 * d1, axis=-1)
    e = np.sum(d2 * d2, axis=-1)
    f = np.sum(d2 * r, axis=-1)
    c = np.sum(d1 * r, axis=-1)
    b = np.sum(d1 * d2, axis=-1)
    tiny = 1e-18
    a_pos, e_pos = a > tiny, e > tiny
    a_s, e_s = np.where(a_pos, a, 1.0), np.where(e_pos, e, 1.0)
    denom = a * e - b * b
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(denom > tiny * np.maximum(a * e, tiny), np.clip((b * f - c * e) / np.where(denom > 0, denom, 1.0),
                                                                       0.0, 1.0), 0.0)
        t = (b * s + f) / e_s
        # t outside [0, 1]: clamp it and recompute s
        s = np.where(t < 0.0, np.clip(-c / a_s, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a_s, 0.0, 1.0), s))
        t = np.clip(t, 0.0, 1.0)
    # degenerate segments: p a point -> project it on q; q a point -> project q on p; both points
    s = np.where(~a_pos, 0.0, np.where(~e_pos, np.clip(-c / a_s, 0.0, 1.0), s))
    t = np.where(~e_pos, 0.0, np.where(~a_pos, np.clip(f / e_s, 0.0, 1.0), t))
    return p0 + d1 * s[..., None], q0 + d2 * t[..., None]


def capsule_distance(a0: np.ndarray, a1: np.ndarray, ra: np.ndarray | float, b0: np.ndarray, b1: np.ndarray,
                     rb: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed distance between capsules (segment ``[a0, a1]`` radius ``ra``, segment ``[b0, b1]`` radius ``rb``;
    a sphere is a capsule of zero length), broadcast over leading axes. Returns ``(d, point_a, point_b)``: the
    witness points on the two surfaces (for overlapping capsules, the deepest points)."""
    ca, cb = closest_points_segments(a0, a1, b0, b1)
    diff = ca - cb
    n = np.sqrt(np.sum(diff * diff, axis=-1))
    u = diff / np.where(n > 0, n, 1.0)[..., None]
    u = np.where((n > 0)[..., None], u, np.array([0.0, 0.0, 1.0]))  # coincident axes: any direction
    ra_, rb_ = np.asarray(ra, float), np.asarray(rb, float)
    return n - ra_ - rb_, ca - u * ra_[..., None], cb + u * rb_[..., None]


@dataclass(frozen=True, eq=False)
class CapsuleSet:
    """Capsules ``[start_i, end_i]`` of radius ``radius_i`` (m, base frame; ``start == end`` is a sphere), with
    names for reports."""

    start: np.ndarray
    end: np.ndarray
    radius: np.ndarray
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        s = np.asarray(self.start, float).reshape(-1, 3)
        e = np.asarray(self.end, float).reshape(-1, 3)
        r = np.asarray(self.radius, float).reshape(-1)
        if s.shape != e.shape or r.shape != (s.shape[0],):
            raise InvalidParameterError(f"start {s.shape}, end {e.shape}, radius {r.shape} must match (m, 3) / (m,)")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(e)) and np.all(np.isfinite(r)) and np.all(r >= 0)):
            raise InvalidParameterError("capsule starts, ends and radii must be finite, radii >= 0")
        names = tuple(self.names) or tuple(f"capsule_{i}" for i in range(s.shape[0]))
        if len(names) != s.shape[0]:
            raise InvalidParameterError(f"{len(names)} names for {s.shape[0]} capsules")
        object.__setattr__(self, "start", s)
        object.__setattr__(self, "end", e)
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "names", names)

    @staticmethod
    def spheres(centres: np.ndarray, radii: np.ndarray | float, names: Sequence[str] = ()) -> CapsuleSet:
        c = np.asarray(centres, float).reshape(-1, 3)
        return CapsuleSet(c, c.copy(), np.broadcast_to(np.asarray(radii, float), (c.shape[0],)).copy(), tuple(names))

    def __len__(self) -> int:
        return int(self.start.shape[0])


RobotCapsules = Callable[[RobotState, int], CapsuleSet]  # (state, trial) -> the robot's capsules (base frame)


@dataclass(frozen=True)
class CameraCapsule:
    """A robot model of one capsule along the camera's optical axis: from ``back_m`` behind the optical centre to
    ``front_m`` ahead of it, radius ``radius_m`` (the camera and the gripper around it; a free-flying camera)."""

    radius_m: float = 0.04
    front_m: float = 0.02
    back_m: float = 0.10

    def __post_init__(self) -> None:
        require_range("radius_m", self.radius_m, 0.0, 1.0)
        require_range("front_m", self.front_m, -1.0, 1.0)
        require_range("back_m", self.back_m, -1.0, 1.0)

    def __call__(self, robot: RobotState, trial: int) -> CapsuleSet:
        R = np.asarray(robot.camera_pose.R, float).reshape(-1, 3, 3)
        t = np.asarray(robot.camera_pose.t, float).reshape(-1, 3)
        Rb, tb = R[min(trial, R.shape[0] - 1)], t[min(trial, t.shape[0] - 1)]
        z = Rb[:, 2]
        return CapsuleSet(tb - self.back_m * z, tb + self.front_m * z, np.array([self.radius_m]), ("camera",))


class ChainCapsules:
    """A serial arm as capsules between consecutive frame origins of ``chain.link_poses(q)`` (any chain with that
    method, e.g. :class:`~harvest_servo.robots.chain.KinematicChain`; radius ``radius_m``), plus the camera capsule
    ``camera`` (optional). Frames closer than 1 mm are merged; ``skip_base`` leading segments (the base, which
    stands on the ground) are left out."""

    def __init__(self, chain: Any, radius_m: float | Sequence[float] = 0.06, camera: CameraCapsule | None = None,
                 skip_base: int = 1) -> None:
        self.chain = chain
        self.radius_m = radius_m
        self.camera = camera
        self.skip_base = int(require_range("skip_base", skip_base, 0, 100))

    def __call__(self, robot: RobotState, trial: int) -> CapsuleSet:
        if robot.q is None:
            raise InvalidParameterError("ChainCapsules needs the robot's joint positions (RobotState.q)")
        q = np.asarray(robot.q, float)
        q = q.reshape(-1, q.shape[-1])[min(trial, q.reshape(-1, q.shape[-1]).shape[0] - 1)]
        pts = [np.asarray(p.t, float) for p in self.chain.link_poses(q)]
        keep = [pts[0]]
        for p in pts[1:]:
            if np.linalg.norm(p - keep[-1]) > 1e-3:
                keep.append(p)
        P = np.array(keep)
        s, e = P[:-1][self.skip_base:], P[1:][self.skip_base:]
        r = np.asarray(self.radius_m, float).reshape(-1)
        if r.size not in (1, s.shape[0]):
            raise InvalidParameterError(f"radius_m: {r.size} radii for {s.shape[0]} link capsules")
        caps = CapsuleSet(s, e, np.broadcast_to(r, (s.shape[0],)).copy(),
                          tuple(f"link_{i}" for i in range(s.shape[0])))
        if self.camera is None:
            return caps
        cam = self.camera(robot, trial)
        return CapsuleSet(np.vstack([caps.start, cam.start]), np.vstack([caps.end, cam.end]),
                          np.concatenate([caps.radius, cam.radius]), caps.names + cam.names)


class CapsuleDistance:
    """Distance provider of the kinematic worlds: the robot's capsules (``robot``: a callable ``(state, trial) ->
    CapsuleSet``, e.g. :class:`CameraCapsule`, :class:`ChainCapsules`) against a static scene of capsules and
    spheres (base frame). Obstacles farther than ``cutoff_m`` read as ``inf``."""

    def __init__(self, scene: CapsuleSet, robot: RobotCapsules, cutoff_m: float = 1.0) -> None:
        self.scene = scene
        self.robot = robot
        self.cutoff_m = require_range("cutoff_m", cutoff_m, 0.0, 1e3, lo_open=True)
        self.last_obstacle: list[str] = []

    def min_distance(self, robot: RobotState) -> Proximity:
        B = int(np.asarray(robot.camera_pose.t, float).reshape(-1, 3).shape[0])
        if robot.q is not None:
            B = max(B, int(np.asarray(robot.q, float).reshape(-1, np.shape(robot.q)[-1]).shape[0]))
        dist, normal, point = np.full(B, np.inf), np.zeros((B, 3)), np.full((B, 3), np.nan)
        self.last_obstacle = [""] * B
        if len(self.scene) == 0:
            return Proximity(dist, normal, point)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # absurd (1e300) poses: NaN, not near
            self._fill(robot, B, dist, normal, point)
        return Proximity(dist, normal, point)

    def _fill(self, robot: RobotState, B: int, dist: np.ndarray, normal: np.ndarray, point: np.ndarray) -> None:
        for b in range(B):
            near = nearest_capsule_pair(self.robot(robot, b), self.scene, self.cutoff_m)
            if near is not None:
                dist[b], normal[b], point[b], self.last_obstacle[b] = near


def nearest_capsule_pair(rob: CapsuleSet, scene: CapsuleSet, cutoff_m: float
                         ) -> tuple[float, np.ndarray, np.ndarray, str] | None:
    """The nearest pair of a robot's capsules and a scene's: ``(d (m), normal (3,) obstacle -> robot, the robot's
    witness point (3,), the obstacle's name)``, or ``None`` when either set is empty or the pair is farther than
    ``cutoff_m`` (what :class:`CapsuleDistance` computes per trial; for providers whose scene changes per trial or
    per tick, e.g. :class:`harvest_servo.worlds.citrus_collision.CitrusSceneDistance`)."""
    if len(rob) == 0 or len(scene) == 0:
        return None
    sc = scene
    d, pa, _ = capsule_distance(rob.start[:, None], rob.end[:, None], rob.radius[:, None],
                                 sc.start[None], sc.end[None], sc.radius[None])
    k = int(np.argmin(d))
    i, j = np.unravel_index(k, d.shape)
    if not d[i, j] <= cutoff_m:
        return None
    ca, cb = closest_points_segments(rob.start[i], rob.end[i], sc.start[j], sc.end[j])
    axis = ca - cb
    nn = float(np.linalg.norm(axis))
    return (float(d[i, j]), axis / nn if nn > 0 else np.array([0.0, 0.0, 1.0]), pa[i, j], sc.names[j])


def collision_scale(limits: CollisionLimits, prox: Proximity, v: np.ndarray, w: np.ndarray, camera_pose: Any
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Per trial ``(scale in [0, 1], Status value)`` for the camera twist ``(v, w)`` (B, 3), camera frame, given the
    nearest obstacle ``prox`` (module docstring)."""
    v = np.asarray(v, float).reshape(-1, 3)
    w = np.asarray(w, float).reshape(-1, 3)
    B = v.shape[0]
    d = np.broadcast_to(np.asarray(prox.distance_m, float).reshape(-1), (B,))
    scale = np.ones(B)
    status = np.full(B, _OK)
    with np.errstate(invalid="ignore"):
        near = np.isfinite(d) & (d < limits.decelerate_m)
    if not near.any():
        return scale, status
    R = np.broadcast_to(np.asarray(camera_pose.R, float).reshape(-1, 3, 3), (B, 3, 3))
    t = np.broadcast_to(np.asarray(camera_pose.t, float).reshape(-1, 3), (B, 3))
    n = np.broadcast_to(np.asarray(prox.normal, float).reshape(-1, 3), (B, 3))
    p = np.broadcast_to(np.asarray(prox.point_m, float).reshape(-1, 3), (B, 3))
    with np.errstate(over="ignore", invalid="ignore"):
        p_c = np.einsum("bji,bj->bi", R, p - t)  # R^T (p - t)
        pdot = np.einsum("bij,bj->bi", R, v + np.cross(w, p_c))
        approach = ~(np.sum(pdot * n, axis=-1) >= 0.0)  # NaN witness: treated as approaching
    s = np.clip((d - limits.halt_m) / (limits.decelerate_m - limits.halt_m), 0.0, 1.0)
    act = near & approach
    scale = np.where(act, s, 1.0)
    status = np.where(act, np.where(s <= 0.0, _HALT, _DEC), _OK)
    return scale, status


class CollisionMonitor:
    """A distance provider and the limits, composed for the safety stage; :attr:`last` holds the last
    :class:`Proximity`."""

    def __init__(self, provider: DistanceProvider, limits: CollisionLimits | None = None) -> None:
        if not hasattr(provider, "min_distance"):
            raise InvalidParameterError("provider must have min_distance(robot_state) -> Proximity")
        self.provider = provider
        self.limits = limits or CollisionLimits()
        self.last: Proximity | None = None

    def scale(self, robot: RobotState, v: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        prox = self.provider.min_distance(robot)
        self.last = prox
        return collision_scale(self.limits, prox, v, w, robot.camera_pose)
