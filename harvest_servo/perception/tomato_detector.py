"""The occlusion-aware tomato detector of the Wang et al. simulation (Sect. III, V-D), as two perception stages.

A tomato camera (``worlds.tomato_cameras``) delivers a :class:`TomatoFrame`: per fruit in front of it a
:class:`FruitView`, its silhouette disc sampled at ``n`` points (px) with, per sample, which occluder kinds hide it
(a ray to the sample meets a leaf, a pedicel, the stem or another fruit first, or the sample falls outside the
image). The detector model turns a view into a box (:func:`assess_view`):

* visible fraction ``f_vis`` of the samples; centroid = mean of the visible samples (occlusion biases it);
* centre-weighted hidden fraction ``w_occ = sum_hidden w_j`` with ``w_j ~ exp(-r_j^2 / (2 sigma^2))`` on the unit
  disc (a detector is hurt most when the outline is broken across the fruit's centre);
* confidence ``c = max(0, c_clear - k_occ w_occ)``; the box is reported when ``f_vis >= min_visible`` and
  ``c >= min_confidence``; the main occluder is the kind with the largest weighted share (diagnostics only).

:class:`EthTomatoDetector` (ETH depth camera) outputs every reported box with its centroid noise and the depth
read-out at the centroid: the front surface ``z`` plus noise ``sigma_z = base + quad z^2`` (drawn per reported
box, depth first, then the two pixel-noise draws, in view order). :class:`EihTomatoDetector` (EIH 2-D camera) is
the seed's EIH pipeline: among the ripe boxes with ``c > 0.8`` the one nearest the image centre (Assumption 1 puts
the target near it) is output, with its centroid noise (two draws, only when a box is output); every other view is
returned as a not-output box (``valid = False``) for failure attribution. When the target falls below 0.8 a
background fruit can win: the seed's "altering output". Pixels in px, depths in m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

import numpy as np

from harvest_servo.errors import require_positive, require_range
from harvest_servo.stages.records import Detection, Frame, FruitClass


class OccluderKind(Enum):
    """What hides (part of) a fruit in a camera view; ``NONE`` for a clear view."""

    NONE = "none"
    PEDICEL = "pedicel"
    LEAF = "leaf"
    STEM = "stem"
    FRUIT = "fruit"
    IMAGE_BORDER = "image_border"

    def __str__(self) -> str:
        return self.name


#: Row order of :attr:`FruitView.hidden` (and the tie-break order of the main occluder).
OCCLUDERS: tuple[OccluderKind, ...] = (OccluderKind.PEDICEL, OccluderKind.LEAF, OccluderKind.STEM,
                                       OccluderKind.FRUIT, OccluderKind.IMAGE_BORDER)


def unit_disc(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` sunflower samples ``(du, dv)`` on the unit disc (the silhouette sampling pattern, equal areas)."""
    i = np.arange(n) + 0.5
    r = np.sqrt(i / n)
    th = i * math.pi * (3.0 - math.sqrt(5.0))
    return r * np.cos(th), r * np.sin(th)


@dataclass(frozen=True, eq=False)
class FruitView:
    """What a camera image shows of one fruit (before any detector): the ``n`` silhouette samples ``samples_px``
    (n, 2) on the :func:`unit_disc` pattern, ``hidden`` (len(OCCLUDERS), n) bool per occluder kind, the apparent
    diameter (px), the depth of the fruit centre and of its front surface along the optical axis (m), its colour
    class and ``confidence_clear`` (the detector's confidence on an unoccluded view of this fruit). ``fruit_id`` is
    simulation identity (never used for control)."""

    fruit_id: int
    ripe: bool
    confidence_clear: float
    samples_px: np.ndarray
    hidden: np.ndarray
    diameter_px: float
    centre_depth_m: float
    surface_depth_m: float


@dataclass(frozen=True, eq=False)
class TomatoFrame(Frame):
    """A tomato camera's frame: the per-fruit views (the image is not rendered)."""

    views: tuple[FruitView, ...] = ()


@dataclass(frozen=True)
class DetectorParameters:
    """occlusion_slope: confidence lost per unit of centre-weighted hidden fraction (k_occ); weight_sigma: width of
    the centre weighting on the unit disc; min_confidence: boxes below this are not reported at all; min_visible:
    the fraction of the disc that must be visible for a box; confidence_threshold: the seed's 0.8 (Sect. IV-A)."""

    occlusion_slope: float = 0.9
    weight_sigma: float = 0.5
    min_confidence: float = 0.3
    min_visible: float = 0.3
    confidence_threshold: float = 0.8

    def __post_init__(self) -> None:
        require_range("occlusion_slope", self.occlusion_slope, 0.0, 10.0)
        require_positive("weight_sigma", self.weight_sigma)
        require_range("min_confidence", self.min_confidence, 0.0, 1.0)
        require_range("min_visible", self.min_visible, 0.0, 1.0)
        require_range("confidence_threshold", self.confidence_threshold, 0.0, 1.0)


class ViewAssessment(NamedTuple):
    """The detector model applied to one view: centroid of the visible samples (px, noise-free), apparent diameter
    (px), centre depth (m), visible fraction, centre-weighted hidden fraction, confidence, main occluder, and
    whether a box is reported."""

    fruit_id: int
    m_px: np.ndarray
    diameter_px: float
    centre_depth_m: float
    visible_fraction: float
    weighted_hidden: float
    confidence: float
    occluder: OccluderKind
    reported: bool


@dataclass(frozen=True, eq=False)
class FruitDetection(Detection):
    """A detector box with the tomato detector's extra fields: apparent diameter (px), whether the detector model
    reports it, and the view's main occluder (simulation diagnostics for Sect. V-D attribution, never for control).
    """

    diameter_px: float = float("nan")
    reported: bool = False
    occluder: OccluderKind = OccluderKind.NONE


class OcclusionDetectorModel:
    """The detector model of :func:`assess_view` with its centre weights cached per sample count."""

    def __init__(self, params: DetectorParameters | None = None) -> None:
        self.params = params or DetectorParameters()
        self._weights: dict[int, np.ndarray] = {}

    def weights(self, n: int) -> np.ndarray:
        w = self._weights.get(n)
        if w is None:
            du, dv = unit_disc(n)
            s = self.params.weight_sigma
            w = np.exp(-(du * du + dv * dv) / (2 * s * s))
            w = w / w.sum()
            self._weights[n] = w
        return w

    def assess(self, view: FruitView) -> ViewAssessment:
        p = self.params
        w = self.weights(view.samples_px.shape[0])
        any_hidden = np.any(view.hidden, axis=0)
        vis = ~any_hidden
        vis_frac = float(vis.mean())
        w_hidden = float(w[any_hidden].sum())
        shares = [float(w[h].sum()) for h in view.hidden]
        occ = OCCLUDERS[int(np.argmax(shares))] if max(shares) > 0 else OccluderKind.NONE
        conf = max(0.0, view.confidence_clear - p.occlusion_slope * w_hidden)
        m = view.samples_px[vis].mean(axis=0) if vis.any() else np.array([np.nan, np.nan])
        reported = vis_frac >= p.min_visible and conf >= p.min_confidence
        return ViewAssessment(view.fruit_id, m, view.diameter_px, view.centre_depth_m, vis_frac, w_hidden, conf,
                              occ, reported)


def assess_view(view: FruitView, params: DetectorParameters | None = None) -> ViewAssessment:
    """The detector model on one view (see the module docstring)."""
    return OcclusionDetectorModel(params).assess(view)


def _label(ripe: bool) -> FruitClass:
    return FruitClass.RIPE if ripe else FruitClass.UNRIPE


class EthTomatoDetector:
    """Perception stage of the ETH depth camera: every reported box, centroid noise ``pixel_noise_px`` and the
    depth read-out at the centroid (front surface + noise ``base + quad z^2``, m)."""

    def __init__(self, params: DetectorParameters | None = None, pixel_noise_px: float = 1.0,
                 depth_noise_base_m: float = 0.002, depth_noise_quad_per_m: float = 0.008) -> None:
        self.model = OcclusionDetectorModel(params)
        self.pixel_noise_px = require_range("pixel_noise_px", pixel_noise_px, 0.0, 100.0)
        self.depth_noise_base_m = require_range("depth_noise_base_m", depth_noise_base_m, 0.0, 0.5)
        self.depth_noise_quad_per_m = require_range("depth_noise_quad_per_m", depth_noise_quad_per_m, 0.0, 1.0)

    def detect(self, frame: Frame, rng: np.random.Generator) -> tuple[Detection, ...]:
        out: list[Detection] = []
        for view in getattr(frame, "views", ()):
            a = self.model.assess(view)
            if not a.reported:
                continue
            z = view.surface_depth_m
            z_meas = z + rng.normal(0.0, self.depth_noise_base_m + self.depth_noise_quad_per_m * z * z)
            m = a.m_px + rng.normal(0.0, self.pixel_noise_px, 2)
            out.append(FruitDetection(m, float("nan"), True, confidence=a.confidence, label=_label(view.ripe),
                                      visible_fraction=a.visible_fraction, fruit_id=view.fruit_id,
                                      depth_m=float(z_meas), diameter_px=a.diameter_px, reported=True,
                                      occluder=a.occluder))
        return tuple(out)


class EihTomatoDetector:
    """Perception stage of the EIH camera (the seed's EIH pipeline): the ripe box with confidence above the threshold
    nearest the image centre is the output (``valid``), with centroid noise ``pixel_noise_px``; the other views come
    back as boxes that were not output (``valid = False``, noise-free centroids, for diagnostics)."""

    def __init__(self, params: DetectorParameters | None = None, pixel_noise_px: float = 1.5) -> None:
        self.model = OcclusionDetectorModel(params)
        self.pixel_noise_px = require_range("pixel_noise_px", pixel_noise_px, 0.0, 100.0)

    def detect(self, frame: Frame, rng: np.random.Generator) -> tuple[Detection, ...]:
        views = tuple(getattr(frame, "views", ()))
        assessed = [self.model.assess(v) for v in views]
        thr = self.model.params.confidence_threshold
        good = [i for i, (v, a) in enumerate(zip(views, assessed, strict=True))
                if a.reported and a.confidence > thr and v.ripe]
        chosen, m_chosen = -1, None
        if good and frame.model is not None:
            c = frame.model.principal_point
            chosen = min(good, key=lambda i: float(np.hypot(*(assessed[i].m_px - c))))
            m_chosen = assessed[chosen].m_px + rng.normal(0.0, self.pixel_noise_px, 2)
        out: list[Detection] = []
        for i, (v, a) in enumerate(zip(views, assessed, strict=True)):
            is_out = i == chosen
            out.append(FruitDetection(m_chosen if is_out else a.m_px, float("nan"), is_out, confidence=a.confidence,
                                      label=_label(v.ripe), visible_fraction=a.visible_fraction, fruit_id=v.fruit_id,
                                      diameter_px=a.diameter_px, reported=a.reported, occluder=a.occluder))
        return tuple(out)


__all__ = ["OCCLUDERS", "DetectorParameters", "EihTomatoDetector", "EthTomatoDetector", "FruitDetection",
           "FruitView", "OccluderKind", "OcclusionDetectorModel", "TomatoFrame", "ViewAssessment", "assess_view",
           "unit_disc"]
