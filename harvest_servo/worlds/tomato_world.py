"""Kinematic tomato-plant world for the dual-camera IBVS of Wang, Chu, Huang, Lian (Sect. III, V).

What is simulated (SI units; pixels in px):

* the SCARA arm (``robots.scara``) with its dislocation sources, commanded through its nominal IK;
* the ETH depth camera on the lift top (640x480, f = 390 px, D455-like) at its *true* pose (nominal pose plus
  the calibration error) and the EIH 2-D camera (640x480, f = 500 px) on the gripper, ``setback`` behind the
  gripper reference point on the approach axis, rotated about its optical axis by ``^F R_E`` (plus mount error);
* a plant scene: tomatoes (spheres, ripe or not, each with a pedicel: a capsule from the calyx), leaves
  (discs, facing the camera), the main stem (a vertical cylinder), background fruit;
* a detector model: each fruit is sampled on its silhouette disc; a sample is hidden when the ray to it meets
  a leaf, a pedicel, the stem or another fruit first, or falls outside the image. The centroid is that of the
  visible samples (occlusion biases it) plus pixel noise; the confidence is
  ``c = c_clear - k_occ * w_occ`` with ``w_occ`` the centre-weighted hidden fraction (a detector is hurt most
  when the fruit's outline is broken across its centre). The EIH pipeline outputs the ripe box with ``c > 0.8``
  nearest the image centre; when the target falls below 0.8 a background fruit can win (the seed's "altering output");
* ETH depth: the front surface at the centroid, with noise ``sigma = base + quad z^2``.

The four failure causes of Sect. V-D are mechanisms, not probabilities:
A) pedicel occlusion: the pedicel capsule crossing the target in the EIH view (mostly from the dislocated
   first viewpoint) drops c below 0.8; B) gripper motion: the gripper body (a capsule from the reference
   point back to the EIH camera) sweeps through a leaf, which is dragged along and stays against the body in
   front of the camera, hiding the target (and the fruit swings, which costs settling time);
C) foreign objects: at stage B the stem (or a leaf) lies between the open jaws, whose opening is chosen from
   the estimated fruit size; D) hardware: servo commands below the dead band do not move the joints, so the
   error can stay outside (8) (``robots.scara.ScaraActuators``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import InvalidParameterError, require_positive, require_range
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3, rot_z
from harvest_servo.perception.target_selection import EthDetection
from harvest_servo.robots.scara import MoveOutcome, ScaraRobot, forward_kinematics

#: ETH depth camera (RealSense-D455-like at 640x480) and EIH webcam (~65 deg HFOV) intrinsics (px).
ETH_CAMERA = PinholeCamera(390.0, 390.0, 320.0, 240.0, 640, 480)
EIH_CAMERA = PinholeCamera(500.0, 500.0, 320.0, 240.0, 640, 480)
#: ^B R_F of a camera looking along +y_B with image v pointing down (-z_B): x_F = x_B, y_F = -z_B, z_F = y_B.
R_B_LOOK_Y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
#: Nominal ETH pose in the base (m): on top of the lift, behind and above the arm.
ETH_POSE_NOMINAL = SE3(R_B_LOOK_Y, np.array([-0.20, -0.28, 0.70]))
#: The seed's initial gripper pose (Table I, k = 0), m.
HOME_POSITION = np.array([-0.368, 0.141, 0.36])


class OccluderKind(Enum):
    NONE = "none"
    PEDICEL = "pedicel"
    LEAF = "leaf"
    STEM = "stem"
    FRUIT = "fruit"
    IMAGE_BORDER = "image_border"


@dataclass(frozen=True)
class CameraRig:
    """Both cameras and their calibration (nominal = what the controller uses; true = the world)."""

    eth: PinholeCamera = ETH_CAMERA
    eih: PinholeCamera = EIH_CAMERA
    eth_pose_nominal: SE3 = ETH_POSE_NOMINAL
    eih_rotation_rad: float = -math.pi / 2  # ^F R_E about z (EIH aligned with the gripper frame {X})
    eih_setback_m: float = 0.10  # EIH optical centre behind the gripper reference point

    def __post_init__(self) -> None:
        require_range("eih_setback_m", self.eih_setback_m, 0.0, 0.5)

    def eth_pose_true(self, rotation_error: np.ndarray, translation_error: np.ndarray) -> SE3:
        return SE3(exp_so3(np.asarray(rotation_error, float)) @ self.eth_pose_nominal.R,
                    self.eth_pose_nominal.t + np.asarray(translation_error, float))


@dataclass(frozen=True)
class PlantParameters:
    """Distributions of one randomized plant scene (uniform ranges unless stated). Lengths m, angles rad.

    The target box is where the selected fruit's centre lies (in the base frame); truss mates hang next to it,
    background fruit 10-25 cm behind. Pedicel tilt is from the vertical, its azimuth uniform. Leaves: a Poisson
    count placed in front of the target (between the robot and the fruit). Stem: vertical, ``stem_gap`` from the
    fruit surface at a bearing measured from "directly behind the fruit" (+y_B)."""

    fruit_radius_m: tuple[float, float] = (0.026, 0.034)
    target_x_m: tuple[float, float] = (-0.34, -0.04)
    target_y_m: tuple[float, float] = (0.32, 0.40)
    target_z_m: tuple[float, float] = (0.42, 0.66)
    truss_mates: tuple[int, int] = (1, 3)
    background_fruit: tuple[int, int] = (1, 3)
    ripe_fraction: float = 0.6
    pedicel_length_m: tuple[float, float] = (0.02, 0.05)
    pedicel_radius_m: float = 0.005
    pedicel_tilt_rad: tuple[float, float] = (0.0, math.radians(75.0))
    leaf_count_mean: float = 2.0
    leaf_radius_m: tuple[float, float] = (0.025, 0.045)
    leaf_dx_m: tuple[float, float] = (-0.14, 0.14)
    leaf_dy_m: tuple[float, float] = (-0.16, -0.03)
    leaf_dz_m: tuple[float, float] = (-0.12, 0.12)
    stem_radius_m: float = 0.006
    stem_gap_m: tuple[float, float] = (0.003, 0.10)
    stem_bearing_rad: tuple[float, float] = (-math.radians(100.0), math.radians(100.0))
    confidence_clear: tuple[float, float] = (0.86, 0.97)

    def __post_init__(self) -> None:
        require_range("ripe_fraction", self.ripe_fraction, 0.0, 1.0)
        require_range("leaf_count_mean", self.leaf_count_mean, 0.0, 20.0)
        require_positive("pedicel_radius_m", self.pedicel_radius_m)
        require_positive("stem_radius_m", self.stem_radius_m)


@dataclass(frozen=True)
class DetectorParameters:
    """occlusion_slope: confidence lost per unit of centre-weighted hidden fraction; weight_sigma: width of the
    centre weighting on the unit disc; min_confidence: boxes below this are not reported at all;
    min_visible: the fraction of the disc that must be visible for a box; n_samples: disc samples."""

    occlusion_slope: float = 0.9
    weight_sigma: float = 0.5
    min_confidence: float = 0.3
    min_visible: float = 0.3
    confidence_threshold: float = 0.8
    n_samples: int = 64

    def __post_init__(self) -> None:
        require_range("occlusion_slope", self.occlusion_slope, 0.0, 10.0)
        require_positive("weight_sigma", self.weight_sigma)
        require_range("confidence_threshold", self.confidence_threshold, 0.0, 1.0)
        require_range("n_samples", self.n_samples, 8, 4096)


@dataclass(frozen=True)
class GripperParameters:
    """Two parallel jaws opening along x_B. jaw_length: along the approach; jaw_height: vertical extent;
    opening = estimated diameter + margin, clipped to [min, max]; body_radius: the gripper + EIH housing
    capsule used for leaf contact; leaf_drag_max: how far a petiole lets a leaf be dragged."""

    jaw_length_m: float = 0.08
    jaw_height_m: float = 0.03
    opening_margin_m: float = 0.02
    opening_range_m: tuple[float, float] = (0.03, 0.10)
    body_radius_m: float = 0.03
    leaf_drag_max_m: float = 0.10
    approach_m: float = 0.05

    def __post_init__(self) -> None:
        require_positive("jaw_length_m", self.jaw_length_m)
        require_positive("jaw_height_m", self.jaw_height_m)
        require_range("opening_margin_m", self.opening_margin_m, 0.0, 0.1)
        require_positive("body_radius_m", self.body_radius_m)

    def opening_for(self, diameter_m: float) -> float:
        lo, hi = self.opening_range_m
        return float(min(hi, max(lo, diameter_m + self.opening_margin_m)))


@dataclass
class Tomato:
    id: int
    centre: np.ndarray
    radius: float
    ripe: bool
    confidence_clear: float
    pedicel_tip: np.ndarray

    @property
    def calyx(self) -> np.ndarray:
        return self.centre + np.array([0.0, 0.0, self.radius])


@dataclass
class Leaf:
    centre: np.ndarray
    radius: float
    attach: np.ndarray  # where the petiole holds it (its rest position)
    hit: bool = False


@dataclass(frozen=True)
class Stem:
    x: float
    y: float
    radius: float


@dataclass
class PlantScene:
    tomatoes: list[Tomato]
    leaves: list[Leaf]
    stem: Stem
    intended_target: int = 0

    def by_id(self, tid: int) -> Tomato:
        for t in self.tomatoes:
            if t.id == tid:
                return t
        raise InvalidParameterError(f"tomato id {tid} is not in the scene (ids 0..{len(self.tomatoes) - 1})")


def _pedicel_tip(rng: np.random.Generator, calyx: np.ndarray, p: PlantParameters) -> np.ndarray:
    tilt = rng.uniform(*p.pedicel_tilt_rad)
    az = rng.uniform(0.0, 2 * math.pi)
    L = rng.uniform(*p.pedicel_length_m)
    return calyx + L * np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt)])


def make_tomato(tid: int, centre: np.ndarray, radius: float, ripe: bool, conf: float,
                pedicel_dir: np.ndarray, pedicel_length: float) -> Tomato:
    """A tomato with an explicit pedicel direction (unit, base frame) and length (m)."""
    c = np.asarray(centre, float)
    d = np.asarray(pedicel_dir, float)
    d = d / np.linalg.norm(d)
    return Tomato(tid, c, radius, ripe, conf, c + np.array([0, 0, radius]) + pedicel_length * d)


def sample_scene(rng: np.random.Generator, p: PlantParameters | None = None) -> PlantScene:
    """One random plant scene around a ripe intended target (whether it is selected is up to Sect. IV-A)."""
    p = p or PlantParameters()
    tomatoes: list[Tomato] = []

    def add(centre: np.ndarray, ripe: bool) -> bool:
        r = rng.uniform(*p.fruit_radius_m)
        for t in tomatoes:
            if np.linalg.norm(t.centre - centre) < t.radius + r + 0.004:
                return False
        calyx = centre + np.array([0.0, 0.0, r])
        tomatoes.append(Tomato(len(tomatoes), centre, r, ripe, rng.uniform(*p.confidence_clear),
                               _pedicel_tip(rng, calyx, p)))
        return True

    c0 = np.array([rng.uniform(*p.target_x_m), rng.uniform(*p.target_y_m), rng.uniform(*p.target_z_m)])
    add(c0, True)
    for _ in range(rng.integers(p.truss_mates[0], p.truss_mates[1] + 1)):
        for _try in range(10):
            c = c0 + np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.02, 0.05), rng.uniform(-0.08, 0.04)])
            if add(c, bool(rng.random() < p.ripe_fraction)):
                break
    for _ in range(rng.integers(p.background_fruit[0], p.background_fruit[1] + 1)):
        for _try in range(10):
            c = c0 + np.array([rng.uniform(-0.12, 0.12), rng.uniform(0.10, 0.25), rng.uniform(-0.12, 0.12)])
            if add(c, bool(rng.random() < p.ripe_fraction)):
                break
    leaves = []
    for _ in range(rng.poisson(p.leaf_count_mean)):
        c = c0 + np.array([rng.uniform(*p.leaf_dx_m), rng.uniform(*p.leaf_dy_m), rng.uniform(*p.leaf_dz_m)])
        leaves.append(Leaf(c.copy(), rng.uniform(*p.leaf_radius_m), c.copy()))
    r0 = tomatoes[0].radius
    gap = rng.uniform(*p.stem_gap_m)
    bearing = rng.uniform(*p.stem_bearing_rad)
    dist = r0 + p.stem_radius_m + gap
    stem = Stem(float(c0[0] + dist * math.sin(bearing)), float(c0[1] + dist * math.cos(bearing)), p.stem_radius_m)
    return PlantScene(tomatoes, leaves, stem, 0)


class TomatoView(NamedTuple):
    """What a camera makes of one fruit: centroid (px), apparent diameter (px), depth of its centre (m),
    visible fraction, centre-weighted hidden fraction, confidence, the main occluder, and the hidden fraction
    per occluder kind."""

    tomato_id: int
    m_px: np.ndarray
    diameter_px: float
    centre_depth_m: float
    visible_fraction: float
    weighted_hidden: float
    confidence: float
    occluder: OccluderKind
    reported: bool


class EihObservation(NamedTuple):
    """EIH pipeline output (the chosen box centroid, px, or None) and the target's view for diagnostics."""

    m_px: np.ndarray | None
    chosen_id: int | None
    target: TomatoView | None


class MoveReport(NamedTuple):
    outcome: MoveOutcome
    dq: np.ndarray
    leaves_hit: int


class GraspOutcome(Enum):
    GRASPED = "grasped"
    STEM_GRIPPED = "stem_gripped"
    LEAF_GRIPPED = "leaf_gripped"
    MISSED = "missed"


def _unit_disc(n: int) -> tuple[np.ndarray, np.ndarray]:
    i = np.arange(n) + 0.5
    r = np.sqrt(i / n)
    th = i * math.pi * (3.0 - math.sqrt(5.0))
    return r * np.cos(th), r * np.sin(th)


def _seg_dist(P: np.ndarray, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance between the segments [0, P_j] (rows of P) and [A, B], and the parameter s_j on [0, P_j]."""
    d1 = P
    d2 = B - A
    r = -A
    a = np.einsum("ij,ij->i", d1, d1)
    e = float(d2 @ d2)
    f = float(d2 @ r)
    c = d1 @ r
    b = d1 @ d2
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-15, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = (b * s + f) / e
        lo = t < 0.0
        hi = t > 1.0
        s = np.where(lo, np.clip(-c / a, 0.0, 1.0), np.where(hi, np.clip((b - c) / a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    diff = s[:, None] * d1 - (A + t[:, None] * d2)
    return np.sqrt(np.einsum("ij,ij->i", diff, diff)), s


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-18), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


@dataclass
class TomatoWorld:
    """One plant scene in front of the robot; ground truth plus the two camera models."""

    scene: PlantScene
    robot: ScaraRobot
    rng: np.random.Generator
    rig: CameraRig = field(default_factory=CameraRig)
    detector: DetectorParameters = field(default_factory=DetectorParameters)
    gripper: GripperParameters = field(default_factory=GripperParameters)
    pedicel_radius_m: float = 0.005

    def __post_init__(self) -> None:
        dz = self.robot.dislocation
        self.eth_pose_true = self.rig.eth_pose_true(np.array(dz.eth_rotation_error_rad),
                                                    np.array(dz.eth_translation_error_m))
        self._disc = _unit_disc(self.detector.n_samples)
        du, dv = self._disc
        s = self.detector.weight_sigma
        w = np.exp(-(du * du + dv * dv) / (2 * s * s))
        self._w = w / w.sum()

    # --- cameras -------------------------------------------------------------------------------------------
    def eih_pose_true(self) -> SE3:
        pose = self.robot.true_pose()
        R = pose.R @ rot_z(self.robot.dislocation.eih_yaw_error_rad)
        return SE3(R, pose.position - self.rig.eih_setback_m * pose.R[:, 2])

    def _views(self, cam: PinholeCamera, pose: SE3) -> list[TomatoView]:
        Rt = pose.R.T
        to_cam = lambda x: Rt @ (np.asarray(x, float) - pose.t)  # noqa: E731
        du, dv = self._disc
        tom = self.scene.tomatoes
        centres = [to_cam(t.centre) for t in tom]
        peds = [(to_cam(t.calyx), to_cam(t.pedicel_tip), self.pedicel_radius_m) for t in tom]
        st = self.scene.stem
        stem_seg = (to_cam(np.array([st.x, st.y, 0.0])), to_cam(np.array([st.x, st.y, 1.6])), st.radius)
        leaves = [(to_cam(lf.centre), lf.radius) for lf in self.scene.leaves]
        views = []
        for i, t in enumerate(tom):
            C = centres[i]
            if C[2] <= 0.03:
                continue
            P = np.stack([C[0] + t.radius * du, C[1] + t.radius * dv, np.full_like(du, C[2])], -1)
            hidden = {k: np.zeros(du.shape, bool) for k in OccluderKind}
            uv = np.stack([cam.u0 + cam.fx * P[:, 0] / P[:, 2], cam.v0 + cam.fy * P[:, 1] / P[:, 2]], -1)
            hidden[OccluderKind.IMAGE_BORDER] = ~cam.in_image(uv)
            for Lc, Lr in leaves:
                if Lc[2] <= 0.0 or Lc[2] >= C[2]:
                    continue
                hp = P[:, :2] * (Lc[2] / P[:, 2])[:, None]
                hidden[OccluderKind.LEAF] |= np.hypot(hp[:, 0] - Lc[0], hp[:, 1] - Lc[1]) < Lr
            for j, (A, B, rp) in enumerate(peds):
                if j != i and A[2] > C[2] + tom[j].radius + 0.06:
                    continue
                d, s = _seg_dist(P, A, B)
                hidden[OccluderKind.PEDICEL] |= (d < rp) & (s < 0.999) & (s > 0.05)
            d, s = _seg_dist(P, stem_seg[0], stem_seg[1])
            hidden[OccluderKind.STEM] |= (d < stem_seg[2]) & (s < 0.999)
            for j, Cj in enumerate(centres):
                if j == i or Cj[2] >= C[2] or Cj[2] <= 0:
                    continue
                # ray-sphere: distance of the other centre to the ray through each sample
                dirs = P / np.linalg.norm(P, axis=1)[:, None]
                proj = dirs @ Cj
                perp = np.linalg.norm(Cj[None, :] - proj[:, None] * dirs, axis=1)
                hidden[OccluderKind.FRUIT] |= (perp < tom[j].radius) & (proj > 0)
            any_hidden = np.zeros(du.shape, bool)
            for k in (OccluderKind.LEAF, OccluderKind.PEDICEL, OccluderKind.STEM, OccluderKind.FRUIT,
                      OccluderKind.IMAGE_BORDER):
                any_hidden |= hidden[k]
            vis = ~any_hidden
            vis_frac = float(vis.mean())
            w_hidden = float(self._w[any_hidden].sum())
            kinds = [OccluderKind.PEDICEL, OccluderKind.LEAF, OccluderKind.STEM, OccluderKind.FRUIT,
                     OccluderKind.IMAGE_BORDER]
            shares = [float(self._w[hidden[k]].sum()) for k in kinds]
            occ = kinds[int(np.argmax(shares))] if max(shares) > 0 else OccluderKind.NONE
            conf = max(0.0, t.confidence_clear - self.detector.occlusion_slope * w_hidden)
            m = uv[vis].mean(axis=0) if vis.any() else np.array([np.nan, np.nan])
            reported = vis_frac >= self.detector.min_visible and conf >= self.detector.min_confidence
            views.append(TomatoView(t.id, m, 2 * cam.fx * t.radius / C[2], float(C[2]), vis_frac, w_hidden,
                                    conf, occ, reported))
        return views

    def eth_detections(self) -> list[EthDetection]:
        """ETH detector output: centroids with noise, front-surface depth with range-dependent noise."""
        dz = self.robot.dislocation
        out = []
        for v in self._views(self.rig.eth, self.eth_pose_true):
            if not v.reported:
                continue
            t = self.scene.by_id(v.tomato_id)
            z = v.centre_depth_m - t.radius
            z_meas = z + self.rng.normal(0.0, dz.depth_sigma_m(z))
            m = v.m_px + self.rng.normal(0.0, dz.eth_pixel_noise_px, 2)
            out.append(EthDetection(float(m[0]), float(m[1]), float(z_meas), v.diameter_px, v.confidence, t.ripe,
                                    v.tomato_id))
        return out

    def eih_observe(self, target_id: int) -> EihObservation:
        """EIH pipeline: the ripe box with confidence above the threshold nearest the image centre (Assumption 1
        puts the target near it), no depth."""
        views = self._views(self.rig.eih, self.eih_pose_true())
        target = next((v for v in views if v.tomato_id == target_id), None)
        thr = self.detector.confidence_threshold
        good = [v for v in views if v.reported and v.confidence > thr and self.scene.by_id(v.tomato_id).ripe]
        if not good:
            return EihObservation(None, None, target)
        c = self.rig.eih.principal_point
        best = min(good, key=lambda v: float(np.hypot(*(v.m_px - c))))
        m = best.m_px + self.rng.normal(0.0, self.robot.dislocation.eih_pixel_noise_px, 2)
        return EihObservation(m, best.tomato_id, target)

    # --- motion --------------------------------------------------------------------------------------------
    def _body(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pose = forward_kinematics(self.robot.true, q + self.robot.offsets)
        return pose.position, pose.position - self.rig.eih_setback_m * pose.R[:, 2]

    def move_gripper(self, target_B: np.ndarray, n_path: int = 8) -> MoveReport:
        """Move (nominal IK, real actuators); leaves touched by the gripper body along the joint-space path are
        dragged and left resting against the body."""
        out = self.robot.move_to(target_B)
        q0, q1 = out.q_before, out.q_after
        hits = 0
        rb = self.gripper.body_radius_m
        for lf in self.scene.leaves:
            contact = rb + 0.5 * lf.radius
            touched = False
            for a in np.linspace(0.0, 1.0, n_path):
                A, B = self._body(q0 + a * (q1 - q0))
                if _point_segment_distance(lf.centre, B, A) < contact:
                    touched = True
                    break
            if touched:
                A, B = self._body(q1)
                ab = A - B
                tt = float(np.clip((lf.centre - B) @ ab / (ab @ ab), 0.0, 1.0))
                near = B + tt * ab
                dvec = lf.centre - near
                n = float(np.linalg.norm(dvec))
                if n < 1e-9:
                    dvec, n = np.array([0.0, 0.0, 1.0]), 1.0
                new = near + dvec / n * contact
                drag = new - lf.attach
                dn = float(np.linalg.norm(drag))
                if dn > self.gripper.leaf_drag_max_m:
                    new = lf.attach + drag * self.gripper.leaf_drag_max_m / dn
                lf.centre = new
                lf.hit = True
                hits += 1
        return MoveReport(out, q1 - q0, hits)

    def grasp(self, target_id: int, opening_m: float, command_B: np.ndarray) -> tuple[GraspOutcome, MoveReport]:
        """Stage B: from the converged command ``command_B`` (m) approach ``approach_m`` along +y_B and close
        jaws of the given opening (m)."""
        cmd = np.asarray(command_B, float) + np.array([0.0, self.gripper.approach_m, 0.0])
        rep = self.move_gripper(cmd)
        g = self.robot.true_pose()
        pos = g.position
        t = self.scene.by_id(target_id)
        half_w, half_l, half_h = 0.5 * opening_m, 0.5 * self.gripper.jaw_length_m, 0.5 * self.gripper.jaw_height_m
        # jaw axes: opening along the gripper y-axis (x_B nominally), approach z_X, height x_X
        R = g.R
        rel = R.T @ (t.centre - pos)  # (x_X: up, y_X: opening, z_X: approach)
        captured = abs(rel[1]) + 0.3 * t.radius < half_w and abs(rel[0]) < half_h + 0.5 * t.radius and \
            abs(rel[2]) < half_l
        st = self.scene.stem
        srel = R.T @ (np.array([st.x, st.y, pos[2]]) - pos)
        stem_in = abs(srel[1]) < half_w + st.radius and abs(srel[2]) < half_l + st.radius
        leaf_in = any(np.all(np.abs(R.T @ (lf.centre - pos)) < np.array([half_h, half_w, half_l]))
                      for lf in self.scene.leaves)
        if not captured:
            return GraspOutcome.MISSED, rep
        if stem_in:
            return GraspOutcome.STEM_GRIPPED, rep
        if leaf_in:
            return GraspOutcome.LEAF_GRIPPED, rep
        return GraspOutcome.GRASPED, rep

    def robot_command_position(self) -> np.ndarray:
        """The nominal-model position of the last joint command (what the controller believes)."""
        return forward_kinematics(self.robot.nominal, self.robot.actuators.motor).position

    def retrieve(self, home_B: np.ndarray = HOME_POSITION) -> MoveReport:
        """Stage C: back to the home (x, y) keeping the current height."""
        z = self.robot_command_position()[2]
        return self.move_gripper(np.array([home_B[0], home_B[1], z]))
