"""Robot-to-scene distances in the MuJoCo worlds, for the safety stage's collision rule
(:mod:`harvest_servo.safety.collision`; the seeds monitor no collisions, see there).

:class:`MjDistance` is a :class:`~harvest_servo.safety.collision.DistanceProvider`: the smallest signed distance
(m, negative when penetrating) between any robot geom and any scene geom, from ``mujoco.mj_geomDistance`` within
``cutoff_m`` (farther pairs read ``inf``), with the unit normal from the obstacle to the robot and the robot's
witness point (world = base frame). It reads the simulator's current ``MjData`` (the arm's joint state and the
swinging stems as they are now: what MoveIt Servo's planning-scene monitor sees). Pairs whose bounding spheres
(``geom_rbound``) are farther apart than the cutoff are skipped before the exact query; planes are always queried.

Geom selection by group (the worlds' conventions): the robot's geoms are group 3 (:data:`ROBOT_GROUP`); the
grove's branches, twigs and stems group 2 and its ground group 4; the greenhouse's stems, pedicels and trusses
group 2 and its rack, gutters and floor group 4. :func:`geoms_in_groups` picks them.

:func:`capsule_scene_from_model` turns capsule, cylinder (as its capsule hull), sphere and ellipsoid (as the sphere
of its largest semi-axis, conservative) geoms into a :class:`~harvest_servo.safety.collision.CapsuleSet`: the same
geometry for the kinematic worlds' pure-numpy provider.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from harvest_servo.errors import InvalidParameterError, require_range
from harvest_servo.safety.collision import CapsuleSet, Proximity
from harvest_servo.stages.records import RobotState

ROBOT_GROUP = 3  # harvest_servo.worlds.mj.arm: every arm geom
SCENE_GROUPS_GROVE = (2,)  # branches, twigs, stems (add 4 for the ground)
SCENE_GROUPS_GREENHOUSE = (2, 4)  # stems, pedicels, trusses; rack, gutters, floor


def geom_ids(model: mujoco.MjModel, geoms: Sequence[int | str]) -> np.ndarray:
    """Geom ids from ids or names (a name that does not exist raises)."""
    out = []
    for g in geoms:
        if isinstance(g, str):
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)
            if i < 0:
                raise InvalidParameterError(f"no geom named {g!r} in the model")
            out.append(i)
        else:
            i = int(g)
            if not 0 <= i < model.ngeom:
                raise InvalidParameterError(f"geom id {i} outside [0, {model.ngeom})")
            out.append(i)
    return np.array(out, int)


def geoms_in_groups(model: mujoco.MjModel, groups: Sequence[int], exclude: Sequence[int] = ()) -> np.ndarray:
    """Ids of the geoms whose ``geom_group`` is in ``groups``, minus ``exclude``."""
    ids = np.flatnonzero(np.isin(model.geom_group, np.asarray(groups, int)))
    return np.setdiff1d(ids, np.asarray(exclude, int)).astype(int)


class MjDistance:
    """Nearest robot-scene pair by ``mj_geomDistance`` (module docstring); ``last_pair`` the names of the pair."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, robot_geoms: Sequence[int | str],
                 scene_geoms: Sequence[int | str], cutoff_m: float = 0.5) -> None:
        self.model, self.data = model, data
        self.robot = geom_ids(model, robot_geoms)
        self.scene = geom_ids(model, scene_geoms)
        if self.robot.size == 0:
            raise InvalidParameterError("robot_geoms is empty")
        if np.intersect1d(self.robot, self.scene).size:
            raise InvalidParameterError("a geom is both a robot and a scene geom")
        self.cutoff_m = require_range("cutoff_m", cutoff_m, 0.0, 100.0, lo_open=True)
        plane = int(mujoco.mjtGeom.mjGEOM_PLANE)
        self._plane = model.geom_type[self.scene] == plane
        self._fromto = np.zeros(6)
        self.last_pair: tuple[str, str] | None = None

    def _name(self, g: int) -> str:
        return mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or f"geom_{g}"

    def min_distance(self, robot: RobotState | None = None) -> Proximity:
        """The nearest pair now (one robot: arrays of shape (1,), (1, 3)); ``robot`` is not read (the simulator's
        state is the robot's)."""
        m, d = self.model, self.data
        best, pair = math.inf, None
        normal, point = np.zeros(3), np.full(3, np.nan)
        self.last_pair = None
        if self.scene.size:
            xr, xs = d.geom_xpos[self.robot], d.geom_xpos[self.scene]
            rr, rs = m.geom_rbound[self.robot], m.geom_rbound[self.scene]
            gap = np.linalg.norm(xr[:, None] - xs[None], axis=-1) - rr[:, None] - rs[None]
            cand = (gap <= self.cutoff_m) | self._plane[None]
            ft = self._fromto
            for i, j in zip(*np.nonzero(cand), strict=True):
                g1, g2 = int(self.robot[i]), int(self.scene[j])
                ft[:] = 0.0
                dist = mujoco.mj_geomDistance(m, d, g1, g2, self.cutoff_m, ft)
                if dist < best and dist < self.cutoff_m:
                    best, pair = dist, (g1, g2, ft.copy())
        if pair is not None:
            g1, g2, ft = pair
            a, b = ft[:3], ft[3:]
            axis = (a - b) if best >= 0 else (b - a)
            n = float(np.linalg.norm(axis))
            if not n > 1e-12:  # touching: the direction between the geoms' centres
                axis = d.geom_xpos[g1] - d.geom_xpos[g2]
                n = float(np.linalg.norm(axis))
            normal = axis / n if n > 0 else np.array([0.0, 0.0, 1.0])
            point = a.copy()
            self.last_pair = (self._name(g1), self._name(g2))
        return Proximity(np.array([best]), normal[None], point[None])


def capsule_scene_from_model(model: mujoco.MjModel, data: mujoco.MjData, geoms: Sequence[int | str],
                             skip_unsupported: bool = True) -> CapsuleSet:
    """The geoms (their current world poses) as capsules and spheres (module docstring); unsupported types
    (planes, boxes, meshes, ...) are skipped, or raise with ``skip_unsupported=False``."""
    T = mujoco.mjtGeom
    caps = {int(T.mjGEOM_CAPSULE), int(T.mjGEOM_CYLINDER)}
    balls = {int(T.mjGEOM_SPHERE), int(T.mjGEOM_ELLIPSOID)}
    starts, ends, radii, names = [], [], [], []
    for g in geom_ids(model, geoms):
        typ, size = int(model.geom_type[g]), model.geom_size[g]
        c = np.array(data.geom_xpos[g])
        if typ in caps:
            axis = np.asarray(data.geom_xmat[g]).reshape(3, 3)[:, 2]
            starts.append(c - size[1] * axis)
            ends.append(c + size[1] * axis)
            radii.append(float(size[0]))
        elif typ in balls:
            starts.append(c)
            ends.append(c.copy())
            radii.append(float(size[0] if typ == int(T.mjGEOM_SPHERE) else np.max(size)))
        elif skip_unsupported:
            continue
        else:
            raise InvalidParameterError(f"geom {g} has type {typ}: only capsules, cylinders, spheres, ellipsoids")
        names.append(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or f"geom_{g}")
    if not starts:
        return CapsuleSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), ())
    return CapsuleSet(np.array(starts), np.array(ends), np.array(radii), tuple(names))
