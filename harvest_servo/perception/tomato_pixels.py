"""Tomato perception from pixels for the two cameras of Wang, Chu, Huang, Lian (Sect. III, IV-A): the seed's HSV
filter and segmentation on the rendered (or real) RGB image instead of the detector *model* of
:mod:`~harvest_servo.perception.tomato_detector`, with the same output records, so the target estimator
(:class:`~harvest_servo.estimation.tomato_target.TomatoTargetEstimator`) and the event controller read them
unchanged.

* :class:`PixelEthTomatoDetector` (the ETH depth camera, Sect. IV-A): the colour detector
  (:mod:`~harvest_servo.perception.color_detector`, presets ``TOMATO_RIPE`` / ``TOMATO_UNRIPE``, leaves as
  occluders) on ``frame.image``; per blob a :class:`~harvest_servo.perception.tomato_detector.FruitDetection`:
  centroid = the blob's centre (the boundary-fitted centre of the full fruit where it is occluded, px), label
  ripe / unripe, ``confidence`` = :func:`fruit_confidence` (how sure the pixels make it that this is a whole
  fruit, on the scale of the seed's YOLOv5 score and its 0.8: the centre-weighted fraction of the fitted full-fruit
  disc that is the blob's own fruit colour, as the detector model's ``c_clear - k_occ w_occ``; not the colour
  detector's shape score, solidity x fit quality, which splits touching unoccluded fruit at 0.3-0.6 and gives a
  well-fitted half-hidden fruit ~1), ``diameter_px`` = the major full axis, ``depth_m`` = the seed's "median depth
  over the fruit's mask" made robust (:func:`mask_depth_m`: the dominant depth mode of the mask's pixels, so leaf or
  background pixels that leak into the mask do not move it, and its median over the mask's centre,
  ``inner_fraction`` of the radius: the front surface, the depth at the centroid that the model's read-out gives
  and the back-projection (1)-(3) with its standoff and approach distances expects). Sect. IV-A's selection
  (ripe, > 0.8, lowest ``v_F`` in ``S_i``) is the estimator's.
* :class:`PixelEihTomatoDetector` (the EIH 2-D camera): among the ripe blobs with confidence above the threshold
  (the seed's 0.8) the one whose centre is nearest the principal point (Assumption 1 puts the target near it) is
  the output (``valid``); every other blob comes back not output (``valid = False``).

Simulation bookkeeping (never read by a controller): where the frame carries the simulator's per-fruit views
(:class:`~harvest_servo.perception.tomato_detector.TomatoFrame`, built from the rendered segmentation), each blob
gets the ``fruit_id`` of the view with the most visible silhouette samples inside its mask and that view's main
occluder (:class:`~harvest_servo.perception.tomato_detector.OcclusionDetectorModel`); the EIH stage also returns,
for each view no blob matched, a not-output record with confidence 0 (its occluder and identity), so the
estimator's identity check and the failure attribution of Sect. V-D (A pedicel, B leaf, ...) work as with the
model. Without views ``fruit_id = -1`` (the identity check is ``UNKNOWN``). No noise is added: the image is the
measurement. Pixels in px (OpenCV convention, pixel centres at integers), depths in m.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import Enum

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_range
from harvest_servo.perception.color_detector import (
    FOLIAGE,
    TOMATO_RIPE,
    TOMATO_UNRIPE,
    Blob,
    ColorDetector,
    ColorThresholds,
)
from harvest_servo.perception.tomato_detector import FruitDetection, FruitView, OccluderKind, OcclusionDetectorModel
from harvest_servo.stages.records import Detection, Frame, FruitClass

__all__ = ["CONFIDENCE_CLEAR", "CONFIDENCE_OCCLUSION_SLOPE", "CONFIDENCE_SIGMA", "PixelEihTomatoDetector",
           "PixelEthTomatoDetector", "PixelTomatoParameters", "TomatoPerception", "blob_fruit_id", "fruit_confidence",
           "mask_depth_m", "pixel_tomato_stages"]


class TomatoPerception(Enum):
    """Which tomato perception a rendered run uses: ``COLOR`` the colour detector on the pixels (this module),
    ``MODEL`` the seed's confidence model on the simulator's views (:mod:`~harvest_servo.perception.tomato_detector`).
    """

    COLOR = "color"
    MODEL = "model"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class PixelTomatoParameters:
    """confidence_threshold: the seed's 0.8 (EIH output; the ETH selection applies its own); min_area_px: blobs
    with a smaller full area (px^2) are dropped (at 640x480; scale it with the resolution squared); depth_gap_m:
    two depths of a mask farther apart than this (sorted) belong to different modes (:func:`mask_depth_m`);
    inner_fraction: the depth is the mode's median over the pixels within this fraction of the radius of the
    centre;
    ripe / unripe / occluders: the colour classes."""

    confidence_threshold: float = 0.8
    min_area_px: float = 30.0
    depth_gap_m: float = 0.01
    inner_fraction: float = 0.35
    ripe: ColorThresholds = TOMATO_RIPE
    unripe: ColorThresholds = TOMATO_UNRIPE
    occluders: tuple[ColorThresholds, ...] = (FOLIAGE,)

    def __post_init__(self) -> None:
        require_range("confidence_threshold", self.confidence_threshold, 0.0, 1.0)
        require_range("min_area_px", self.min_area_px, 0.0, 1e9)
        require_range("depth_gap_m", self.depth_gap_m, 0.0, 1.0, lo_open=True)
        require_range("inner_fraction", self.inner_fraction, 0.0, 1.0)
        for name in ("ripe", "unripe"):
            if not isinstance(getattr(self, name), ColorThresholds):
                raise InvalidParameterError(f"{name} = {getattr(self, name)!r} must be ColorThresholds")


def mask_depth_m(depths: np.ndarray, gap_m: float = 0.01, inner: np.ndarray | None = None) -> float:
    """The fruit's depth from the depth pixels of its mask (m): the finite, positive values sorted and split into
    modes wherever two neighbours differ by more than ``gap_m``; the median of the mode with the most pixels (the
    nearest on a tie). A sphere's pixels form one mode (its depth varies continuously over ``r``), a leaf in front
    or background behind at the mask's rim form others. ``inner`` (bool, the shape of ``depths``): take the median
    over those pixels of the mode only (at least 3 of them; e.g. the mask's centre, whose depth is the front
    surface's, the depth at the centroid that the controller's back-projection expects). NaN when no pixel has a
    depth."""
    z_all = np.asarray(depths, float).ravel()
    ok = np.isfinite(z_all) & (z_all > 0)
    z = np.sort(z_all[ok])
    if z.size == 0:
        return float("nan")
    cuts = np.flatnonzero(np.diff(z) > gap_m) + 1
    modes = np.split(z, cuts)
    best = max(range(len(modes)), key=lambda i: (modes[i].size, -i))
    mode = modes[best]
    if inner is not None:
        sel = np.asarray(inner, bool).ravel() & ok
        zi = z_all[sel]
        zi = zi[(zi >= mode[0]) & (zi <= mode[-1])]
        if zi.size >= 3:
            return float(np.median(zi))
    return float(np.median(mode))


#: The pixel detector's confidence on a whole, unoccluded ripe tomato (the model's ``confidence_clear``, drawn per
#: fruit in 0.86-0.97) and the confidence it loses per unit of centre-weighted hidden fraction (its ``k_occ``) on
#: the unit disc with its centre weighting of width ``sigma``: a whole fruit scores 0.95, one hidden over more than
#: ~17 % of its centre-weighted disc falls to 0.8 and below, a half-hidden one to ~0.5.
CONFIDENCE_CLEAR = 0.95
CONFIDENCE_OCCLUSION_SLOPE = 0.9
CONFIDENCE_SIGMA = 0.5


def fruit_confidence(blob: Blob, image_shape: tuple[int, ...], *, clear: float = CONFIDENCE_CLEAR,
                     slope: float = CONFIDENCE_OCCLUSION_SLOPE, sigma: float = CONFIDENCE_SIGMA) -> float:
    """How sure the pixels make it that ``blob`` is a whole fruit, on the scale of the seed's 0.8 (the detector
    model's ``c = c_clear - k_occ w_occ``, :mod:`~harvest_servo.perception.tomato_detector`): ``w_occ`` is the
    centre-weighted fraction (weights ``exp(-rho^2 / (2 sigma^2))``, ``rho`` = distance / radius) of the blob's
    fitted full-fruit disc (centre ``centroid_px``, radius a quarter of the two full axes' sum) that is *not* the
    blob's own fruit-coloured pixels: hidden by a leaf, a stem, another fruit, or outside the image. A disc that
    does not hold the blob (a fit too small for it, a shape that is no fruit's) is discounted by the fraction of
    the blob's pixels outside it. In [0, 1]; 0 for a blob without a finite fit."""
    c = np.asarray(blob.centroid_px, float)
    ax = np.asarray(blob.axes_px, float)
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(ax))):
        return 0.0
    r = 0.25 * float(ax[0] + ax[1])
    if r <= 0.5:
        return 0.0
    x0, x1 = int(np.floor(c[0] - r)), int(np.ceil(c[0] + r)) + 1
    y0, y1 = int(np.floor(c[1] - r)), int(np.ceil(c[1] + r)) + 1
    uu = (np.arange(x0, x1, dtype=float) - c[0]) / r
    vv = (np.arange(y0, y1, dtype=float) - c[1]) / r
    rho2 = vv[:, None] ** 2 + uu[None, :] ** 2
    disc = rho2 <= 1.0
    w = np.where(disc, np.exp(-rho2 / (2.0 * sigma * sigma)), 0.0)
    # the blob's own pixels over the disc's window (pixels outside the image or the blob's box: not the fruit's)
    own = np.zeros(disc.shape, bool)
    u0, v0, bw, bh = blob.bbox
    H, W = int(image_shape[0]), int(image_shape[1])
    a0, b0 = max(x0, u0, 0), max(y0, v0, 0)
    a1, b1 = min(x1, u0 + bw, W), min(y1, v0 + bh, H)
    if a0 < a1 and b0 < b1:
        own[b0 - y0:b1 - y0, a0 - x0:a1 - x0] = blob.mask[b0 - v0:b1 - v0, a0 - u0:a1 - u0]
    total = float(w.sum())
    if total <= 0:
        return 0.0
    hidden = float(w[disc & ~own].sum()) / total
    # the blob's pixels the disc (grown by 1.5 px) leaves out
    m = np.asarray(blob.mask, bool)
    n = int(np.count_nonzero(m))
    spill = 0.0
    if n:
        rr, cc = np.nonzero(m)
        d = np.hypot(cc + u0 - c[0], rr + v0 - c[1])
        spill = float(np.count_nonzero(d > r + 1.5)) / n
    return float(np.clip((clear - slope * hidden) * (1.0 - spill), 0.0, 1.0))


def blob_fruit_id(blob: Blob, views: Sequence[FruitView]) -> int:
    """The index into ``views`` of the fruit whose visible silhouette samples fall most often inside the blob's
    mask (-1 when none does): simulation bookkeeping, never used for control."""
    u0, v0, w, h = blob.bbox
    best, best_n = -1, 0
    for i, view in enumerate(views):
        vis = ~np.any(view.hidden, axis=0)
        if not np.any(vis):
            continue
        uv = np.rint(view.samples_px[vis]).astype(int)
        c, r = uv[:, 0] - u0, uv[:, 1] - v0
        inside = (c >= 0) & (c < w) & (r >= 0) & (r < h)
        n = int(np.count_nonzero(blob.mask[r[inside], c[inside]])) if np.any(inside) else 0
        if n > best_n:
            best, best_n = i, n
    return best


class _PixelTomatoStage:
    """The colour detector and the bookkeeping shared by both stages; ``fruit_confidence`` (default True): the
    records' confidence is :func:`fruit_confidence`, else the colour detector's shape score (the former one)."""

    def __init__(self, params: PixelTomatoParameters | None = None) -> None:
        self.params = params or PixelTomatoParameters()
        p = self.params
        self.detector = ColorDetector(classes=(p.ripe, p.unripe), occluders=tuple(p.occluders),
                                      min_area_px=p.min_area_px)
        self.model = OcclusionDetectorModel()
        self.fruit_confidence = True

    def _records(self, frame: Frame, rng: np.random.Generator, *, with_depth: bool
                 ) -> tuple[list[FruitDetection], list[FruitView]]:
        """One record per kept blob (``valid = True``), and the views no blob matched."""
        if frame.image is None:
            return [], list(getattr(frame, "views", ()))
        views = list(getattr(frame, "views", ()))
        depth = frame.depth if with_depth else None
        image_shape = np.shape(frame.image)
        out: list[FruitDetection] = []
        matched: set[int] = set()
        for b in self.detector.blobs(frame.image, None, rng):
            if b.area_px2 < self.params.min_area_px or not np.all(np.isfinite(b.centroid_px)):
                continue
            z = float("nan")
            if depth is not None:
                u0, v0, w, h = b.bbox
                rr, cc = np.nonzero(b.mask)
                r_px = 0.5 * float(np.max(b.axes_px)) if np.all(np.isfinite(b.axes_px)) else 0.0
                centre = np.asarray(b.centroid_px, float) - (u0, v0)
                inner = np.hypot(cc - centre[0], rr - centre[1]) <= self.params.inner_fraction * r_px
                z = mask_depth_m(np.asarray(depth)[v0:v0 + h, u0:u0 + w][rr, cc], self.params.depth_gap_m, inner)
            i = blob_fruit_id(b, views)
            fid, occ = -1, OccluderKind.NONE
            if i >= 0:
                matched.add(i)
                fid, occ = views[i].fruit_id, self.model.assess(views[i]).occluder
            diameter = float(np.max(b.axes_px)) if np.all(np.isfinite(b.axes_px)) else float("nan")
            conf = fruit_confidence(b, image_shape) if self.fruit_confidence else float(b.confidence)
            out.append(FruitDetection(np.asarray(b.centroid_px, float).copy(), float(b.area_px2), True,
                                      axes_px=np.asarray(b.axes_px, float).copy(),
                                      confidence=conf, label=b.label,
                                      visible_fraction=float(min(1.0, b.visible_area_px2 / b.area_px2)),
                                      fruit_id=fid, depth_m=z, diameter_px=diameter, reported=True,
                                      occluder=occ))
        return out, [v for i, v in enumerate(views) if i not in matched]


class PixelEthTomatoDetector(_PixelTomatoStage):
    """Perception stage of the ETH depth camera from pixels (module docstring): every kept ripe and unripe blob
    with its mask's depth; no draws from ``rng`` except the colour detector's RANSAC."""

    def detect(self, frame: Frame, rng: np.random.Generator) -> tuple[Detection, ...]:
        out, _ = self._records(frame, rng, with_depth=True)
        return tuple(out)


class PixelEihTomatoDetector(_PixelTomatoStage):
    """Perception stage of the EIH camera from pixels (module docstring): the ripe blob above the threshold
    nearest the principal point is output (``valid``), first; the other blobs and the unmatched views follow, not
    output."""

    def detect(self, frame: Frame, rng: np.random.Generator) -> tuple[Detection, ...]:
        recs, unmatched = self._records(frame, rng, with_depth=False)
        thr = self.params.confidence_threshold
        good = [i for i, d in enumerate(recs) if d.label is FruitClass.RIPE and float(d.confidence) > thr]
        chosen = -1
        if good and frame.model is not None:
            c = np.asarray(frame.model.principal_point, float)
            chosen = min(good, key=lambda i: float(np.hypot(*(np.asarray(recs[i].centroid_px) - c))))
        out: list[Detection] = []
        for i, d in enumerate(recs):
            rec = FruitDetection(d.centroid_px, d.area_px2, i == chosen, axes_px=d.axes_px, confidence=d.confidence,
                                 label=d.label, visible_fraction=d.visible_fraction, fruit_id=d.fruit_id,
                                 depth_m=d.depth_m, diameter_px=d.diameter_px, reported=True, occluder=d.occluder)
            if i == chosen:
                out.insert(0, rec)
            else:
                out.append(rec)
        for v in unmatched:
            a = self.model.assess(v)
            out.append(FruitDetection(a.m_px, float("nan"), False, confidence=0.0,
                                      label=FruitClass.RIPE if v.ripe else FruitClass.UNRIPE,
                                      visible_fraction=a.visible_fraction, fruit_id=v.fruit_id,
                                      diameter_px=a.diameter_px, reported=False, occluder=a.occluder))
        return tuple(out)


def pixel_tomato_stages(eth_camera: str = "eth", eih_camera: str = "eih", *, resolution_scale: float = 1.0,
                        params: PixelTomatoParameters | None = None
                        ) -> dict[str, PixelEthTomatoDetector | PixelEihTomatoDetector]:
    """Both pixel stages by camera name, ``min_area_px`` scaled by ``resolution_scale ** 2`` (the cameras render
    at that fraction of 640x480)."""
    s = require_range("resolution_scale", resolution_scale, 0.05, 4.0)
    p = params or PixelTomatoParameters()
    p = replace(p, min_area_px=p.min_area_px * s * s)
    return {eth_camera: PixelEthTomatoDetector(p), eih_camera: PixelEihTomatoDetector(p)}
