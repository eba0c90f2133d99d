"""The tomato greenhouse in MuJoCo with the Wang SCARA: the ``World`` stage of the dual-camera IBVS on physics.

What is simulated here, and how it differs from the seed (Wang, Chu, Huang, Lian) and from the kinematic
:class:`~harvest_servo.worlds.tomato_world.TomatoWorld`:

* the plants of :mod:`~harvest_servo.worlds.mj.greenhouse` (tomatoes and leaves on sprung, damped ball joints,
  static stems, truss and supports), optionally with extra static leaf discs placed by hand (``extra_leaves``, to
  build occlusion cases);
* the SCARA of :mod:`~harvest_servo.worlds.mj.arm` built from the TRUE geometry of a
  :class:`~harvest_servo.worlds.tomato_arm.TrueScaraArm` (nominal links + their errors), position servos with
  the hobby-servo force limits, the two-jaw gripper and the EIH camera on the gripper (true setback and mount yaw
  error); the ETH depth camera fixed at its TRUE pose (nominal + extrinsic error, the vehicle's lift top);
* joint commands (the robot stage's nominal IK) go through the true arm's actuator model first (servo dead band,
  backlash, lift steps: the realised joint outputs and the swallowed commands of cause D), then the joint zero
  offsets are added and the result is the position servos' target. As the seed's MCU sends incremental moves, the
  servo targets are ramped at the time model's joint and lift speeds
  (:class:`~harvest_servo.analysis.harvest_time.SimulatedTimeModel`; ``ramp=False``: a step) along a path
  (:class:`MovePath`): by default a Cartesian dog-leg of the gripper (:func:`dogleg_path`: a move with lateral
  travel first backs out along -y_B to the lower y of its two ends, travels there in a straight line kept inside
  the SCARA's reachable annulus, and advances along +y_B at the end), because a straight ramp in joint space swings
  the gripper up to ~10 cm deep into the plant row when it travels along x (the elbow sweep) and jammed the arm in
  the static stems and trusses; ``MovePath.JOINT`` keeps the joint-space ramp; then the world steps
  the physics until the arm has settled (every joint speed below ``settle_*`` for ``settle_steps`` steps) or
  ``settle_timeout_s`` passed. The move's physics duration is logged (:class:`MjArmMove`) next to what the time
  model of (11) charges for the same joint travel;
* contacts are counted per physics step by kind (``gripper-fruit``, ``gripper-leaf``, ``gripper-stem`` (main
  stems), ``gripper-truss``, ``gripper-pedicel`` (pedicels and petioles), ``gripper-support``, ``gripper-other``,
  ``arm-...`` for the other links: the number of physics steps with such a contact; the gripper is the jaws, the
  palm and the last link, which carries the EIH camera, i.e. the kinematic world's gripper body); a move's
  ``leaves_hit`` is the number of distinct leaves any robot geom touched during it, and any such contact sets the
  arm sensors' ``leaf_contact`` (cause B; the kinematic world counts the gripper body only, here a forearm that
  pushes a leaf over the fruit counts too). The last link's collision capsule, which in the SCARA model runs
  through the grasp centre to the flange, is shortened to end ``wrist_clearance_m`` behind it
  (:func:`clear_grasp_region`);
* the jaws close on the grasp command (gripper actuators, to the commanded opening, stepped until they stop); what
  lies between them is the kinematic world's criterion evaluated at the true TCP pose on the CURRENT (pushed)
  fruit, leaf and stem positions, or-ed with jaw contacts with a stem or a leaf during the close (cause C). Fruit
  between the jaws is picked (its geom is removed from the scene: no contact, not drawn) unless the stem is
  between them too;
* the cameras are :class:`GreenhouseCamera` stages (triggered, rendered
  :class:`~harvest_servo.worlds.mj.camera_stage.MjCamera`) that log their captures here for the time of (11), hide
  the robot in the EIH view and deliver :class:`~harvest_servo.perception.tomato_detector.TomatoFrame` views built
  from the rendered segmentation (which geom each silhouette sample's pixel shows), so the kinematic detectors
  read them unchanged and leaves, pedicels, truss and stems in front of a fruit change what the controller sees;
* between events nothing is reset: leaves keep swinging back, picked fruit stay removed.

Simplifications (documented, deliberate): the physics clock runs only while the arm moves or the jaws close; the
controller ticks, the detections and the waits of (11) (EIH settle, sway) take no physics time, so the plants stand
still between a move's end (the arm settled; a leaf may still be swinging) and the next capture, and the event's
physics time is the sum of the logged durations. The world's ``time_s`` is the physics time (s); the runner's own
clock is a tick counter here, as for the kinematic world. The EIH settle of (11) (stable YOLO detections) is not
simulated; the detector is the kinematic simulation's model (clear-view confidence per fruit, centre-weighted
occlusion), not a network on the rendered RGB. A picked fruit disappears at the close (it is not carried to the
basket). SI units; the world frame is the SCARA's base frame {B}.
"""

from __future__ import annotations

import math
import time as _time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum

import mujoco
import numpy as np

from harvest_servo.analysis.harvest_time import SimulatedTimeModel
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.scara_setpoint import ArmFeedback, GraspContact, GripperParameters, MoveReport
from harvest_servo.errors import InvalidParameterError, UnreachableTargetError, require_positive, require_range
from harvest_servo.geometry.se3 import SE3
from harvest_servo.perception.tomato_detector import OCCLUDERS, FruitView, OccluderKind, TomatoFrame, unit_disc
from harvest_servo.robots.scara import GripperPose, ScaraGeometry, forward_kinematics, inverse_kinematics
from harvest_servo.stages.records import FruitClass, JointCommand
from harvest_servo.worlds.mj.arm import ROBOT_GROUP, ArmBinding, ArmInfo, add_scara
from harvest_servo.worlds.mj.camera_model import add_camera, optical_pose, set_clip_planes
from harvest_servo.worlds.mj.camera_stage import MjCamera, detections_from_stats
from harvest_servo.worlds.mj.greenhouse import (
    GROUP_LEAF,
    LEAF_RGBA,
    PLANT_CONAFFINITY,
    PLANT_CONTYPE,
    FruitAttachment,
    GreenhouseInfo,
    GreenhouseParams,
    add_greenhouse,
)
from harvest_servo.worlds.mj.render import CameraRenderer, fruit_lookup, mask_statistics
from harvest_servo.worlds.tomato_arm import TrueScaraArm
from harvest_servo.worlds.tomato_log import (
    ArmMove,
    CameraRole,
    Capture,
    HarvestStage,
    JawsClosed,
    LogEntry,
    ServoTime,
    servo_time,
)
from harvest_servo.worlds.tomato_rig import CameraRig
from harvest_servo.worlds.tomato_world import JawRegion

#: MuJoCo camera name of the ETH depth camera.
ETH_MJ_CAMERA = "eth_camera"
#: Contact kinds of the plant side (a robot geom is "gripper" or "arm").
PLANT_KINDS = ("fruit", "leaf", "stem", "truss", "pedicel", "support", "other")
_LEAF_HALF_THICKNESS_M = 0.0015
_ROW = {k: i for i, k in enumerate(OCCLUDERS)}
_BORDER_ROW = _ROW[OccluderKind.IMAGE_BORDER]
#: Occluder kind (``perception.tomato_detector.OCCLUDERS``) of each contact kind of a plant or robot geom.
OCCLUDER_OF_KIND = {"fruit": OccluderKind.FRUIT, "leaf": OccluderKind.LEAF, "pedicel": OccluderKind.PEDICEL,
                    "truss": OccluderKind.PEDICEL, "stem": OccluderKind.STEM, "support": OccluderKind.STEM,
                    "gripper": OccluderKind.STEM, "arm": OccluderKind.STEM, "other": OccluderKind.STEM}


def scaled_camera(camera: PinholeCamera, scale: float) -> PinholeCamera:
    """``camera`` rendered at ``scale`` times its resolution (pixel-corner convention: ``u0 + 0.5`` scales), e.g.
    0.5 for 320x240 from 640x480; focal lengths scale by the same factor, so every image quantity in px does."""
    s = require_range("scale", scale, 0.05, 4.0)
    if s == 1.0:
        return camera
    return PinholeCamera(camera.fx * s, camera.fy * s, (camera.u0 + 0.5) * s - 0.5, (camera.v0 + 0.5) * s - 0.5,
                         max(2, round(camera.width * s)), max(2, round(camera.height * s)))


def scaled_rig(rig: CameraRig, scale: float) -> CameraRig:
    """The rig with both cameras at ``scale`` times their resolution (:func:`scaled_camera`)."""
    return replace(rig, eth=scaled_camera(rig.eth, scale), eih=scaled_camera(rig.eih, scale))


@dataclass(frozen=True)
class ExtraLeaf:
    """A static leaf disc (ellipsoid facing the robot: normal along y_B) at ``centre`` (m) of ``radius`` (m)."""

    centre: tuple[float, float, float]
    radius: float

    def __post_init__(self) -> None:
        if len(self.centre) != 3 or not all(math.isfinite(float(c)) for c in self.centre):
            raise InvalidParameterError(f"ExtraLeaf.centre = {self.centre!r} must be a finite (x, y, z) in m")
        require_range("radius", self.radius, 0.005, 0.3)


class MovePath(Enum):
    """How a move's servo targets are ramped: a straight line in joint space, or the gripper's Cartesian path of
    :func:`dogleg_path` (joint space where that path is not feasible)."""

    JOINT = "joint"
    CARTESIAN = "cartesian"


def _annulus(geom: ScaraGeometry, margin_m: float = 0.005) -> tuple[float, float]:
    """Wrist radii (m) the SCARA reaches with ``margin_m`` to spare: outside the folded elbow (its joint limit or
    the singularity margin) and inside the stretched one (the singularity margin)."""
    l1, l2, _ = geom.link_lengths_m
    m = geom.singular_margin_rad + math.radians(1.0)
    q2_max = min(max(abs(geom.joint_limits_rad[1][0]), abs(geom.joint_limits_rad[1][1])), math.pi - m)
    r_out = math.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(m)) - margin_m
    r_in = math.sqrt(max(0.0, l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(q2_max))) + margin_m
    return r_in, r_out


def dogleg_path(geom: ScaraGeometry, q_start: np.ndarray, q_end: np.ndarray, *, lateral_travel_m: float = 0.02,
                travel_z_m: float | None = None, n: int = 200) -> np.ndarray | None:
    """Servo targets ``(n, 4)`` (lift m, joints rad; the last row is ``q_end``) that move the gripper of the arm
    ``geom`` (the TRUE geometry: ``forward_kinematics(geom, q)`` is the simulated gripper) from ``q_start`` to
    ``q_end`` along a Cartesian path, or None where that path is not feasible (the caller ramps in joint space).

    The path: when the gripper travels more than ``lateral_travel_m`` in x and z, three legs, (1) along -y_B from
    the start to the lower y of the two ends (backing out of the plants), (2) a straight line at that y to above /
    beside the end, (3) along +y_B into the end; otherwise the straight line. The heading ``q1 + q2 + q3`` is
    interpolated linearly, points are spaced evenly along the path, every point's wrist is kept inside the
    reachable annulus (:func:`_annulus`, pushed radially outward where the line passes too close to the base) and
    its joints are the closed-form IK on the start's elbow branch. Not feasible: the ends on different elbow
    branches, an IK failure (joint limits, lift range) or a jump of more than 0.2 rad between two samples."""
    q0, q1 = np.asarray(q_start, float), np.asarray(q_end, float)
    elbow = 1 if q0[2] >= 0 else -1
    if (1 if q1[2] >= 0 else -1) != elbow:
        return None
    p0 = forward_kinematics(geom, q0).position
    p1 = forward_kinematics(geom, q1).position
    h0, h1 = float(q0[1:].sum()), float(q1[1:].sum())
    if math.hypot(p1[0] - p0[0], p1[2] - p0[2]) > lateral_travel_m:
        y = min(p0[1], p1[1])
        z = min(p0[2], p1[2]) if travel_z_m is None else min(p0[2], p1[2], travel_z_m)
        xm = 0.5 * (p0[0] + p1[0])
        via = np.array([p0, [p0[0], y, p0[2]], [xm, y, z], [p1[0], y, p1[2]], p1])
    else:
        via = np.array([p0, p1])
    seg = np.linalg.norm(np.diff(via, axis=0), axis=1)
    s_via = np.concatenate([[0.0], np.cumsum(seg)])
    if s_via[-1] < 1e-9:
        return None
    lam = np.arange(1, n + 1) / n
    s = lam * s_via[-1]
    pts = np.stack([np.interp(s, s_via, via[:, j]) for j in range(3)], axis=-1)
    r_in, r_out = _annulus(geom)
    l3 = geom.link_lengths_m[2]

    def ik(p: np.ndarray, heading: float) -> np.ndarray:
        off = l3 * np.array([math.cos(heading), math.sin(heading)])
        w = p[:2] - off
        r = float(np.hypot(*w))
        if r > 1e-9 and not r_in <= r <= r_out:
            w = w * (min(max(r, r_in), r_out) / r)
        g = replace(geom, heading_rad=heading, elbow=elbow)
        return inverse_kinematics(g, np.array([w[0] + off[0], w[1] + off[1], p[2]]), elbow)

    try:
        c0 = q0 - ik(p0, h0)
        c1 = q1 - ik(p1, h1)
        if max(float(np.max(np.abs(c0))), float(np.max(np.abs(c1)))) > 0.05:
            return None
        Q = np.array([ik(p, h0 + a * (h1 - h0)) + (1 - a) * c0 + a * c1 for p, a in zip(pts, lam, strict=True)])
    except UnreachableTargetError:
        return None
    if float(np.max(np.abs(np.diff(np.vstack([q0, Q]), axis=0)))) > 0.2:
        return None
    Q[-1] = q1
    return Q


@dataclass(frozen=True)
class MjGreenhouseSetup:
    """The physical set-up. greenhouse: the plants; rig: the cameras (intrinsics; the true ETH pose comes with the
    world); physics_dt (s); ramp: ramp the servo targets at the time model's speeds (else a step); path: the ramp's
    path (:class:`MovePath`); lateral_travel_m: a move whose gripper travels more than this in x and z takes the
    dog-leg (:func:`dogleg_path`), a shorter one the straight Cartesian line; settle_speed_rad_s
    / settle_speed_m_s / settle_steps / settle_timeout_s: the settle test after a move; jaw_timeout_s: the longest
    jaw close; wrist_clearance_m: how far behind the gripper reference point the last link's collision capsules
    end (:func:`clear_grasp_region`; None keeps them); extra_leaves: hand-placed static leaf discs; clip planes
    (m); tessellation: ``visual/quality numslices, numstacks`` of the curved geoms (MuJoCo's default 28 / 16 is
    finer than a tomato close to the EIH camera needs and slower to render on a CPU)."""

    greenhouse: GreenhouseParams = field(default_factory=GreenhouseParams)
    rig: CameraRig = field(default_factory=CameraRig)
    physics_dt: float = 0.002
    ramp: bool = True
    path: MovePath = MovePath.CARTESIAN
    lateral_travel_m: float = 0.02
    travel_z_m: float | None = 0.38
    settle_speed_rad_s: float = 0.01
    settle_speed_m_s: float = 0.002
    settle_steps: int = 10
    settle_timeout_s: float = 2.0
    jaw_timeout_s: float = 1.0
    wrist_clearance_m: float | None = 0.04
    extra_leaves: tuple[ExtraLeaf, ...] = ()
    near_m: float = 0.01
    far_m: float = 10.0
    tessellation: tuple[int, int] = (20, 12)

    def __post_init__(self) -> None:
        require_range("physics_dt", self.physics_dt, 1e-5, 0.01)
        if not isinstance(self.path, MovePath):
            raise InvalidParameterError(f"path = {self.path!r} is not a MovePath; choose one of "
                                        f"{[m.value for m in MovePath]}")
        require_range("lateral_travel_m", self.lateral_travel_m, 0.0, 10.0)
        require_positive("settle_speed_rad_s", self.settle_speed_rad_s)
        require_positive("settle_speed_m_s", self.settle_speed_m_s)
        require_range("settle_steps", self.settle_steps, 1, 10_000)
        require_range("settle_timeout_s", self.settle_timeout_s, 0.0, 60.0, lo_open=True)
        require_range("jaw_timeout_s", self.jaw_timeout_s, 0.0, 60.0, lo_open=True)
        if self.wrist_clearance_m is not None:
            require_range("wrist_clearance_m", self.wrist_clearance_m, 0.0, 0.5)
        require_positive("near_m", self.near_m)
        require_range("far_m", self.far_m, self.near_m, 1e4, lo_open=True)


@dataclass(frozen=True, eq=False)
class MjArmMove(ArmMove):
    """A realised move with its physics: ``duration_s`` (ramp + settle, s), ``settled`` (False: the timeout ended
    it), ``model_time_s`` what the time model of (11) charges for the same joint travel (s), the contact counts
    of the move (physics steps per kind) and the ``residual`` servo error at its end (target - q: m, rad; large
    when a plant blocked the arm)."""

    duration_s: float = 0.0
    settled: bool = True
    model_time_s: float = 0.0
    contacts: dict[str, int] = field(default_factory=dict)
    residual: np.ndarray = field(default_factory=lambda: np.zeros(4))


@dataclass(frozen=True, eq=False)
class MjJawsClosed(JawsClosed):
    """The jaws closed: the physics time it took (s) and the opening reached (m)."""

    duration_s: float = 0.0
    reached_m: float = float("nan")


@dataclass(frozen=True, eq=False)
class MjGreenhouseTruth:
    """Ground truth now: physics time (s), the true gripper pose (TCP site: reference point and frame {X}), both
    true camera poses (optical frames), every fruit centre (N, 3; NaN once picked), the picked fruit, the event's
    log and contact counts, and whether the robot touched a leaf this event."""

    t_s: float
    gripper: GripperPose
    eth_pose: SE3
    eih_pose: SE3
    fruit_centres: np.ndarray
    picked: tuple[int, ...]
    log: tuple[LogEntry, ...]
    contacts: dict[str, int]
    leaf_contact: bool


@dataclass
class GreenhouseCamera(MjCamera):
    """A triggered rendered camera of the greenhouse (``period_s = None``) whose frames feed the kinematic system's
    tomato detectors unchanged (:class:`~harvest_servo.perception.tomato_detector.EthTomatoDetector`,
    ``EihTomatoDetector``): a :class:`~harvest_servo.perception.tomato_detector.TomatoFrame`.

    A capture renders RGB (``rgb``) and one segmentation + depth pass with every geom group but ``hidden_groups``
    (the EIH camera hides the robot, group 3: the wrist lies on its optical axis), at the MuJoCo camera's true
    pose. Per fruit in front of the camera it builds the kinematic views' :class:`FruitView`: ``n_samples``
    sunflower samples on the fruit's disc (radius = the fruit's, in the plane through its CURRENT centre facing the
    camera, as ``worlds.tomato_views``), projected with the camera model; a sample is visible when the rendered
    segmentation shows this fruit's geom at its pixel, else it is hidden by the kind of the geom drawn there (leaf
    blade -> LEAF; pedicel, petiole, truss -> PEDICEL; main stem -> STEM; another fruit -> FRUIT; outside the image
    -> IMAGE_BORDER; the robot (ETH view) and the supports -> STEM, the kinematic model has no kind for them). So the
    detector model (centre-weighted occlusion, confidence, the 0.8 threshold, the main occluder) is the kinematic
    one, on rendered occlusion. The apparent diameter and centre depth are the sphere's (``2 f r / z``, ``z``), the
    front-surface depth the rendered depth at the visible sample nearest the disc centre (NaN when none is seen).
    ``Frame.projections`` also carries the mask statistics of every fruit (:func:`detections_from_stats`, the
    visible fraction from the samples), ``Frame.depth`` the depth image. The capture is logged in the world
    (``role``, for the time of (11)). ``wall_s`` / ``n_captures``: render wall time (s) and count. Of
    :class:`MjCamera`'s switches only ``rgb``, ``shadows`` / ``reflections`` and ``min_pixels`` apply (a capture
    always renders segmentation and depth; there is no unoccluded pass: visibility comes from the samples)."""

    period_s: float | None = None
    role: CameraRole = CameraRole.ETH
    hidden_groups: tuple[int, ...] = ()
    n_samples: int = 64
    wall_s: float = field(default=0.0, init=False)
    n_captures: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        require_range("n_samples", self.n_samples, 8, 4096)
        self._disc = unit_disc(int(self.n_samples))

    def renderer(self, world: object) -> CameraRenderer:
        model = world.model  # type: ignore[attr-defined]
        if self._renderer is None or self._renderer.model is not model:
            if self._renderer is not None:
                self._renderer.close()
            groups = [g for g in range(mujoco.mjNGROUP) if g not in self.hidden_groups]
            r = CameraRenderer(model, self.mj_camera, self.model.width, self.model.height, shadows=self.shadows,
                               reflections=self.reflections, geom_groups=groups)
            c, n = r.camera, self.model
            err = max(abs(c.fx - n.fx), abs(c.fy - n.fy), abs(c.u0 - n.u0), abs(c.v0 - n.v0))
            if err > 1e-3:
                r.close()
                raise InvalidParameterError(f"MuJoCo camera {self.mj_camera!r} has intrinsics {c} that differ from "
                                            f"the nominal {n} by {err:.3g} px")
            self._renderer = r
            self._key = None
        return self._renderer

    def capture(self, world: object, t: float, rng: np.random.Generator) -> TomatoFrame:
        t0 = _time.perf_counter()
        w: MjGreenhouseWorld = world  # type: ignore[assignment]
        r = self.renderer(w)
        if self._lut is None or self._key != id(w.model):
            self._lut = fruit_lookup(w.model, w.fruit_geom_ids)
            self._key = id(w.model)  # type: ignore[assignment]
        rf = r.render(w.data, rgb=self.rgb, depth=True, segmentation=True)
        gid = rf.geom_ids
        depth = rf.depth
        assert depth is not None
        n = len(w.fruit_geom_ids)
        fruit_img = np.where(gid >= 0, self._lut[np.maximum(gid, 0)], -1)
        stats = mask_statistics(fruit_img, n, depth)
        views, fractions = self._views(w, gid, depth)
        stats = replace(stats, fraction=fractions)
        dets = detections_from_stats(stats, min_pixels=self.min_pixels, labels=w.fruit_labels, fruit_ids=w.fruit_ids)
        self.last_stats, self.last_render = stats, rf
        w.record_capture(self.role)
        self.wall_s += _time.perf_counter() - t0
        self.n_captures += 1
        return TomatoFrame(self.name, t, self.model, dets, image=rf.rgb, depth=depth, arrival_s=t + self.latency_s,
                           views=views)

    def _views(self, w: MjGreenhouseWorld, gid: np.ndarray, depth: np.ndarray
               ) -> tuple[tuple[FruitView, ...], np.ndarray]:
        cam = self.model
        pose = optical_pose(w.model, w.data, self.mj_camera)
        du, dv = self._disc
        H, W = gid.shape
        rows_of_geom = w.occluder_rows
        centres = w.fruit_centres()
        fractions = np.zeros(len(centres))
        views = []
        for k, (tom, c_b) in enumerate(zip(w.greenhouse.tomatoes, centres, strict=True)):
            if not np.all(np.isfinite(c_b)):
                continue  # picked
            C = pose.apply_inverse(c_b)
            if C[2] <= 0.03:
                continue
            rad = tom.radius
            P = np.stack([C[0] + rad * du, C[1] + rad * dv, np.full_like(du, C[2])], -1)
            uv, _ = cam.project(P)
            col, row = np.rint(uv[:, 0]), np.rint(uv[:, 1])
            inside = (col >= 0) & (col < W) & (row >= 0) & (row < H)
            if not np.any(inside):
                continue
            ci, ri = col[inside].astype(int), row[inside].astype(int)
            g = gid[ri, ci]
            own = g == w.fruit_geom_ids[k]
            hidden = np.zeros((len(OCCLUDERS), du.shape[0]), bool)
            hidden[_BORDER_ROW] = ~inside
            occ_rows = np.where(own | (g < 0), -1, rows_of_geom[np.maximum(g, 0)])
            idx = np.flatnonzero(inside)
            for j in range(len(OCCLUDERS)):
                hidden[j, idx[occ_rows == j]] = True
            visible = ~np.any(hidden, axis=0)
            fractions[k] = float(visible.mean())
            surface = float("nan")
            if np.any(visible):
                v_idx = np.flatnonzero(visible)
                near = v_idx[int(np.argmin(du[v_idx] ** 2 + dv[v_idx] ** 2))]
                z = float(depth[int(row[near]), int(col[near])])
                surface = z if math.isfinite(z) else float(C[2]) - rad
            views.append(FruitView(tom.id, tom.ripe, tom.confidence_clear, uv, hidden, 2 * cam.fx * rad / C[2],
                                   float(C[2]), surface))
        return tuple(views), fractions


def build_greenhouse_model(setup: MjGreenhouseSetup, arm: TrueScaraArm, eth_pose: SE3
                           ) -> tuple[mujoco.MjModel, GreenhouseInfo, ArmInfo, tuple[str, ...]]:
    """Compile the greenhouse, the extra leaves, the SCARA of the true arm (position servos, the EIH camera with
    ``setup.rig.eih``) and the ETH camera (``setup.rig.eth``) at ``eth_pose``; returns the model, what the
    greenhouse and the arm created, and the extra leaves' geom names."""
    spec = mujoco.MjSpec()
    spec.option.timestep = setup.physics_dt
    spec.visual.quality.shadowsize = 0  # shadows off (speed)
    spec.visual.quality.numslices, spec.visual.quality.numstacks = setup.tessellation
    info = add_greenhouse(spec, setup.greenhouse)
    extra = []
    for i, lf in enumerate(setup.extra_leaves):
        name = f"extra_leaf_{i}"
        spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, group=GROUP_LEAF,
                                rgba=list(LEAF_RGBA), contype=PLANT_CONTYPE, conaffinity=PLANT_CONAFFINITY,
                                size=[lf.radius, _LEAF_HALF_THICKNESS_M, lf.radius],
                                pos=[float(c) for c in lf.centre])
        extra.append(name)
    rig = replace(setup.rig, eih_setback_m=arm.eih_setback_m)
    arm_info = add_scara(spec, arm.geometry, rig=rig, eih_yaw_error_rad=arm.eih_yaw_error_rad, camera=rig.eih,
                         actuator="position")
    add_camera(spec, ETH_MJ_CAMERA, setup.rig.eth, eth_pose)
    model = spec.compile()
    set_clip_planes(model, setup.near_m, setup.far_m)
    if setup.wrist_clearance_m is not None:
        clear_grasp_region(model, arm_info, setup.wrist_clearance_m)
    return model, info, arm_info, tuple(extra)


def clear_grasp_region(model: mujoco.MjModel, arm_info: ArmInfo, clearance_m: float) -> list[str]:
    """Shorten the last link's capsules so that they end ``clearance_m`` (m, caps included) behind the gripper
    reference point along the approach axis (the TCP site's z), on the compiled ``model``; a capsule entirely in
    front of that plane stops colliding. Returns the changed geom names.

    Why: the SCARA model's gripper reference point is its flange, at the END of the wrist link (``l3``), so the
    wrist capsule runs through the grasp centre between the jaws and would push every fruit away before the jaws
    close; a real gripper's wrist ends at the palm. The change is to the collision shape (and its drawing) only:
    masses and inertias are the compiled ones."""
    body = int(model.body(arm_info.link_bodies[-1]).id)
    sid = int(model.site(arm_info.tcp_site).id)
    if int(model.site_bodyid[sid]) != body:
        raise InvalidParameterError("the TCP site is not on the last link; clear_grasp_region needs it there")
    R_site = np.zeros(9)
    mujoco.mju_quat2Mat(R_site, model.site_quat[sid])
    axis_b = R_site.reshape(3, 3)[:, 2]  # approach axis in the body frame
    p_site = np.array(model.site_pos[sid], float)
    changed = []
    for g in range(model.ngeom):
        if int(model.geom_bodyid[g]) != body or model.geom_type[g] != mujoco.mjtGeom.mjGEOM_CAPSULE:
            continue
        Rg = np.zeros(9)
        mujoco.mju_quat2Mat(Rg, model.geom_quat[g])
        ax = Rg.reshape(3, 3)[:, 2]
        r, half = float(model.geom_size[g][0]), float(model.geom_size[g][1])
        c = np.array(model.geom_pos[g], float)
        a, b = c - half * ax, c + half * ax
        za, zb = float((a - p_site) @ axis_b), float((b - p_site) @ axis_b)
        if za > zb:
            a, b, za, zb = b, a, zb, za
        z_max = -float(clearance_m) - r  # the segment end whose cap ends at -clearance
        if zb <= z_max:
            continue
        if za >= z_max:
            model.geom_contype[g] = 0
            model.geom_conaffinity[g] = 0
            model.geom_rgba[g, 3] = 0.0
        else:
            b_new = a + (b - a) * (z_max - za) / (zb - za)
            model.geom_pos[g] = 0.5 * (a + b_new)
            model.geom_size[g][1] = 0.5 * float(np.linalg.norm(b_new - a))
            model.geom_rbound[g] = model.geom_size[g][1] + r
        changed.append(model.geom(g).name)
    return changed


class MjGreenhouseWorld:
    """The ``World`` stage of the tomato harvester on MuJoCo (``batch = 1``), with the interface the tomato stages
    read of :class:`~harvest_servo.worlds.tomato_world.TomatoWorld`: :meth:`apply`, :meth:`arm_feedback`,
    :meth:`eih_pose_true`, :meth:`record_capture`, :meth:`servo_time`, :meth:`truth`; and the one the rendered
    cameras read: ``model``, ``data``, ``fruit_geom_ids``, ``fruit_labels``, ``fruit_ids`` (the tomato ids).

    ``arm`` is the true arm (geometry, joint zero offsets, actuator model, EIH mount; its actuator state is the
    realised joint outputs and is advanced by every command), ``eth_pose`` the true ETH pose. ``step_hook`` is
    called every ``hook_period_s`` of physics time while the physics runs (video frames)."""

    batch = 1

    def __init__(self, setup: MjGreenhouseSetup, arm: TrueScaraArm, eth_pose: SE3, *,
                 gripper: GripperParameters | None = None, time_model: SimulatedTimeModel | None = None,
                 step_hook: Callable[[MjGreenhouseWorld], None] | None = None, hook_period_s: float = 0.2) -> None:
        self.setup = setup
        self.true_arm = arm
        self.eth_pose = eth_pose
        self.gripper = gripper or GripperParameters()
        self.time_model = time_model or SimulatedTimeModel()
        self.model, self.greenhouse, self.arm_info, self.extra_leaf_geoms = build_greenhouse_model(setup, arm,
                                                                                                   eth_pose)
        self.data = mujoco.MjData(self.model)
        self.arm: ArmBinding = self.arm_info.bind(self.model)
        m = self.model
        toms = self.greenhouse.tomatoes
        self.fruit_ids = [t.id for t in toms]
        self.fruit_geom_ids = [int(m.geom(t.geom).id) for t in toms]
        self.fruit_labels = [FruitClass.RIPE if t.ripe else FruitClass.UNRIPE for t in toms]
        self._fruit_of_geom = {g: t.id for g, t in zip(self.fruit_geom_ids, toms, strict=True)}
        leaf_geoms = [lf.geom for lf in self.greenhouse.leaves] + list(self.extra_leaf_geoms)
        self.leaf_geom_ids = np.array([int(m.geom(g).id) for g in leaf_geoms], int)
        self._kind, self._robot = self._geom_kinds()
        #: per geom: its row in ``OCCLUDERS`` when it hides a fruit (the cameras' sample test)
        self.occluder_rows = np.array([_ROW[OCCLUDER_OF_KIND[str(k)]] for k in self._kind], int)
        self._jaw_geoms = {int(m.geom(g).id) for g in self.arm_info.jaw_geom_names}
        self.step_hook = step_hook
        self.hook_period_s = require_positive("hook_period_s", hook_period_s)
        self._next_hook = 0.0
        self.physics_wall_s = 0.0
        self.hook_wall_s = 0.0
        self.picked: list[int] = []
        # the arm at the actuators' realised joints (+ offsets), jaws open, at rest
        q = self._target(self.true_arm.q_output)
        self.arm.set_q(m, self.data, q)
        self.arm.set_gripper(m, self.data, self.arm_info.max_opening_m)
        mujoco.mj_forward(m, self.data)
        self.contacts: Counter[str] = Counter()
        self.reset(None)

    # --- the World protocol ---------------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator | None) -> None:
        """Start an event: a new log and contact count; the physics state (arm, plants) carries on, the jaws are
        commanded open again (they open during the first move). Nothing random happens here."""
        del rng
        self._log: list[LogEntry] = []
        self._stage = HarvestStage.A
        self._last: MoveReport | None = None
        self._jaws: GraspContact | None = None
        self._leaf_contact = False
        self.contacts = Counter()
        self.event_start_s = float(self.data.time)
        self.arm.gripper(self.data, self.arm_info.max_opening_m)

    def apply(self, command: JointCommand) -> None:
        """Realise a joint-position command (None: hold, no physics) and close the jaws when asked (module doc)."""
        opening = getattr(command, "jaw_opening_m", None)
        if command.position is None:
            self._last = None
            return
        if opening is not None:
            self._stage = HarvestStage.B
        d = self.data
        q0 = self.arm.q(d)
        previous = np.array(d.ctrl[self.arm.actuator_ids], float)
        res = self.true_arm.actuate(np.asarray(command.position, float))
        target = self._target(res.q_output)
        duration, settled, hits, counts = self._move(target)
        q1 = self.arm.q(d)
        dq = q1 - q0
        # swallowed: the dead band kept a commanded joint still, or the servos were asked to move and nothing moved
        asked = np.abs(np.asarray(command.position, float) - (previous - self.true_arm.offsets)) > 1e-4
        stuck = bool(np.any(asked) and np.all(np.abs(dq[asked]) < 1e-5))
        swallowed = bool(np.any(res.swallowed)) or stuck
        position = self.arm.tcp_pose(d).t.copy()
        self._log.append(MjArmMove(self._stage, dq, hits, swallowed, position, duration_s=duration, settled=settled,
                                   model_time_s=self.time_model.move_time_s(dq), contacts=counts,
                                   residual=target - q1))
        self._last = MoveReport(swallowed, hits)
        if opening is not None:
            self._jaws, t_close, reached = self._close_jaws(float(opening))
            self._log.append(MjJawsClosed(float(opening), duration_s=t_close, reached_m=reached))
            self._stage = HarvestStage.C

    def step(self, dt: float) -> None:
        """The runner's tick: no physics (the physics runs inside :meth:`apply`)."""
        del dt

    @property
    def time_s(self) -> float:
        """Physics time since the world was built (s)."""
        return float(self.data.time)

    @property
    def event_time_s(self) -> float:
        """Physics time of the current event so far (s)."""
        return float(self.data.time) - self.event_start_s

    def truth(self) -> MjGreenhouseTruth:
        d = self.data
        tcp = self.arm.tcp_pose(d)
        heading = math.atan2(float(tcp.R[1, 2]), float(tcp.R[0, 2]))  # of the approach axis z_X
        return MjGreenhouseTruth(float(d.time), GripperPose(tcp.t.copy(), heading, tcp.R.copy()), self.eth_pose,
                                 self.eih_pose_true(), self.fruit_centres(), tuple(self.picked), tuple(self._log),
                                 dict(self.contacts), self._leaf_contact)

    # --- sensors, cameras, time -----------------------------------------------------------------------------
    def arm_feedback(self) -> ArmFeedback:
        """The arm's sensors after the last command (``control.scara_setpoint.ArmFeedback``)."""
        return ArmFeedback(self._last, self._leaf_contact, self._jaws)

    def eih_pose_true(self) -> SE3:
        return self.arm.camera_pose(self.model, self.data)

    def record_capture(self, role: CameraRole) -> None:
        """A camera took a detection now: logged for the time of (11)."""
        self._log.append(Capture(role, self._stage))

    def servo_time(self) -> ServoTime:
        """``t_0`` and ``t`` of (11) in simulated time for the event so far (s), from the log (as TomatoWorld)."""
        return servo_time(self._log, self.time_model)

    def fruit_centres(self) -> np.ndarray:
        """(N, 3) current fruit centres (m), NaN for picked fruit, in tomato-id order."""
        c = np.array(self.data.geom_xpos[self.fruit_geom_ids], float).reshape(-1, 3)
        for tid in self.picked:
            c[self.fruit_ids.index(tid)] = np.nan
        return c

    def cameras(self, *, eth_name: str = "eth", eih_name: str = "eih", rgb: bool = True,
                n_samples: int = 64) -> list[GreenhouseCamera]:
        """The two triggered rendered cameras of this world: the ETH at its true pose, the EIH on the gripper
        without the robot (``n_samples`` silhouette samples per fruit)."""
        rig = self.setup.rig
        return [GreenhouseCamera(rig.eth, ETH_MJ_CAMERA, name=eth_name, role=CameraRole.ETH, rgb=rgb,
                                 n_samples=n_samples),
                GreenhouseCamera(rig.eih, self.arm_info.camera_name, name=eih_name, role=CameraRole.EIH, rgb=rgb,
                                 hidden_groups=(ROBOT_GROUP,), n_samples=n_samples)]

    def set_joints(self, q_output: np.ndarray) -> None:
        """Put the arm at the joint outputs ``q_output`` (+ the true zero offsets) at rest, and the actuator model
        there too (tools and tests; no physics time passes)."""
        q = np.asarray(q_output, float)
        self.true_arm.actuators.reset(q)
        self.arm.set_q(self.model, self.data, self._target(q))

    @property
    def stem_natural_frequency_hz(self) -> float | None:
        """The tomatoes' pedicel-joint natural frequency (Hz; None when the fruit are welded)."""
        p = self.greenhouse.params
        return None if p.fruit_attachment is FruitAttachment.STATIC else float(p.tomato_frequency_hz)

    # --- mechanics ------------------------------------------------------------------------------------------
    def _target(self, q_output: np.ndarray) -> np.ndarray:
        """Servo targets for the realised joint outputs: + the true zero offsets, within the joint ranges."""
        return self.arm.chain.clamp(np.asarray(q_output, float) + self.true_arm.offsets)

    def _geom_kinds(self) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        prefix = self.arm_info.name + "_"
        last = self.arm_info.link_bodies[-1]
        last_id = int(m.body(last).id)
        hand_ids = {int(m.body(b).id) for b in (self.arm_info.hand_body, *self.arm_info.jaw_body_names)}
        kinds = np.full(m.ngeom, "other", dtype=object)
        robot = np.zeros(m.ngeom, bool)
        for i in range(m.ngeom):
            nm = m.geom(i).name
            body = int(m.geom_bodyid[i])
            if nm.startswith(prefix):
                robot[i] = True
                kinds[i] = "gripper" if (body == last_id or body in hand_ids) else "arm"
            elif nm.endswith("_pedicel") or nm.endswith("_petiole"):
                kinds[i] = "pedicel"
            elif nm.startswith("stem_"):
                kinds[i] = "stem"
            elif nm.startswith("truss_"):
                kinds[i] = "truss"
        for g in self.fruit_geom_ids:
            kinds[g] = "fruit"
        for g in self.leaf_geom_ids:
            kinds[g] = "leaf"
        for nm in self.greenhouse.support_geoms:
            kinds[int(m.geom(nm).id)] = "support"
        return kinds, robot

    def _physics_step(self, leaves: set[int], counts: Counter[str],
                      jaw_hits: set[tuple[int, int]] | None = None) -> None:
        m, d = self.model, self.data
        t0 = _time.perf_counter()
        mujoco.mj_step(m, d)
        n = d.ncon
        if n:
            g = np.array(d.contact.geom[:n], int).reshape(n, 2)
            r = self._robot[g]
            mask = r[:, 0] ^ r[:, 1]
            if np.any(mask):
                seen: set[str] = set()
                for a, b in g[mask]:
                    rob, other = (a, b) if self._robot[a] else (b, a)
                    key = f"{self._kind[rob]}-{self._kind[other]}"
                    seen.add(key)
                    if self._kind[other] == "leaf":
                        leaves.add(int(other))
                    if jaw_hits is not None and int(rob) in self._jaw_geoms:
                        jaw_hits.add((int(rob), int(other)))
                for key in seen:
                    counts[key] += 1
        self.physics_wall_s += _time.perf_counter() - t0
        if self.step_hook is not None and d.time + 1e-12 >= self._next_hook:
            self._next_hook = float(d.time) + self.hook_period_s
            t1 = _time.perf_counter()
            mujoco.mj_forward(m, d)
            self.step_hook(self)
            self.hook_wall_s += _time.perf_counter() - t1

    def _move(self, target: np.ndarray) -> tuple[float, bool, int, dict[str, int]]:
        """Ramp the servo targets to ``target``, then step until settled; returns the duration (s), whether it
        settled, the number of distinct leaves touched and the move's contact counts."""
        m, d, s = self.model, self.data, self.setup
        dt = m.opt.timestep
        ids = self.arm.actuator_ids
        start = np.array(d.ctrl[ids], float)
        t_start = float(d.time)
        leaves: set[int] = set()
        counts: Counter[str] = Counter()
        path = None
        if s.ramp and s.path is MovePath.CARTESIAN and float(np.max(np.abs(target - start))) > 1e-9:
            path = dogleg_path(self.true_arm.geometry, start, target, lateral_travel_m=s.lateral_travel_m,
                               travel_z_m=s.travel_z_m)
        if path is not None:
            steps = np.diff(np.vstack([start, path]), axis=0)
            travel = sum(self.time_model.move_time_s(dq) for dq in steps)
            n_ramp = max(1, math.ceil(travel / dt))
            lam = np.linspace(0.0, 1.0, path.shape[0] + 1)
            full = np.vstack([start, path])
            at = np.arange(1, n_ramp + 1) / n_ramp
            ramp = np.stack([np.interp(at, lam, full[:, j]) for j in range(full.shape[1])], axis=-1)
        else:
            n_ramp = max(1, math.ceil(self.time_model.move_time_s(target - start) / dt)) if s.ramp else 0
            at = np.arange(1, n_ramp + 1) / max(n_ramp, 1)
            ramp = start + at[:, None] * (target - start)
        for i in range(n_ramp):
            d.ctrl[ids] = ramp[i]
            self._physics_step(leaves, counts)
        d.ctrl[ids] = target
        rev = np.asarray(self.arm.chain.is_revolute, bool)
        limit = np.where(rev, s.settle_speed_rad_s, s.settle_speed_m_s)
        settled = self._settle(lambda: self.arm.qdot(d), limit, s.settle_timeout_s, leaves, counts)
        return float(d.time) - t_start, settled, len(leaves), dict(counts)

    def _settle(self, speeds: Callable[[], np.ndarray], limit: np.ndarray | float, timeout_s: float,
                leaves: set[int], counts: Counter[str], jaw_hits: set[tuple[int, int]] | None = None) -> bool:
        """Step until ``speeds()`` stay below ``limit`` for ``settle_steps`` steps (True) or ``timeout_s`` passes
        (False); then the kinematics, the contact counts and the leaf flag are brought up to date."""
        m, d, s = self.model, self.data, self.setup
        quiet, settled = 0, False
        t_end = float(d.time) + timeout_s
        while d.time < t_end - 1e-12:
            self._physics_step(leaves, counts, jaw_hits)
            quiet = quiet + 1 if np.all(np.abs(speeds()) < limit) else 0
            if quiet >= s.settle_steps:
                settled = True
                break
        mujoco.mj_forward(m, d)
        self.contacts.update(counts)
        if leaves:
            self._leaf_contact = True
        return settled

    def _close_jaws(self, opening_m: float) -> tuple[GraspContact, float, float]:
        """Close the jaws to ``opening_m`` (m, within the gripper's range), step until they stop; what lies between
        them (module docstring), the physics time (s) and the opening reached (m)."""
        d, s = self.data, self.setup
        t_start = float(d.time)
        self.arm.gripper(d, float(np.clip(opening_m, 0.0, self.arm_info.max_opening_m)))
        jaw_hits: set[tuple[int, int]] = set()
        leaves: set[int] = set()
        counts: Counter[str] = Counter()
        self._settle(lambda: d.qvel[self.arm.jaw_dof_adr], s.settle_speed_m_s, s.jaw_timeout_s, leaves, counts,
                     jaw_hits)
        reached = self.arm.gripper_opening(d)
        jaws = self._between_jaws(float(np.clip(opening_m, 0.0, self.arm_info.max_opening_m)), jaw_hits)
        if not jaws.stem_between:
            for tid in jaws.fruit_ids:
                self._pick(tid)
        return jaws, float(d.time) - t_start, reached

    def _between_jaws(self, opening_m: float, jaw_hits: set[tuple[int, int]]) -> GraspContact:
        """The kinematic world's jaw test (``TomatoWorld._close_jaws``, commanded opening) at the true TCP pose on
        the current positions; a fruit both jaws touched while closing is between them too, and a jaw contact with
        a stem or a leaf puts that between them."""
        touched: dict[int, set[int]] = {}
        for jaw, other in jaw_hits:
            touched.setdefault(other, set()).add(jaw)
        kinds = {str(self._kind[g]) for g in touched}
        tcp = self.arm.tcp_pose(self.data)
        pos = tcp.t
        region = JawRegion.at(pos, tcp.R, self.gripper, opening_m)
        ids = []
        centres = self.fruit_centres()
        for t, c, g in zip(self.greenhouse.tomatoes, centres, self.fruit_geom_ids, strict=True):
            if not np.all(np.isfinite(c)):
                continue
            if len(touched.get(g, ())) == 2 or region.holds_fruit(c, t.radius):
                ids.append(t.id)
        stem_in = "stem" in kinds or any(region.holds_stem(st.x, st.y, st.radius) for st in self.greenhouse.stems
                                         if st.z_bottom <= pos[2] <= st.z_top)
        leaf_in = "leaf" in kinds or any(region.holds_point(self.data.geom_xpos[g]) for g in self.leaf_geom_ids)
        return GraspContact(tuple(ids), stem_in, leaf_in)

    def _pick(self, tid: int) -> None:
        """Remove a picked fruit from the scene: no contacts, out of every camera's view."""
        if tid in self.picked:
            return
        g = self.fruit_geom_ids[self.fruit_ids.index(tid)]
        m = self.model
        m.geom_contype[g] = 0
        m.geom_conaffinity[g] = 0
        m.geom_rgba[g, 3] = 0.0
        m.geom_pos[g] = (0.0, 0.0, -100.0)
        self.picked.append(tid)
        mujoco.mj_forward(m, self.data)


def move_entries(log: Sequence[LogEntry]) -> list[MjArmMove]:
    """The physics moves of a log, in order."""
    return [e for e in log if isinstance(e, MjArmMove)]


def physics_durations(log: Sequence[LogEntry]) -> list[float]:
    """The physics duration (s) of every log entry that took physics time (moves and jaw closes), in order; their
    sum is the event's physics time."""
    return [float(e.duration_s) for e in log if isinstance(e, MjArmMove | MjJawsClosed)]


__all__ = ["ETH_MJ_CAMERA", "OCCLUDER_OF_KIND", "PLANT_KINDS", "ExtraLeaf", "GreenhouseCamera", "MjArmMove",
           "MjGreenhouseSetup", "MjGreenhouseTruth", "MjGreenhouseWorld", "MjJawsClosed", "MovePath",
           "build_greenhouse_model", "clear_grasp_region", "dogleg_path", "move_entries", "physics_durations",
           "scaled_camera", "scaled_rig"]
