"""Colour detection of fruit from pixels: HSV thresholds, morphology, contours, a boundary fit for occluded fruit
and a split of touching fruit into their fruit circles.

The pipeline follows the seeds' classical detectors: Mehta 2016 (footnote 1, Sect. 8) thresholds the image by
colour and analyses the blob's perimeter / shape to recover partly occluded or clustered citrus, and estimates the
depth from the fruit's image size (5)-(6); Wang et al. filter the tomato image in HSV and segment it. Per frame:

1. RGB -> HSV (OpenCV units: ``H`` in [0, 179] = degrees / 2, ``S`` and ``V`` in [0, 255]); one binary mask per
   :class:`ColorThresholds` (a hue range with ``h_lo > h_hi`` wraps around ``H = 0``, for red), cleaned by a
   morphological opening (``open_px``) and closing (``close_px``, elliptic kernels; it fills specular highlights).
2. External contours of each mask (holes filled); per blob the pixel area (px^2), the centroid of its pixels
   (px, OpenCV convention: pixel centres at integer coordinates) and the full axes of the equal-moment ellipse.
3. Boundary points (:mod:`~harvest_servo.perception.boundary_fit`): the blob's contour points next to the image
   border or to an *occluder* (a pixel of another colour class, another fruit, or an ``occluders`` colour such as
   :data:`FOLIAGE` / :data:`STEM`, within ``occluder_margin_px``; occluder colours that a fruit class also takes
   are that class's) are not the fruit's own outline; the rest are *trusted*.
4. A *complete* fruit (at most ``min_occluded_fraction`` of its contour untrusted and one ellipse through 90 % of
   its contour within ``complete_tol_px``) is reported as seen, unless it is elongated (equal-moment axes ratio >
   ``max_elongation``: a stem or a twig, not a fruit).
5. Otherwise the blob's *fruit circles* are fitted one after another (RANSAC circles on the trusted points the
   previous circles leave, at most ``max_fruit_per_blob``): a circle is a fruit's when its radius is at least
   ``split_min_radius_px`` and not much larger than the blob, its inliers cover ``min_arc_coverage`` of the angles
   around it *along one arc* (about one inlier per px of the arc they span, so that a big circle touching several
   fruit is not one), and ``min_fit_support`` of its disc is fruit or occluder (not background). Two or more circles
   split the cluster (touching or overlapping fruit of one colour): each pixel goes to the nearest circle
   (distance / radius), each piece is a fruit with its circle's centre and axes. One circle: the boundary fit of
   an occluded fruit (a RANSAC ellipse replaces it where fewer than ``circle_min_inliers`` of the trusted points
   fit it and they cover ``ellipse_min_coverage`` of the angles), kept when its disc holds ``min_fit_explained``
   of the blob. No circle: the blob is kept (unfitted, half confidence) only if compact (solidity >= 0.8, not
   elongated): stems and thin junk are rejected by their shape. The fit gives the full fruit's centre and axes and
   the equivalent full area ``pi/4 a b`` (px^2) that keeps the size-based depth (5)-(6) usable; the visible area
   and centroid stay in :class:`Blob` / ``Detection.extra``.
6. Fragments (``merge_fragments``): a blob whose pixels lie inside the fitted disc of a larger fitted blob of the
   same class is a piece of that fruit (a twig or a leaf across it) and joins it. ``split_peak`` and
   ``split_solidity`` are accepted for compatibility (the former watershed split) and not used.

``Blob.centroid_px`` / ``Detection.centroid_px`` is the **fitted centre of the full fruit** where a fit was made
(better for control: occlusion does not move it) and the visible centroid otherwise; ``area_px2`` is the full
(fitted) area, or the visible pixel count of an unoccluded fruit; ``axes_px`` the full axes (major first).
``occluded_fraction`` is the untrusted fraction of the contour, or ``1 - visible / full area`` for a piece of a
split cluster.
``confidence = solidity x (inlier ratio of the fit, or how well the equal-moment ellipse's area explains the pixel
count)``, in [0, 1]. ``depth_m`` is the median of a depth image over the blob's pixels (m), NaN without one.

The presets are tuned on the project's rendered colours (MuJoCo headlight plus a directional light, no
shadows): the grove's citrus ``FRUIT_RGBA = (1.0, 0.55 +- 0.08, 0.05)`` renders at ``H`` 13-30, ``S >= 200``, ``V``
down to ~55 on the shaded side (the grove's bark and tan ground share the hue at ``S`` 100-159, outside
:data:`CITRUS_RIPE`); the greenhouse's ripe tomato ``(0.80, 0.10, 0.07)`` at ``H`` 0-2, ``S >= 150``; the unripe
tomato ``(0.35, 0.62, 0.18)`` at ``H`` 45-49, ``S >= 140`` and the stems ``(0.38, 0.52, 0.20)`` at ``H`` 42-44
(hence :data:`TOMATO_UNRIPE` from ``H`` 45; measured on 6 greenhouse scenes); leaves ``(0.16, 0.42, 0.12)`` / the
grove's ``(0.10, 0.42, 0.12)`` at ``H`` 56-62 and grey backgrounds at ``S <= 10``. Real photographs need their own
thresholds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache

import cv2
import numpy as np

from harvest_servo.errors import InvalidMeasurementError, InvalidParameterError, require_range
from harvest_servo.perception.boundary_fit import (
    EDGE_OFFSET_PX,
    CircleFit,
    _near_circle,
    contour_bend,
    ellipse_residual,
    fit_circle_ransac,
    fit_ellipse_ransac,
    trusted_contour_points,
)
from harvest_servo.stages.records import Detection, Frame, FruitClass

__all__ = ["CITRUS_RIPE", "FOLIAGE", "STEM", "TOMATO_RIPE", "TOMATO_UNRIPE", "Blob", "ColorDetector", "ColorThresholds",
           "detect_color"]


@dataclass(frozen=True)
class ColorThresholds:
    """An HSV box in OpenCV units: ``h_lo, h_hi`` in [0, 179] (degrees / 2; ``h_lo > h_hi`` wraps around 0, e.g.
    red ``170 .. 7``), ``s_lo <= s_hi`` and ``v_lo <= v_hi`` in [0, 255]. ``label`` is the class of the fruit it
    finds, ``name`` names it in logs. Bad values raise :class:`~harvest_servo.errors.InvalidParameterError`
    naming the field."""

    name: str
    h_lo: int
    h_hi: int
    s_lo: int = 0
    s_hi: int = 255
    v_lo: int = 0
    v_hi: int = 255
    label: FruitClass = FruitClass.RIPE

    def __post_init__(self) -> None:
        for f, hi in (("h_lo", 179), ("h_hi", 179), ("s_lo", 255), ("s_hi", 255), ("v_lo", 255), ("v_hi", 255)):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise InvalidParameterError(f"{f} = {v!r} must be an integer in [0, {hi}] (OpenCV HSV units)")
            require_range(f, v, 0, hi)
        if self.s_lo > self.s_hi:
            raise InvalidParameterError(f"s_lo = {self.s_lo} exceeds s_hi = {self.s_hi}; need s_lo <= s_hi")
        if self.v_lo > self.v_hi:
            raise InvalidParameterError(f"v_lo = {self.v_lo} exceeds v_hi = {self.v_hi}; need v_lo <= v_hi")
        if not isinstance(self.label, FruitClass):
            raise InvalidParameterError(f"label = {self.label!r} must be a FruitClass")

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        """``(H, W) uint8`` (0 / 255): the pixels of ``hsv`` (OpenCV HSV, uint8) inside the box."""
        if self.h_lo <= self.h_hi:
            return cv2.inRange(hsv, (self.h_lo, self.s_lo, self.v_lo), (self.h_hi, self.s_hi, self.v_hi))
        a = cv2.inRange(hsv, (self.h_lo, self.s_lo, self.v_lo), (179, self.s_hi, self.v_hi))
        b = cv2.inRange(hsv, (0, self.s_lo, self.v_lo), (self.h_hi, self.s_hi, self.v_hi))
        return cv2.bitwise_or(a, b)


#: Ripe citrus (orange), the grove's fruit colour. ``S >= 170``: the grove's bark (0.36, 0.25, 0.15) and tan ground
#: render inside the hue range at ``S`` 100-159 (``V`` <= 143) and are not fruit; the fruit render at ``S >= 208``
#: (1st percentile) and down to ``V`` ~55 on their shaded side, hence ``V >= 60``.
CITRUS_RIPE = ColorThresholds("citrus_ripe", 8, 34, 170, 255, 60, 255, FruitClass.RIPE)
#: Ripe tomato (red; the hue range wraps around H = 0).
TOMATO_RIPE = ColorThresholds("tomato_ripe", 170, 7, 100, 255, 50, 255, FruitClass.RIPE)
#: Unripe tomato (light green; below the leaves' hue, above the stems' ``H`` 42-44).
TOMATO_UNRIPE = ColorThresholds("tomato_unripe", 45, 52, 70, 255, 50, 255, FruitClass.UNRIPE)
#: Leaves (darker, bluer green): an occluder class, not a fruit.
FOLIAGE = ColorThresholds("foliage", 53, 90, 60, 255, 30, 255, FruitClass.FRUIT)
#: Stems, pedicels and green twigs (yellow-green, ``H`` 42-44 rendered: the greenhouse's ``(0.38, 0.52, 0.20)``,
#: the grove's twigs ``(0.30, 0.40, 0.15)``): an occluder class. Where it overlaps a fruit class (the ``H`` 45 of
#: :data:`TOMATO_UNRIPE`) the class wins: occluder pixels are those of no fruit class.
STEM = ColorThresholds("stem", 36, 45, 90, 255, 30, 255, FruitClass.FRUIT)


@dataclass(frozen=True, eq=False)
class Blob:
    """One detected fruit (px, px^2; see the module docstring for which centroid / area / axes are reported).

    ``centroid_px (2,)``, ``area_px2``, ``axes_px (2,)`` (major first) describe the full fruit; ``visible_*`` the
    visible silhouette; ``bbox = (u, v, w, h)`` and ``mask (h, w) bool`` its pixels; ``contour (N, 2)`` px."""

    label: FruitClass
    class_name: str
    centroid_px: np.ndarray
    area_px2: float
    axes_px: np.ndarray
    visible_centroid_px: np.ndarray
    visible_area_px2: float
    visible_axes_px: np.ndarray
    angle_deg: float
    solidity: float
    confidence: float
    fitted: bool
    fit_inlier_ratio: float
    occluded_fraction: float
    touches_border: bool
    split: bool
    bbox: tuple[int, int, int, int]
    mask: np.ndarray = field(repr=False)
    contour: np.ndarray = field(repr=False)
    depth_m: float = float("nan")


@lru_cache(maxsize=32)
def _kernel(px: int) -> np.ndarray | None:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (px, px)) if px > 1 else None


def _clean(mask: np.ndarray, open_px: int, close_px: int) -> np.ndarray:
    k = _kernel(open_px)
    if k is not None:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, k)
    k = _kernel(close_px)
    if k is not None:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, k)
    return mask


def _moments(mask: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, float]:
    """Pixel count, centroid (in ``mask``'s coordinates), full equal-moment axes (major first), angle (deg)."""
    m = cv2.moments(mask, binaryImage=True)
    a = m["m00"]
    if a <= 0:
        return 0.0, np.array([np.nan, np.nan]), np.array([np.nan, np.nan]), float("nan")
    c = np.array([m["m10"] / a, m["m01"] / a])
    cov = np.array([[m["mu20"], m["mu11"]], [m["mu11"], m["mu02"]]]) / a
    w, v = np.linalg.eigh(cov)
    axes = 4.0 * np.sqrt(np.maximum(w[::-1], 0.0))
    ang = float(np.degrees(np.arctan2(v[1, 1], v[0, 1])))
    return float(a), c, axes, ang


def _coverage(points: np.ndarray, centre: np.ndarray, bins: int = 36) -> float:
    """Fraction of ``bins`` angular sectors around ``centre`` that hold at least one of ``points``."""
    if len(points) == 0:
        return 0.0
    ang = np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0])
    occupied = np.bincount(((ang + np.pi) / (2 * np.pi) * bins).astype(int) % bins, minlength=bins) > 0
    return float(occupied.mean())


@dataclass(frozen=True)
class _Params:
    open_px: int
    close_px: int
    keep_area_px: float
    boundary_fit: bool
    fit_model: str
    occluder_margin_px: int
    min_occluded_fraction: float
    ellipse_min_coverage: float
    circle_min_inliers: float
    ransac_iterations: int
    ransac_tol_px: float
    split_touching: bool
    split_solidity: float
    split_peak: float
    split_min_radius_px: float
    complete_tol_px: float
    min_arc_coverage: float
    max_fruit_per_blob: int
    max_elongation: float
    min_fit_support: float
    min_fit_explained: float
    merge_fragments: bool


def _check_params(p: _Params) -> None:
    require_range("open_px", p.open_px, 0, 99)
    require_range("close_px", p.close_px, 0, 99)
    require_range("keep_area_px", p.keep_area_px, 0.0, 1e9)
    if p.fit_model not in ("auto", "circle", "ellipse"):
        raise InvalidParameterError(f"fit_model = {p.fit_model!r} is not one of 'auto', 'circle', 'ellipse'")
    require_range("occluder_margin_px", p.occluder_margin_px, 0, 99)
    require_range("min_occluded_fraction", p.min_occluded_fraction, 0.0, 1.0)
    require_range("ellipse_min_coverage", p.ellipse_min_coverage, 0.0, 1.0)
    require_range("circle_min_inliers", p.circle_min_inliers, 0.0, 1.0)
    require_range("ransac_iterations", p.ransac_iterations, 1, 1e5)
    require_range("ransac_tol_px", p.ransac_tol_px, 0.0, 1e3, lo_open=True)
    require_range("split_solidity", p.split_solidity, 0.0, 1.0)
    require_range("split_peak", p.split_peak, 0.0, 1.0, lo_open=True, hi_open=True)
    require_range("split_min_radius_px", p.split_min_radius_px, 0.0, 1e4)
    require_range("complete_tol_px", p.complete_tol_px, 0.0, 1e3, lo_open=True)
    require_range("min_arc_coverage", p.min_arc_coverage, 0.0, 1.0)
    require_range("max_fruit_per_blob", p.max_fruit_per_blob, 1, 100)
    require_range("max_elongation", p.max_elongation, 1.0, 1e3)
    require_range("min_fit_support", p.min_fit_support, 0.0, 1.0)
    require_range("min_fit_explained", p.min_fit_explained, 0.0, 1.0)


#: Contour points either side of a point for its bend (:func:`~harvest_servo.perception.boundary_fit.contour_bend`)
#: and the sagitta (px) above which the contour is convex there (a circle of radius up to ~50 px at 8 points).
_BEND_WINDOW = 8
_CONVEX_SAGITTA_PX = 0.6

#: Inliers per px of the arc they span (a contour has about 0.8: 1 per axis step, 1/sqrt(2) per diagonal one).
_MIN_ARC_DENSITY = 0.6


def _disc(shape: tuple[int, int], centre: np.ndarray, r: float, offset: tuple[int, int]) -> np.ndarray:
    """``shape`` bool mask of the pixels within ``r`` of ``centre`` (image px; the mask's corner at ``offset``)."""
    h, w = shape
    uu = np.arange(w, dtype=float) + offset[0] - centre[0]
    vv = np.arange(h, dtype=float) + offset[1] - centre[1]
    return (vv[:, None] ** 2 + uu[None, :] ** 2) <= r * r


class _Known:
    """The pixels of a class or occluder colour (``union``, whole image, uint8 0/1), plus the components of no
    known colour that are in front of the blob (``extra[lab]``: a lookup of the labels ``lab`` of
    :func:`_unknown`), read window by window (the full mask is never built)."""

    __slots__ = ("extra", "lab", "union")

    def __init__(self, union: np.ndarray, lab: np.ndarray | None = None, extra: np.ndarray | None = None) -> None:
        self.union, self.lab, self.extra = union, lab, extra

    @property
    def shape(self) -> tuple[int, int]:
        return self.union.shape  # type: ignore[return-value]

    def window(self, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
        """``union | extra[lab]`` over rows ``y0:y1``, columns ``x0:x1`` (uint8 0/1)."""
        u = self.union[y0:y1, x0:x1]
        if self.extra is None or self.lab is None:
            return u
        return u | self.extra[self.lab[y0:y1, x0:x1]].view(np.uint8)


def _support(centre: np.ndarray, r: float, known_px: _Known, piece_roi: np.ndarray, roi_off: tuple[int, int]
             ) -> float:
    """Fraction of a fitted disc's in-image pixels that are fruit of this class or a known occluder (the rest is
    background the fruit would cover: the fit is not this fruit's); 1 for a disc entirely outside the image."""
    H, W = known_px.shape
    x0, y0 = max(0, int(np.floor(centre[0] - r))), max(0, int(np.floor(centre[1] - r)))
    x1, y1 = min(W, int(np.ceil(centre[0] + r)) + 1), min(H, int(np.ceil(centre[1] + r)) + 1)
    if x0 >= x1 or y0 >= y1:
        return 1.0
    disc = _disc((y1 - y0, x1 - x0), centre, r, (x0, y0))
    n = int(np.count_nonzero(disc))
    if n == 0:
        return 1.0
    known = known_px.window(y0, y1, x0, x1) > 0
    # the blob itself (a piece of a split blob is not in ``union`` as "other"; it is fruit of this class)
    u0, v0 = roi_off
    ph, pw = piece_roi.shape
    a0, b0 = max(x0, u0), max(y0, v0)
    a1, b1 = min(x1, u0 + pw), min(y1, v0 + ph)
    if a0 < a1 and b0 < b1:
        known[b0 - y0:b1 - y0, a0 - x0:a1 - x0] |= piece_roi[b0 - v0:b1 - v0, a0 - u0:a1 - u0] > 0
    return float(np.count_nonzero(disc & known) / n)


class _Explained:
    """Fraction of the blob's pixels (``piece``, its corner at ``off`` in the image) inside at least one of the
    discs added so far (each grown by ``slack_px``); each disc is rasterised over its own bounding box only."""

    def __init__(self, piece: np.ndarray, off: tuple[int, int], slack_px: float = 1.5) -> None:
        self.m = piece > 0
        self.n = max(1, int(np.count_nonzero(self.m)))
        self.inside = np.zeros(piece.shape, bool)
        self.off, self.slack = off, slack_px

    def add(self, centre: np.ndarray, r: float) -> float:
        """Add the disc (``centre`` image px, radius ``r`` + slack) and return the explained fraction."""
        R = r + self.slack
        h, w = self.m.shape
        cu, cv = float(centre[0]) - self.off[0], float(centre[1]) - self.off[1]
        if np.isfinite(cu) and np.isfinite(cv) and np.isfinite(R):
            x0, x1 = max(0, int(np.floor(cu - R)) - 1), min(w, int(np.ceil(cu + R)) + 2)
            y0, y1 = max(0, int(np.floor(cv - R)) - 1), min(h, int(np.ceil(cv + R)) + 2)
            if x0 < x1 and y0 < y1:
                self.inside[y0:y1, x0:x1] |= _disc((y1 - y0, x1 - x0), centre, R,
                                                   (self.off[0] + x0, self.off[1] + y0))
        else:  # a non-finite disc: rasterise it over the whole piece as before (NaN compares False)
            self.inside |= _disc((h, w), centre, R, self.off)
        return float(np.count_nonzero(self.inside & self.m) / self.n)


def _explained(piece: np.ndarray, centres: list[np.ndarray], radii: list[float], off: tuple[int, int],
               slack_px: float = 1.5) -> float:
    """Fraction of the blob's pixels inside at least one of the discs (grown by ``slack_px``)."""
    e = _Explained(piece, off, slack_px)
    frac = float(np.count_nonzero(e.inside & e.m) / e.n)
    for c, r in zip(centres, radii, strict=True):
        frac = e.add(c, r)
    return frac


def _circles(pts: np.ndarray, trusted: np.ndarray, piece: np.ndarray, off: tuple[int, int], known: _Known,
             vis_major: float, rng: np.random.Generator, p: _Params) -> list[CircleFit]:
    """Fruit circles of one blob: RANSAC circles on its trusted contour points, one after another (each on the
    points the previous ones leave), while a circle is a fruit's: radius >= ``split_min_radius_px``, not much
    larger than the blob, its inliers spread over >= ``min_arc_coverage`` of the angles around it, and >=
    ``min_fit_support`` of its disc fruit or occluder (:func:`_support`); stops when the discs explain the blob."""
    out: list[CircleFit] = []
    rem = np.flatnonzero(trusted)
    explained = _Explained(piece, off)
    for _ in range(2 * p.max_fruit_per_blob):
        if len(rem) < 8 or len(out) >= p.max_fruit_per_blob:
            break
        cand = pts[rem]
        try:
            c = fit_circle_ransac(cand, rng, iterations=p.ransac_iterations, tol_px=p.ransac_tol_px)
        except InvalidMeasurementError:
            break
        inl = cand[c.inliers]
        if len(inl) < 3:
            break
        rem = rem[~c.inliers]  # a rejected circle's points are no fruit's outline either
        cov = _coverage(inl, c.centre)
        # the inliers run along one arc (about one contour point per px of arc), not scattered over several fruit
        density = len(inl) / max(cov * 2.0 * np.pi * c.radius, 1e-9)
        if not (np.isfinite(c.radius) and p.split_min_radius_px <= c.radius <= 2.0 * vis_major + 10.0
                and len(inl) >= 8 and cov >= p.min_arc_coverage and density >= _MIN_ARC_DENSITY
                and _support(c.centre, c.radius + EDGE_OFFSET_PX, known, piece, off) >= p.min_fit_support):
            continue
        out.append(c)
        if explained.add(c.centre, c.radius) >= 0.97:
            break
    return out


def _nearest_circle(shape: tuple[int, int], off: tuple[int, int], circles: list[CircleFit]) -> np.ndarray:
    """``shape`` int array: the index of the circle nearest (distance / radius) to each pixel of the window whose
    corner is ``off`` (image px): ``argmin_k hypot(u - c_k, v - c_k) / r_k``, ties to the first circle. The
    distances are ``sqrt(du^2 + dv^2)`` from per-column and per-row squares; where the two nearest are within
    rounding of each other the ``np.hypot`` ones decide, so the result is exactly the ``np.hypot`` one."""
    h, w = shape
    uu = np.arange(w, dtype=float) + off[0]
    vv = np.arange(h, dtype=float) + off[1]
    near = np.empty((len(circles), h, w))
    for k, f in enumerate(circles):
        du, dv = uu - f.centre[0], vv - f.centre[1]
        np.add((dv * dv)[:, None], (du * du)[None, :], out=near[k])
        np.sqrt(near[k], out=near[k])
        near[k] /= f.radius
    owner = np.argmin(near, axis=0)
    best = near.min(axis=0)
    amb = np.count_nonzero(~(near > best * (1.0 + 1e-12)), axis=0) > 1
    if amb.any():
        rows, cols = np.nonzero(amb)
        u, v = uu[cols], vv[rows]
        owner[rows, cols] = np.argmin(np.stack([np.hypot(u - f.centre[0], v - f.centre[1]) / f.radius
                                                for f in circles]), axis=0)
    return owner


def _fit(pts: np.ndarray, vis_area: float, vis_axes: np.ndarray, rng: np.random.Generator, p: _Params,
         circle: CircleFit | None = None) -> tuple[np.ndarray, np.ndarray, float, float] | None:
    """Centre, full axes (edge-corrected), angle, inlier ratio of the boundary fit; ``None`` when implausible."""
    if circle is None:
        try:
            circle = fit_circle_ransac(pts, rng, iterations=p.ransac_iterations, tol_px=p.ransac_tol_px)
        except InvalidMeasurementError:
            return None
    circ = circle
    inl = _near_circle(pts[:, 0], pts[:, 1], float(circ.centre[0]), float(circ.centre[1]), float(circ.radius),
                       p.ransac_tol_px)
    centre, axes, ang, ratio = circ.centre, circ.axes, 0.0, float(inl.mean())
    use_ellipse = p.fit_model == "ellipse" or (
        p.fit_model == "auto" and ratio < p.circle_min_inliers
        and _coverage(pts[inl], circ.centre) >= p.ellipse_min_coverage)
    if use_ellipse and len(pts) >= 5:
        try:
            ell = fit_ellipse_ransac(pts, rng, iterations=max(1, p.ransac_iterations // 3), tol_px=p.ransac_tol_px,
                                     max_axis_px=4.0 * float(vis_axes[0]) + 10.0)
            if ell.inlier_ratio >= ratio:
                centre, axes, ang, ratio = ell.centre, ell.axes, ell.angle_deg, ell.inlier_ratio
        except InvalidMeasurementError:
            pass
    axes = np.asarray(axes, float) + 2.0 * EDGE_OFFSET_PX
    area = float(np.pi / 4.0 * axes[0] * axes[1])
    # plausible: the full fruit holds (most of) the visible part and is not wildly larger than it
    if not (np.all(np.isfinite(axes)) and area >= 0.9 * vis_area and axes[0] <= 4.0 * float(vis_axes[0]) + 10.0):
        return None
    return np.asarray(centre, float), axes, float(ang), float(ratio)


@dataclass(frozen=True)
class _Labels:
    """Connected components of a whole-image mask: their labels ``lab (H, W) int32`` and ``keep (n,) bool``, which
    of them are meant; :meth:`window` reads the mask of the kept ones over a window (uint8 0/1)."""

    lab: np.ndarray
    keep: np.ndarray

    def window(self, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
        return self.keep[self.lab[y0:y1, x0:x1]].view(np.uint8)


@dataclass(frozen=True)
class _Roi:
    """One contour's region of interest: its corner ``(u0, v0)`` in the image, the class-and-occluder ``union``
    mask (whole image, uint8 0/1), the image shape ``(H, W)``, the ``backdrop`` (or ``None``): the occluder pixels
    of a component so large that it is the scene's background (:func:`_backdrop`), and the ``unknown`` components
    (:func:`_unknown`, or ``None``)."""

    u0: int
    v0: int
    union: np.ndarray
    shape: tuple[int, int]
    backdrop: _Labels | None = None
    unknown: _Labels | None = None


#: An occluder component covering at least this fraction of the image is the scene's background (the grove's tan
#: ground in bark colour covers ~70 % of the survey view; the densest foliage of the evaluation scenes <= 41 %).
_BACKDROP_FRACTION = 0.5


def _backdrop(occ: np.ndarray) -> _Labels | None:
    """The occluder pixels (``occ``, uint8) of the components that cover at least :data:`_BACKDROP_FRACTION` of
    the image (the occluder colour is the background's there); ``None`` if none (at once when fewer pixels than
    that are occluder colour at all)."""
    if cv2.countNonZero(occ) < _BACKDROP_FRACTION * occ.size:
        return None
    _, lab, stats, _ = cv2.connectedComponentsWithStats((occ > 0).astype(np.uint8), connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= _BACKDROP_FRACTION * occ.size
    keep[0] = False
    if not keep.any():
        return None
    return _Labels(lab, keep)


def _unknown(union: np.ndarray) -> _Labels | None:
    """The connected components of pixels of no class or occluder colour that are smaller than
    :data:`_BACKDROP_FRACTION` of the image (things in the scene, not its background; ``keep``); ``None`` if there
    are none. Label 0 is the pixels of a known colour (never kept)."""
    _, lab, stats, _ = cv2.connectedComponentsWithStats((union == 0).astype(np.uint8), connectivity=8)
    small = stats[:, cv2.CC_STAT_AREA] < _BACKDROP_FRACTION * union.size
    small[0] = False
    if not small.any():
        return None
    return _Labels(lab, small)


def _depth(depth: np.ndarray | None, roi: _Roi, piece: np.ndarray) -> float:
    if depth is None:
        return float("nan")
    h, w = piece.shape
    z = depth[roi.v0:roi.v0 + h, roi.u0:roi.u0 + w][piece > 0]
    z = z[np.isfinite(z) & (z > 0)]
    return float(np.median(z)) if z.size else float("nan")


def _measure(cnt: np.ndarray, piece: np.ndarray, roi: _Roi, thr: ColorThresholds, depth: np.ndarray | None,
             rng: np.random.Generator, p: _Params) -> list[Blob]:
    """The fruit of one blob (its contour ``cnt`` in image px, its filled ``piece`` mask over the ROI): none (not a
    fruit's shape), one (complete, or fitted), or several (a cluster split by its fruit circles)."""
    area, c, vaxes, ang = _moments(piece)
    if area < max(p.keep_area_px, 1.0):
        return []
    off = (roi.u0, roi.v0)
    vis_c = c + np.array(off, float)
    h, w = piece.shape
    hull = cv2.convexHull(cnt)
    ha = float(cv2.contourArea(hull))
    solidity = float(min(1.0, cv2.contourArea(cnt) / ha)) if ha > 0 else 1.0
    pts = cnt.reshape(-1, 2).astype(float)
    H, W = roi.shape
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    touches = bool(lo[0] <= 0 or lo[1] <= 0 or hi[0] >= W - 1 or hi[1] >= H - 1)
    bend = contour_bend(pts, _BEND_WINDOW)
    known = _Known(roi.union)
    y0, y1, x0, x1 = roi.v0, roi.v0 + h, roi.u0, roi.u0 + w
    if roi.unknown is not None:
        # a thing of no known colour (the robot's gripper) that cuts a straight or concave edge into the blob is in
        # front of the fruit: an occluder (for the trusted outline and the fits' support), not background
        r0 = p.occluder_margin_px + 1
        q = pts[bend < _CONVEX_SAGITTA_PX].astype(int)
        if len(q):
            d = np.arange(-r0, r0 + 1)
            uu = np.clip(q[:, 0, None, None] + d[None, :, None], 0, W - 1)
            vv = np.clip(q[:, 1, None, None] + d[None, None, :], 0, H - 1)
            labs = np.unique(roi.unknown.lab[vv, uu])
            labs = labs[roi.unknown.keep[labs]]
            if labs.size:
                extra = np.zeros(roi.unknown.keep.shape, bool)
                extra[labs] = True
                known = _Known(roi.union, roi.unknown.lab, extra)
    others = known.window(y0, y1, x0, x1) & (1 - piece)
    occ = cv2.dilate(others, _kernel(2 * p.occluder_margin_px + 1)) if p.occluder_margin_px > 0 else others
    trusted = trusted_contour_points(pts, occ, roi.shape, offset=off)
    if roi.backdrop is not None:
        # an occluder colour that is also the scene's background (the grove's bark and its tan ground): along it a
        # convex stretch of the contour is the fruit's own outline (an occluder in front of the fruit cuts a
        # straight or concave edge into it), unless another occluder (a leaf, another fruit) is next to it too
        near = roi.backdrop.window(y0, y1, x0, x1) & others
        rest = others & (1 - near)
        if p.occluder_margin_px > 0:
            rest = cv2.dilate(rest, _kernel(2 * p.occluder_margin_px + 1))
        own = trusted_contour_points(pts, rest, roi.shape, offset=off)
        trusted |= own & (bend >= _CONVEX_SAGITTA_PX)
    occl_frac = float(1.0 - trusted.mean()) if len(trusted) else 0.0
    elongated = bool(vaxes[1] <= 0 or vaxes[0] > p.max_elongation * vaxes[1])

    def blob(centre: np.ndarray, axes: np.ndarray, full: float, angle: float, fitted: bool, ratio: float,
             conf: float, mask: np.ndarray, contour: np.ndarray, split: bool, of: float,
             visible: tuple[float, np.ndarray, np.ndarray] | None = None) -> Blob:
        va, vc, vx = (area, vis_c, vaxes) if visible is None else visible
        return Blob(thr.label, thr.name, np.asarray(centre, float), float(full), np.asarray(axes, float), vc,
                    float(va), vx, float(angle), solidity, float(np.clip(conf, 0.0, 1.0)), fitted, ratio, of,
                    touches, split, (roi.u0, roi.v0, w, h), mask.astype(bool), contour, _depth(depth, roi, mask))

    ell_area = float(np.pi / 4.0 * vaxes[0] * vaxes[1])
    explain = max(0.0, 1.0 - abs(area - ell_area) / area) if np.isfinite(ell_area) else 0.0
    unfitted_conf = solidity * explain
    # 1. a complete fruit: no occluder, border or concavity along its outline, one ellipse through all of it
    if occl_frac <= p.min_occluded_fraction and len(pts) >= 5:
        (ex, ey), (ew, eh), ea = cv2.fitEllipse(pts.astype(np.float32))
        e_axes = np.array([max(ew, eh), min(ew, eh)])
        res = ellipse_residual(pts, np.array([ex, ey]), e_axes, ea if ew >= eh else ea + 90.0)
        k90 = int(0.9 * (len(res) - 1))
        if np.all(np.isfinite(res)) and float(np.partition(res, k90)[k90]) <= p.complete_tol_px:
            if elongated:
                return []  # a stem or a twig, not a fruit
            return [blob(vis_c, vaxes, area, ang, False, float("nan"), unfitted_conf, piece, pts, False,
                         occl_frac)]
    if not (p.boundary_fit or p.split_touching):
        if elongated and occl_frac <= p.min_occluded_fraction:
            return []
        return [blob(vis_c, vaxes, area, ang, False, float("nan"), unfitted_conf, piece, pts, False, occl_frac)]
    # 2. the fruit circles of the blob (one, or a cluster)
    good = trusted
    circles = _circles(pts, good, piece, off, known, float(vaxes[0]), rng, p) if good.sum() >= 8 else []
    if len(circles) >= 2 and p.split_touching:
        # each pixel of the blob to the nearest circle (distance / radius), computed on the blob's pixels only
        owner = _nearest_circle((h, w), off, circles)
        owner[piece == 0] = -1
        out = []
        for k, f in enumerate(circles):
            m = (owner == k).view(np.uint8)
            a_k, c_k, ax_k, _ = _moments(m)
            if a_k < max(p.keep_area_px, 1.0):
                continue
            axes = f.axes + 2.0 * EDGE_OFFSET_PX
            full = float(np.pi / 4.0 * axes[0] * axes[1])
            vis = (a_k, c_k + np.array(off, float), ax_k)
            if p.boundary_fit:
                out.append(blob(f.centre, axes, full, 0.0, True, f.inlier_ratio, f.inlier_ratio, m, pts, True,
                                max(0.0, 1.0 - a_k / full), vis))
            else:
                out.append(blob(vis[1], ax_k, a_k, 0.0, False, float("nan"), unfitted_conf, m, pts, True,
                                max(0.0, 1.0 - a_k / full), vis))
        return out
    if len(circles) == 1 and p.boundary_fit and occl_frac > p.min_occluded_fraction:
        f = _fit(pts[good], area, vaxes, rng, p, circle=circles[0])
        if f is not None and _explained(piece, [f[0]], [0.5 * float(f[1][0])], off) >= p.min_fit_explained:
            centre, axes, angle, ratio = f
            return [blob(centre, axes, float(np.pi / 4.0 * axes[0] * axes[1]), angle, True, ratio,
                         solidity * ratio, piece, pts, False, occl_frac)]
    if len(circles) == 1:
        return [blob(vis_c, vaxes, area, ang, False, float("nan"), unfitted_conf, piece, pts, False, occl_frac)]
    # 3. no fruit circle explains the blob: keep it only if it is compact (a fragment of a fruit), not a stem
    if elongated or solidity < 0.8:
        return []
    return [blob(vis_c, vaxes, area, ang, False, float("nan"), 0.5 * unfitted_conf, piece, pts, False, occl_frac)]


def _merge_fragments(blobs: list[Blob]) -> list[Blob]:
    """One fruit seen in pieces (a twig or a leaf across it): a blob whose visible part lies inside the fitted
    disc of a larger fitted blob of the same class is a fragment of that fruit; its visible area joins the
    larger blob's (centre, axes and full area stay the fit's)."""
    order = sorted(blobs, key=lambda b: -b.visible_area_px2)
    keep: list[Blob] = []
    for b in order:
        host = None
        for a in keep:
            if not a.fitted:
                continue
            r = 0.5 * float(a.axes_px[1])
            if b.fitted and float(np.linalg.norm(b.centroid_px - a.centroid_px)) > r:
                continue
            u0, v0, _, _ = b.bbox
            inside = _disc(b.mask.shape, a.centroid_px, r + 2.0, (u0, v0)) & b.mask
            if inside.sum() >= 0.9 * b.mask.sum():
                host = a
                break
        if host is None:
            keep.append(b)
            continue
        i = keep.index(host)
        va = host.visible_area_px2 + b.visible_area_px2
        vc = (host.visible_centroid_px * host.visible_area_px2 + b.visible_centroid_px * b.visible_area_px2) / va
        keep[i] = replace(host, visible_area_px2=float(min(va, host.area_px2)), visible_centroid_px=vc)
    return keep


def detect_color(rgb: np.ndarray, thresholds: ColorThresholds | Sequence[ColorThresholds] = (CITRUS_RIPE,), *,
                 occluders: Sequence[ColorThresholds] = (FOLIAGE,), depth: np.ndarray | None = None,
                 rng: np.random.Generator | None = None, open_px: int = 3, close_px: int = 5,
                 keep_area_px: float = 4.0, boundary_fit: bool = True, fit_model: str = "auto",
                 occluder_margin_px: int = 2, min_occluded_fraction: float = 0.05,
                 ellipse_min_coverage: float = 0.75, circle_min_inliers: float = 0.85,
                 ransac_iterations: int = 60, ransac_tol_px: float = 1.0,
                 split_touching: bool = True, split_solidity: float = 0.9, split_peak: float = 0.6,
                 split_min_radius_px: float = 3.0, complete_tol_px: float = 1.0,
                 min_arc_coverage: float = 0.2, max_fruit_per_blob: int = 8, max_elongation: float = 2.2,
                 min_fit_support: float = 0.9, min_fit_explained: float = 0.9,
                 merge_fragments: bool = True) -> list[Blob]:
    """Colour blobs of ``rgb`` (H x W x 3 uint8, RGB order) for each class in ``thresholds``, largest (full area)
    first; ``depth`` (H x W, m) gives each blob's median depth. See the module docstring for the pipeline and
    the parameters (px). ``rng`` drives RANSAC (default: a fixed seed, so results are reproducible). Raises
    :class:`~harvest_servo.errors.InvalidMeasurementError` for an image of the wrong shape / dtype and
    :class:`~harvest_servo.errors.InvalidParameterError` for bad parameters."""
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise InvalidMeasurementError(f"rgb must be an H x W x 3 uint8 image; got shape {img.shape}, {img.dtype}")
    if depth is not None and np.shape(depth) != img.shape[:2]:
        raise InvalidMeasurementError(f"depth has shape {np.shape(depth)}; expected {img.shape[:2]}")
    classes = (thresholds,) if isinstance(thresholds, ColorThresholds) else tuple(thresholds)
    for t in (*classes, *occluders):
        if not isinstance(t, ColorThresholds):
            raise InvalidParameterError(f"thresholds must be ColorThresholds; got {type(t).__name__}")
    p = _Params(int(open_px), int(close_px), float(keep_area_px), bool(boundary_fit), fit_model,
                int(occluder_margin_px), float(min_occluded_fraction), float(ellipse_min_coverage),
                float(circle_min_inliers), int(ransac_iterations), float(ransac_tol_px), bool(split_touching),
                float(split_solidity), float(split_peak), float(split_min_radius_px), float(complete_tol_px),
                float(min_arc_coverage), int(max_fruit_per_blob), float(max_elongation),
                float(min_fit_support), float(min_fit_explained), bool(merge_fragments))
    _check_params(p)
    rng = np.random.default_rng(0) if rng is None else rng
    hsv = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2HSV)  # one conversion for all masks
    shape = (img.shape[0], img.shape[1])
    raw = [t.mask(hsv) for t in classes]
    masks = [_clean(m, p.open_px, p.close_px) for m in raw]
    union = np.zeros(shape, np.uint8)
    for m in masks:
        union |= m
    if occluders:
        occ = np.zeros(shape, np.uint8)
        for t in occluders:
            occ |= _clean(t.mask(hsv), p.open_px, 0)
        for m in raw:  # an occluder colour that overlaps a class is that class's fruit, not an occluder
            occ &= ~m
        union |= occ
    union >>= 7  # 0 / 255 -> 0 / 1
    backdrop = _backdrop(occ) if occluders else None
    # where an occluder colour is the background, a thing of no known colour is in the scene (in front of it)
    unknown = _unknown(union) if backdrop is not None else None
    margin = p.occluder_margin_px + 1
    out: list[Blob] = []
    for thr, m in zip(classes, masks, strict=True):
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        found: list[Blob] = []
        for cnt in contours:
            if len(cnt) < 4 and cv2.contourArea(cnt) < p.keep_area_px - 1.0:
                continue
            x, y, w, h = cv2.boundingRect(cnt)
            # region of interest with a margin for the occluder test
            X0, Y0 = max(0, x - margin), max(0, y - margin)
            X1, Y1 = min(shape[1], x + w + margin), min(shape[0], y + h + margin)
            piece = np.zeros((Y1 - Y0, X1 - X0), np.uint8)
            cv2.drawContours(piece, [cnt], -1, 1, cv2.FILLED, offset=(-X0, -Y0))
            found += _measure(cnt, piece, _Roi(X0, Y0, union, shape, backdrop, unknown), thr, depth, rng, p)
        out += _merge_fragments(found) if p.merge_fragments else found
    out.sort(key=lambda b: -b.area_px2)
    return out


@dataclass
class ColorDetector:
    """The colour detector as a perception stage: ``detect(frame, rng)`` on ``frame.image`` (RGB uint8; a frame
    without an image gives no detections), ``frame.depth`` (m) for ``depth_m`` where present. Detections are
    batched ``B = 1`` like :class:`~harvest_servo.perception.segmentation.SegmentationPerception`'s, largest first;
    ``valid = area_px2 >= min_area_px`` (the full area). ``extra``: ``visible_centroid_px (1, 2)``,
    ``visible_area_px2 (1,)``, ``visible_axes_px (1, 2)``, ``fitted (1,)``, ``fit_inlier_ratio (1,)``,
    ``occluded_fraction (1,)``, ``solidity (1,)``, ``touches_border (1,)``, ``split (1,)``, ``class_name``.
    ``options`` are passed to :func:`detect_color` (e.g. ``boundary_fit=False``)."""

    classes: tuple[ColorThresholds, ...] = (CITRUS_RIPE,)
    occluders: tuple[ColorThresholds, ...] = (FOLIAGE,)
    min_area_px: float = 30.0
    options: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        require_range("min_area_px", self.min_area_px, 0.0, 1e9)
        if isinstance(self.classes, ColorThresholds):
            self.classes = (self.classes,)
        self.classes = tuple(self.classes)
        self.occluders = tuple(self.occluders)
        if not self.classes:
            raise InvalidParameterError("classes must hold at least one ColorThresholds")
        # validate the options once, on a tiny image
        detect_color(np.zeros((2, 2, 3), np.uint8), self.classes, occluders=self.occluders,
                     **self.options)  # type: ignore[arg-type]

    def blobs(self, rgb: np.ndarray, depth: np.ndarray | None = None,
              rng: np.random.Generator | None = None) -> list[Blob]:
        """:func:`detect_color` with this detector's settings."""
        return detect_color(rgb, self.classes, occluders=self.occluders, depth=depth, rng=rng,
                            **self.options)  # type: ignore[arg-type]

    def detect(self, frame: Frame, rng: np.random.Generator) -> tuple[Detection, ...]:
        if frame.image is None:
            return ()
        out = []
        for b in self.blobs(frame.image, frame.depth, rng):
            out.append(Detection(
                centroid_px=b.centroid_px[None].copy(), area_px2=np.array([b.area_px2]),
                valid=np.array([b.area_px2 >= self.min_area_px]), axes_px=b.axes_px[None].copy(),
                confidence=np.array([b.confidence]), label=b.label,
                visible_fraction=np.array([min(1.0, b.visible_area_px2 / b.area_px2)]),
                depth_m=np.array([b.depth_m]),
                extra={"visible_centroid_px": b.visible_centroid_px[None].copy(),
                       "visible_area_px2": np.array([b.visible_area_px2]),
                       "visible_axes_px": b.visible_axes_px[None].copy(), "fitted": np.array([b.fitted]),
                       "fit_inlier_ratio": np.array([b.fit_inlier_ratio]),
                       "occluded_fraction": np.array([b.occluded_fraction]), "solidity": np.array([b.solidity]),
                       "touches_border": np.array([b.touches_border]), "split": np.array([b.split]),
                       "class_name": b.class_name}))
        return tuple(out)
