"""Perception evaluation on rendered scenes: precision, recall, centroid and size-based depth errors per occlusion.

:func:`evaluate_perception` renders ``scenes`` seeded scenes per occlusion level and scores the detectors against
the renderer's ground truth:

* **Scenes.** ``citrus``: the seeded grove (:func:`~harvest_servo.worlds.mj.grove.add_grove`, its 120 canopy leaves)
  with a camera (:data:`~harvest_servo.cameras.pinhole.MEHTA_CIH` unless given, 320 x 240 px) placed
  0.35-0.6 m in front of the canopy (towards -x, +-0.1 m sideways and vertically) looking at a random fruit. The
  grove's own leaves grow along the branches behind the fruit and hardly occlude them, so the occlusion level
  is a density of *outer-canopy* leaves: leaf ellipsoids (the grove's leaf size and colour, geom group 1)
  scattered in a slab 0-15 cm in front of the fruit box, out of the fruit. Their count is
  ``n = -ln(1 - level) / CITRUS_LEAF_K`` (Beer-Lambert: the measured mean occluded fraction of the fruit in
  view follows ``1 - exp(-K n)``; ``K`` was fitted on seeds 0-7, noisy: hence the measured value)
  and the grove's own leaves are off (``n_leaves = 0``: they grow behind the fruit).
  ``greenhouse``: the seeded greenhouse
  (:func:`~harvest_servo.worlds.mj.greenhouse.add_greenhouse`) with the camera 0.35-0.6 m in front of the rack
  (towards -y) looking at a random front-row tomato; the level maps to ``leaves_per_plant`` through the table
  :data:`GREENHOUSE_LEAVES` (interpolated, calibrated the same way). Either way the *measured* mean occluded
  fraction is reported as ``occlusion_measured``.
* **Ground truth.** Per fruit its *full silhouette*: the exact image of its ellipsoid (sphere) under the pinhole
  camera (the projected dual quadric ``C* = P Q* P^T``, rasterised at the pixel centres), i.e. the fruit as if
  nothing hid it, *other fruit included*; its centroid is the true image centre of the whole fruit and its pixel
  count in the image the full area. The *visible* pixels are the fruit's own pixels in the segmentation render as
  seen (leaves, stems, branches and other fruit in front); visible fraction = visible / full (so a fruit half
  behind another fruit is 50 % visible: a cluster is occlusion, the renderer's ``visible_fraction`` keeps fruit in
  its second pass and would call it unoccluded). True depth: the centre's ``z`` in the optical frame.
  Fruit with fewer than ``min_pixels`` full pixels in the image are not in view; fruit whose full silhouette
  reaches the image border are *clipped*. Both are "don't care" (no detector can know their full size): a
  detection on one (matched to it, or with its centroid inside its silhouette) is neither a hit nor a false
  positive, and they are in no statistic.
* **Detectors.** ``color``: :class:`~harvest_servo.perception.color_detector.ColorDetector` on the RGB image
  (boundary fit on; ``area_px2`` the fitted full area, the visible area in ``extra``); ``segmentation``: the
  rendered-camera detector (:class:`~harvest_servo.perception.segmentation.SegmentationPerception`'s input), one
  detection per fruit with at least ``min_pixels`` visible pixels at the centroid / area of the visible silhouette.
* **Matching.** A detection can match a fruit when its centroid lies inside the fruit's full silhouette or
  within the fruit's projected radius of its centre; the assignment is the Hungarian one minimising the centroid
  distance (``scipy.optimize.linear_sum_assignment``). An unmatched detection is a false positive unless its
  centroid lies in a don't-care fruit's silhouette.
* **Metrics** per level and detector: precision, recall (all fruit in view), ``recall_70`` / ``precision_70``
  (fruit at least 70 % visible; detections matched to fruit less visible than that are left out of precision),
  centroid error median / p95 (px, matched detections against the full silhouette's centroid), median absolute depth
  error (%) of (5)-(6) (:func:`~harvest_servo.analysis.depth_from_size.depth_from_area`, the variety's mean size)
  from the detector's area and from the visible area ("without the fit"). Values that cannot be computed are
  ``None`` (the result is JSON-safe).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from harvest_servo.analysis.depth_from_size import CITRUS, FruitGeometry, depth_from_area
from harvest_servo.cameras.pinhole import MEHTA_CIH, PinholeCamera
from harvest_servo.errors import InvalidParameterError
from harvest_servo.perception.color_detector import CITRUS_RIPE

__all__ = ["CITRUS_LEAF_K", "DETECTORS", "GREENHOUSE_LEAVES", "TARGETS", "WORLDS", "ScoredScene",
           "evaluate_perception", "occluders_for_level", "render_scene"]

WORLDS = ("citrus", "greenhouse")
DETECTORS = ("color", "segmentation")
#: Beer-Lambert coefficient of the citrus outer-canopy leaves (per leaf; see the module docstring).
CITRUS_LEAF_K = 0.0016
#: (occlusion level, leaves_per_plant) of the greenhouse, interpolated linearly.
GREENHOUSE_LEAVES: tuple[tuple[float, int], ...] = (
    (0.0, 0), (0.15, 2), (0.3, 6), (0.45, 9), (0.7, 14), (0.8, 26), (0.92, 40))
#: The issue's targets.
TARGETS = {"precision_70_min": 0.95, "recall_70_min": 0.95, "centroid_px_median_max": 2.0,
           "depth_error_pct_median_unoccluded_max": 5.0, "depth_error_pct_median_at_30_max": 15.0}
_LEAF_SEMI = (0.03, 0.015, 0.0015)
_LEAF_RGBA = (0.10, 0.42, 0.12, 1.0)


def occluders_for_level(world: str, level: float) -> int:
    """Outer-canopy leaves (citrus) or ``leaves_per_plant`` (greenhouse) for an occlusion ``level`` in [0, 0.95]."""
    if not (isinstance(level, int | float) and math.isfinite(level) and 0.0 <= level <= 0.95):
        raise InvalidParameterError(f"occlusion level = {level!r} is outside the valid range [0, 0.95]")
    if world == "citrus":
        return round(-math.log(1.0 - level) / CITRUS_LEAF_K)
    lv, n = zip(*GREENHOUSE_LEAVES, strict=True)
    return round(float(np.interp(level, lv, n)))


@dataclass(frozen=True, eq=False)
class ScoredScene:
    """One rendered scene's ground truth: ``rgb (H, W, 3)``, per fruit ``(F,)`` visible / unoccluded pixels,
    ``centre_px (F, 2)`` (unoccluded centroid), ``radius_px``, ``depth_m`` (optical z), ``clipped``, ``owner
    (H, W)`` fruit index of the unoccluded pass (-1 elsewhere), ``visible_centroid_px``, the camera and the
    variety's mean geometry."""

    rgb: np.ndarray
    visible_px: np.ndarray
    unoccluded_px: np.ndarray
    centre_px: np.ndarray
    radius_px: np.ndarray
    depth_m: np.ndarray
    clipped: np.ndarray
    owner: np.ndarray
    visible_centroid_px: np.ndarray
    camera: PinholeCamera
    fruit: FruitGeometry
    silhouette: np.ndarray

    @property
    def fraction(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.unoccluded_px > 0, self.visible_px / np.maximum(self.unoccluded_px, 1), 0.0)


def _add_outer_leaves(spec: object, n: int, rng: np.random.Generator, box: tuple[np.ndarray, np.ndarray],
                      centres: np.ndarray, radii: np.ndarray) -> None:
    import mujoco

    lo, hi = np.asarray(box[0], float), np.asarray(box[1], float)
    body = spec.worldbody.add_body(name="outer_canopy")  # type: ignore[attr-defined]
    for k in range(n):
        for _ in range(30):
            pos = np.array([rng.uniform(lo[0] - 0.15, hi[0]), rng.uniform(lo[1] - 0.05, hi[1] + 0.05),
                            rng.uniform(lo[2] - 0.05, hi[2] + 0.05)])
            if np.all(np.linalg.norm(centres - pos, axis=1) > radii + _LEAF_SEMI[0] + 0.004):
                break
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        body.add_geom(name=f"outer_leaf_{k}", type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, pos=pos, quat=q,
                      size=np.asarray(_LEAF_SEMI) * rng.uniform(0.8, 1.2), group=1, rgba=list(_LEAF_RGBA),
                      contype=0, conaffinity=0)


def render_scene(world: str, level: float, seed: int, camera: PinholeCamera = MEHTA_CIH) -> ScoredScene:
    """Build, render and measure one scene of ``world`` at occlusion ``level`` from ``seed`` (module docstring)."""
    import mujoco

    from harvest_servo.worlds.mj.camera_model import add_camera, set_clip_planes
    from harvest_servo.worlds.mj.citrus_world import look_at
    from harvest_servo.worlds.mj.render import CameraRenderer

    if world not in WORLDS:
        raise InvalidParameterError(f"world = {world!r} is not one of {list(WORLDS)}")
    n_occ = occluders_for_level(world, level)
    rng = np.random.default_rng([seed, 7])
    spec = mujoco.MjSpec()
    spec.visual.quality.numslices, spec.visual.quality.numstacks = 28, 16
    if world == "citrus":
        from harvest_servo.worlds.mj.grove import GroveParams, add_grove

        info = add_grove(spec, GroveParams(n_fruit=6, n_leaves=0, seed=int(seed)))
        centres = np.array([f.rest_position_m for f in info.fruit], float)
        radii = np.array([max(f.semi_axes_m) for f in info.fruit], float)
        _add_outer_leaves(spec, n_occ, rng, info.params.fruit_box, centres, radii)
        geoms = [f.geom for f in info.fruit]
        fruit = CITRUS
        back = np.array([-1.0, 0.0, 0.0])
    else:
        from harvest_servo.worlds.mj.greenhouse import GreenhouseParams, add_greenhouse

        ginfo = add_greenhouse(spec, GreenhouseParams(seed=int(seed), leaves_per_plant=n_occ))
        front = [t for t in ginfo.tomatoes if t.row == 0] or list(ginfo.tomatoes)
        centres = np.array([t.centre for t in ginfo.tomatoes], float)
        radii = np.array([t.radius for t in ginfo.tomatoes], float)
        geoms = [t.geom for t in ginfo.tomatoes]
        d = 2.0 * float(np.mean(radii))
        fruit = FruitGeometry(d, d)
        back = np.array([0.0, -1.0, 0.0])
        target_idx = ginfo.tomatoes.index(front[int(rng.integers(len(front)))])
    if world == "citrus":
        target_idx = int(rng.integers(len(centres)))
    target = centres[target_idx]
    side = np.cross(back, [0.0, 0.0, 1.0])
    pos = target + back * rng.uniform(0.35, 0.6) + side * rng.uniform(-0.1, 0.1) + np.array(
        [0.0, 0.0, rng.uniform(-0.1, 0.1)])
    pose = look_at(pos, target)
    add_camera(spec, "eval_camera", camera, pose)
    model = spec.compile()
    set_clip_planes(model, 0.01, 10.0)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    gid = np.array([model.geom(g).id for g in geoms])
    lut = np.full(model.ngeom + 1, -1, np.int64)
    lut[gid] = np.arange(len(gid))
    geom_t = int(mujoco.mjtObj.mjOBJ_GEOM)
    with CameraRenderer(model, "eval_camera") as seen, \
            CameraRenderer(model, "eval_camera", geom_groups=(0, 4, 5)) as bare:
        f1 = seen.render(data, depth=False)
        f0 = bare.render(data, rgb=False, depth=False)
    F = len(gid)

    def owners(seg: np.ndarray) -> np.ndarray:
        obj = np.where(seg[..., 1] == geom_t, seg[..., 0], model.ngeom)
        return lut[np.clip(obj, 0, model.ngeom)]

    vis_own, own = owners(f1.seg), owners(f0.seg)
    H, W = own.shape
    vcount = np.bincount(vis_own[vis_own >= 0], minlength=F)[:F].astype(float)
    sil = np.zeros((F, H, W), bool)
    centre = np.full((F, 2), np.nan)
    vcentre = np.full((F, 2), np.nan)
    clipped = np.zeros(F, bool)
    rows, cols = np.mgrid[0:H, 0:W]
    for k in range(F):
        g = int(gid[k])
        sil[k], clipped[k] = _silhouette(camera, pose, data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3),
                                         _semi_axes(model, g), (H, W))
        if sil[k].any():
            centre[k] = cols[sil[k]].mean(), rows[sil[k]].mean()
        mv = vis_own == k
        if mv.any():
            vcentre[k] = cols[mv].mean(), rows[mv].mean()
    full = sil.reshape(F, -1).sum(1).astype(float)
    # the tessellated render is a little inside the exact silhouette: a visible count never exceeds the full one
    full = np.maximum(full, vcount)
    R, t = pose.R, pose.t
    z = (centres - t) @ R[:, 2]
    radius_px = camera.fx * radii / np.maximum(z, 1e-6)
    return ScoredScene(f1.rgb, vcount, full, centre, radius_px, z, clipped, own, vcentre, camera, fruit, sil)


def _semi_axes(model: object, g: int) -> np.ndarray:
    import mujoco

    size = np.asarray(model.geom_size[g], float)  # type: ignore[attr-defined]
    if int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_SPHERE):  # type: ignore[attr-defined]
        return np.full(3, size[0])
    return size


def _silhouette(camera: PinholeCamera, pose: object, centre_w: np.ndarray, R_w: np.ndarray, semi: np.ndarray,
                shape: tuple[int, int]) -> tuple[np.ndarray, bool]:
    """The exact image of an ellipsoid (centre, rotation, semi-axes in the world frame, m) seen from the optical
    frame ``pose`` (camera to world): the dual conic ``C* = P Q* P^T`` of the projected dual quadric, rasterised
    at the pixel centres. Returns the ``(H, W)`` mask and whether the silhouette reaches past the image border
    (``False`` and an empty mask for an ellipsoid behind the camera)."""
    H, W = shape
    K = np.array([[camera.fx, 0.0, camera.u0], [0.0, camera.fy, camera.v0], [0.0, 0.0, 1.0]])
    Rc, tc = np.asarray(pose.R, float), np.asarray(pose.t, float)  # type: ignore[attr-defined]
    P = K @ np.hstack([Rc.T, -(Rc.T @ tc)[:, None]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_w, centre_w
    Qd = T @ np.diag([*(np.asarray(semi, float) ** 2), -1.0]) @ T.T
    Cd = P @ Qd @ P.T
    mask = np.zeros((H, W), bool)
    if (Rc.T @ (np.asarray(centre_w) - tc))[2] <= float(np.max(semi)) or Cd[2, 2] >= 0:
        return mask, False  # behind / around the camera: not an ellipse in the image

    def span(i: int) -> tuple[float, float]:
        # tangent lines x_i = s: l = e_i - s e_3 with l^T C* l = 0
        a, b, c = Cd[2, 2], -2.0 * Cd[i, 2], Cd[i, i]
        disc = max(b * b - 4.0 * a * c, 0.0)
        r = sorted(((-b - np.sqrt(disc)) / (2 * a), (-b + np.sqrt(disc)) / (2 * a)))
        return float(r[0]), float(r[1])

    (u_lo, u_hi), (v_lo, v_hi) = span(0), span(1)
    clipped = u_lo < 0.0 or v_lo < 0.0 or u_hi > W - 1.0 or v_hi > H - 1.0
    a0, a1 = max(0, math.ceil(u_lo)), min(W - 1, math.floor(u_hi))
    b0, b1 = max(0, math.ceil(v_lo)), min(H - 1, math.floor(v_hi))
    if a0 > a1 or b0 > b1:
        return mask, clipped
    C = np.linalg.inv(Cd)
    uu, vv = np.meshgrid(np.arange(a0, a1 + 1, dtype=float), np.arange(b0, b1 + 1, dtype=float))
    x = np.stack([uu, vv, np.ones_like(uu)], -1)
    q = np.einsum("...i,ij,...j->...", x, C, x)
    c = Cd[:, 2] / Cd[2, 2]  # the centre: the pole of the line at infinity
    inside = np.sign(float(c @ C @ c))
    mask[b0:b1 + 1, a0:a1 + 1] = np.sign(q) == inside
    return mask, clipped


@dataclass(frozen=True)
class _Det:
    centroid: np.ndarray
    area: float
    visible_area: float


def _detect_color(scene: ScoredScene, world: str, rng: np.random.Generator) -> list[_Det]:
    from harvest_servo.perception.color_detector import FOLIAGE, STEM, TOMATO_RIPE, TOMATO_UNRIPE, ColorDetector

    classes = (CITRUS_RIPE,) if world == "citrus" else (TOMATO_RIPE, TOMATO_UNRIPE)
    out = []
    for b in ColorDetector(classes=classes, occluders=(FOLIAGE, STEM)).blobs(scene.rgb, rng=rng):
        if b.area_px2 >= 30.0:
            out.append(_Det(np.asarray(b.centroid_px, float), float(b.area_px2), float(b.visible_area_px2)))
    return out


def _detect_segmentation(scene: ScoredScene, min_pixels: float = 30.0) -> list[_Det]:
    return [_Det(scene.visible_centroid_px[k].copy(), float(scene.visible_px[k]), float(scene.visible_px[k]))
            for k in range(len(scene.visible_px)) if scene.visible_px[k] >= min_pixels]


def _inside(scene: ScoredScene, p: np.ndarray) -> np.ndarray:
    """``(F,) bool``: which fruit's full silhouette holds the pixel nearest to ``p`` (px)."""
    H, W = scene.owner.shape
    if not np.all(np.isfinite(p)):
        return np.zeros(len(scene.silhouette), bool)
    u, v = round(float(p[0])), round(float(p[1]))
    if not (0 <= u < W and 0 <= v < H):
        return np.zeros(len(scene.silhouette), bool)
    return scene.silhouette[:, v, u].copy()


def _match(dets: list[_Det], scene: ScoredScene, in_view: np.ndarray) -> dict[int, int]:
    """Detection index -> fruit index (Hungarian on the centroid distance among admissible pairs)."""
    from scipy.optimize import linear_sum_assignment

    fr = np.flatnonzero(in_view)
    if not dets or fr.size == 0:
        return {}
    big = 1e9
    cost = np.full((len(dets), fr.size), big)
    for i, d in enumerate(dets):
        inside = _inside(scene, d.centroid)
        for j, k in enumerate(fr):
            dist = float(np.linalg.norm(d.centroid - scene.centre_px[k]))
            if inside[k] or dist <= scene.radius_px[k]:
                cost[i, j] = dist
    ri, ci = linear_sum_assignment(cost)
    return {int(i): int(fr[j]) for i, j in zip(ri, ci, strict=True) if cost[i, j] < big}


def _stat(x: list[float], q: float) -> float | None:
    a = np.asarray(x, float)
    a = a[np.isfinite(a)]
    return float(np.percentile(a, q)) if a.size else None


def _ratio(a: int, b: int) -> float | None:
    return float(a / b) if b > 0 else None


def _round(x: float | None, nd: int = 4) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), nd)


def _score(world: str, level: float, detector: str, scenes: list[ScoredScene], seed: int,
           min_pixels: float) -> dict[str, object]:
    rng = np.random.default_rng([seed, 11])
    tp = fp = n_fruit = tp70 = n70 = n_det = 0
    cerr: list[float] = []
    derr: list[float] = []
    derr_vis: list[float] = []
    occl: list[float] = []
    for sc in scenes:
        in_view = sc.unoccluded_px >= min_pixels
        counted = in_view & ~sc.clipped
        frac = sc.fraction
        occl += list(1.0 - frac[counted])
        dets = _detect_color(sc, world, rng) if detector == "color" else _detect_segmentation(sc, min_pixels)
        match = _match(dets, sc, in_view)
        n_fruit += int(counted.sum())
        ge70 = counted & (frac >= 0.7)
        n70 += int(ge70.sum())
        for i, d in enumerate(dets):
            k = match.get(i)
            if k is None:
                if np.any(_inside(sc, d.centroid) & ~counted):
                    continue  # on a clipped or too small fruit: don't care
                fp += 1
                n_det += 1
                continue
            if sc.clipped[k]:
                continue  # don't care
            n_det += 1
            tp += 1
            if ge70[k]:
                tp70 += 1
            cerr.append(float(np.linalg.norm(d.centroid - sc.centre_px[k])))
            z = sc.depth_m[k]
            zh = float(depth_from_area(d.area, sc.camera, sc.fruit, validate=False))
            zv = float(depth_from_area(max(d.visible_area, 1e-9), sc.camera, sc.fruit, validate=False))
            derr.append(100.0 * abs(zh - z) / z)
            derr_vis.append(100.0 * abs(zv - z) / z)
    return {"occlusion": _round(level), "occlusion_measured": _round(float(np.mean(occl)) if occl else None),
        "detector": detector,
        "precision": _round(_ratio(tp, tp + fp)), "recall": _round(_ratio(tp, n_fruit)),
        "recall_70": _round(_ratio(tp70, n70)), "precision_70": _round(_ratio(tp70, tp70 + fp)),
        "centroid_px_median": _round(_stat(cerr, 50)), "centroid_px_p95": _round(_stat(cerr, 95)),
        "depth_error_pct_median": _round(_stat(derr, 50)),
        "depth_error_pct_median_without_fit": _round(_stat(derr_vis, 50)),
        "n_fruit": n_fruit, "n_fruit_70": n70, "n_detections": n_det, "n_false_positives": fp,
        "occluders": occluders_for_level(world, level), "scenes": len(scenes)}


def _targets(levels: list[dict[str, object]]) -> tuple[dict[str, object], list[str]]:
    missed: list[str] = []
    rows = [r for r in levels if r["detector"] == "color"]

    def check(name: str, value: object, ok: bool, why: str) -> None:
        if not ok:
            missed.append(f"{name}: {why}")

    for r in rows:
        lv = r["occlusion"]
        for key, lim in (("precision_70", TARGETS["precision_70_min"]), ("recall_70", TARGETS["recall_70_min"])):
            v = r[key]
            check(f"{key} at occlusion {lv}", v, v is None or v >= lim,  # type: ignore[operator]
                  f"{v} < {lim} (color detector, {r['n_fruit_70']} fruit >= 70 % visible, "
                  f"{r['n_false_positives']} false positives)")
        v = r["centroid_px_median"]
        check(f"centroid_px_median at occlusion {lv}", v, v is None or v <= TARGETS["centroid_px_median_max"],  # type: ignore[operator]
              f"{v} px > {TARGETS['centroid_px_median_max']} px (color detector)")
        v = r["depth_error_pct_median"]
        if lv == 0.0:
            lim = TARGETS["depth_error_pct_median_unoccluded_max"]
        elif lv is not None and abs(float(lv) - 0.3) < 1e-9:  # type: ignore[arg-type]
            lim = TARGETS["depth_error_pct_median_at_30_max"]
        else:
            continue
        check(f"depth_error_pct_median at occlusion {lv}", v, v is None or v <= lim,  # type: ignore[operator]
              f"{v} % > {lim} % (color detector with the boundary fit; part of it is the scene's fruit-size "
              "spread, which (5)-(6) with the mean size cannot know)")
    return dict(TARGETS), missed


def evaluate_perception(world: str, scenes: int, occlusions: Sequence[float], seed: int = 0,
                        detectors: Sequence[str] = DETECTORS, *, min_pixels: float = 30.0,
                        camera: PinholeCamera = MEHTA_CIH,
                        progress: Callable[[str], None] | None = None) -> dict[str, object]:
    """Score ``detectors`` on ``scenes`` seeded scenes of ``world`` per occlusion level (see the module docstring).
    Scene ``i`` of every level uses seed ``seed + i`` (same grove / greenhouse and camera; only the occluders
    change). Returns ``{"world", "scenes", "seed", "levels": [...], "targets": {...}, "missed": [...]}``."""
    if world not in WORLDS:
        raise InvalidParameterError(f"world = {world!r} is not one of {list(WORLDS)}")
    if isinstance(scenes, bool) or not isinstance(scenes, int | np.integer) or scenes < 1:
        raise InvalidParameterError(f"scenes = {scenes!r} must be an integer >= 1")
    levels_in = [float(x) for x in occlusions]
    if not levels_in:
        raise InvalidParameterError("occlusions must hold at least one level in [0, 0.95]")
    for x in levels_in:
        occluders_for_level(world, x)
    for d in detectors:
        if d not in DETECTORS:
            raise InvalidParameterError(f"detector {d!r} is not one of {list(DETECTORS)}")
    rows: list[dict[str, object]] = []
    for lv in levels_in:
        rendered = [render_scene(world, lv, int(seed) + i, camera) for i in range(int(scenes))]
        for det in detectors:
            rows.append(_score(world, lv, det, rendered, int(seed), min_pixels))
        if progress is not None:
            progress(f"occlusion {lv:g}: {scenes} scenes")
    targets, missed = _targets(rows)
    return {"world": world, "scenes": int(scenes), "seed": int(seed), "levels": rows, "targets": targets,
            "missed": missed}
