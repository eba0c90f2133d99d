"""Robust circle and ellipse fits to a fruit's own contour points, for partly occluded fruit.

Mehta 2016 (footnote 1, Sect. 8) detects citrus by colour thresholding and recovers partly occluded or clustered
fruit by a perimeter / shape analysis of the blob. This module is that shape analysis: the contour points of a
blob that border the image edge or an occluder (a leaf, another fruit) are not the fruit's outline, so they are
dropped (:func:`trusted_contour_points`) and a circle or an ellipse is fitted by RANSAC to the rest
(:func:`fit_circle_ransac`, :func:`fit_ellipse_ransac`); the fit gives the *full* fruit's centre and axes, hence an
area ``pi/4 a b`` that the size-based depth (5)-(6) can use although half the fruit is hidden.

Units: px, OpenCV convention (pixel centres at integer coordinates, ``(u, v) = (column, row)``). Contour points
are the centres of the blob's boundary pixels, which lie half a pixel inside the silhouette's edge: the fits return
the geometry of those points; :data:`EDGE_OFFSET_PX` is the correction to the silhouette (the detector adds it).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from harvest_servo.errors import InvalidMeasurementError, InvalidParameterError, require_range

__all__ = ["EDGE_OFFSET_PX", "CircleFit", "EllipseFit", "contour_bend", "ellipse_residual", "fit_circle_ransac",
           "fit_ellipse_ransac", "trusted_contour_points"]

#: Hypotheses of the RANSAC circle are scored on at most this many contour points (evenly spaced along it).
_SCORE_POINTS = 120
#: Boundary pixel centres lie about half a pixel inside the silhouette edge: add it to a fitted radius (px).
EDGE_OFFSET_PX = 0.5


@dataclass(frozen=True, eq=False)
class CircleFit:
    """``centre (2,)`` px, ``radius`` px, ``inlier_ratio`` in [0, 1], ``inliers (N,) bool``."""

    centre: np.ndarray
    radius: float
    inlier_ratio: float
    inliers: np.ndarray

    @property
    def axes(self) -> np.ndarray:
        """Full axes ``(2r, 2r)`` (px)."""
        return np.array([2.0 * self.radius, 2.0 * self.radius])


@dataclass(frozen=True, eq=False)
class EllipseFit:
    """``centre (2,)`` px, full ``axes (2,)`` px (major first), ``angle_deg`` of the major axis from image +u
    towards +v, ``inlier_ratio`` in [0, 1], ``inliers (N,) bool``."""

    centre: np.ndarray
    axes: np.ndarray
    angle_deg: float
    inlier_ratio: float
    inliers: np.ndarray


def _check_points(points: object, need: int) -> np.ndarray:
    p = np.asarray(points, float).reshape(-1, 2)
    if p.shape[0] < need:
        raise InvalidMeasurementError(f"points holds {p.shape[0]} points; a fit needs at least {need}")
    if not np.all(np.isfinite(p)):
        raise InvalidMeasurementError("points must be finite (px)")
    return p


def _circle_lsq(p: np.ndarray) -> tuple[np.ndarray, float]:
    """Algebraic (Kasa) least-squares circle: ``x^2 + y^2 + D x + E y + F = 0``."""
    mu = p.mean(0)
    q = p - mu
    A = np.column_stack([q, np.ones(len(q))])
    b = -(q**2).sum(1)
    sol = np.linalg.lstsq(A, b, rcond=None)[0]
    c = -0.5 * sol[:2]
    r2 = float(c @ c - sol[2])
    return c + mu, float(np.sqrt(max(r2, 0.0)))


def fit_circle_ransac(points: object, rng: np.random.Generator, *, iterations: int = 100, tol_px: float = 1.5,
                      ) -> CircleFit:
    """RANSAC circle through ``points (N, 2)`` px: 3-point circumcircles (vectorised over ``iterations``), the
    hypothesis with most points within ``tol_px`` of its circle (counted on at most 120 evenly spaced points) wins
    and is refined by least squares on its inliers.
    Raises :class:`~harvest_servo.errors.InvalidMeasurementError` for fewer than 3 or non-finite points."""
    p = _check_points(points, 3)
    require_range("iterations", iterations, 1, 1e6)
    require_range("tol_px", tol_px, 0.0, 1e6, lo_open=True)
    n = len(p)
    # 3-point samples (with replacement across draws; a repeated point makes a degenerate sample, rejected below)
    idx = rng.integers(0, n, size=(int(iterations), 3)) if n > 3 else np.arange(3)[None]
    a, b, c = p[idx[:, 0]], p[idx[:, 1]], p[idx[:, 2]]
    d = 2.0 * (a[:, 0] * (b[:, 1] - c[:, 1]) + b[:, 0] * (c[:, 1] - a[:, 1]) + c[:, 0] * (a[:, 1] - b[:, 1]))
    ok = np.abs(d) > 1e-9
    d = np.where(ok, d, 1.0)
    sa, sb, sc = (a**2).sum(1), (b**2).sum(1), (c**2).sum(1)
    ux = (sa * (b[:, 1] - c[:, 1]) + sb * (c[:, 1] - a[:, 1]) + sc * (a[:, 1] - b[:, 1])) / d
    uy = (sa * (c[:, 0] - b[:, 0]) + sb * (a[:, 0] - c[:, 0]) + sc * (b[:, 0] - a[:, 0])) / d
    rad = np.hypot(a[:, 0] - ux, a[:, 1] - uy)
    # score the hypotheses on at most _SCORE_POINTS points (every k-th along the contour), refine on all
    q = p[:: max(1, -(-n // _SCORE_POINTS))]
    res = np.abs(np.hypot(q[None, :, 0] - ux[:, None], q[None, :, 1] - uy[:, None]) - rad[:, None])
    score = np.where(ok, (res < tol_px).sum(1), -1)
    best = int(np.argmax(score))
    inl = np.abs(np.hypot(p[:, 0] - ux[best], p[:, 1] - uy[best]) - rad[best]) < tol_px
    if inl.sum() < 3:
        centre, r = _circle_lsq(p)
    else:
        centre, r = _circle_lsq(p[inl])
        inl = np.abs(np.hypot(p[:, 0] - centre[0], p[:, 1] - centre[1]) - r) < tol_px
    return CircleFit(centre, r, float(inl.mean()), inl)


def ellipse_residual(p: np.ndarray, centre: np.ndarray, axes: np.ndarray, angle_deg: float) -> np.ndarray:
    """Radial distance (px) of each point ``p (N, 2)`` from the ellipse (``centre``, full ``axes``, ``angle_deg``
    of the first axis), along the ray from its centre."""
    t = np.deg2rad(angle_deg)
    R = np.array([[np.cos(t), np.sin(t)], [-np.sin(t), np.cos(t)]])
    q = (p - centre) @ R.T
    A, B = max(axes[0], 1e-9) / 2.0, max(axes[1], 1e-9) / 2.0
    rho = np.sqrt((q[:, 0] / A) ** 2 + (q[:, 1] / B) ** 2)
    return np.linalg.norm(q, axis=1) * np.abs(1.0 - 1.0 / np.maximum(rho, 1e-12))


def _cv_ellipse(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
    (cx, cy), (w, h), ang = cv2.fitEllipse(p.astype(np.float32))
    if not (np.isfinite(w) and np.isfinite(h) and w > 0 and h > 0):
        return None
    if w >= h:
        return np.array([cx, cy]), np.array([w, h]), float(ang)
    return np.array([cx, cy]), np.array([h, w]), float(ang + 90.0)


def fit_ellipse_ransac(points: object, rng: np.random.Generator, *, iterations: int = 50, tol_px: float = 1.5,
                       sample_size: int = 6, max_axis_px: float = 1e4) -> EllipseFit:
    """RANSAC ellipse through ``points (N, 2)`` px: ``cv2.fitEllipse`` on random ``sample_size``-point subsets,
    the hypothesis with most points within ``tol_px`` (radial distance) wins (hypotheses with an axis above
    ``max_axis_px`` are rejected) and is refitted on its inliers. Raises
    :class:`~harvest_servo.errors.InvalidMeasurementError` for fewer than 5 or non-finite points, or when no
    hypothesis is a proper ellipse."""
    p = _check_points(points, 5)
    require_range("iterations", iterations, 1, 1e6)
    require_range("tol_px", tol_px, 0.0, 1e6, lo_open=True)
    require_range("sample_size", sample_size, 5, 1e6)
    n = len(p)
    k = min(int(sample_size), n)
    best: tuple[int, np.ndarray] | None = None
    samples = rng.integers(0, n, size=(int(iterations), k)) if n > k else np.arange(n)[None]
    for sample in samples:
        sub = p[np.unique(sample)]
        if len(sub) < 5:
            continue
        e = _cv_ellipse(sub)
        if e is None or e[1][0] > max_axis_px:
            continue
        inl = ellipse_residual(p, *e) < tol_px
        if best is None or inl.sum() > best[0]:
            best = (int(inl.sum()), inl)
    if best is None or best[0] < 5:
        raise InvalidMeasurementError("no ellipse hypothesis fits the points (degenerate or too few inliers)")
    e = _cv_ellipse(p[best[1]])
    if e is None or e[1][0] > max_axis_px:
        raise InvalidMeasurementError("the ellipse refit on the inliers is degenerate")
    inl = ellipse_residual(p, *e) < tol_px
    return EllipseFit(e[0], e[1], e[2], float(inl.mean()), inl)


def trusted_contour_points(contour: np.ndarray, occluder: np.ndarray | None, image_shape: tuple[int, ...], *,
                           offset: tuple[int, int] = (0, 0), border_px: int = 1) -> np.ndarray:
    """``(N,) bool``: which contour points ``(N, 2)`` (px, ``(u, v)`` in the full image) belong to the fruit's own
    outline. A point is *not* trusted when it lies within ``border_px`` of the image border (the silhouette is
    clipped there) or on a pixel of ``occluder`` (a bool mask, already dilated by the caller's margin so that it
    covers the fruit pixels next to a leaf or another fruit; it may be a region of interest whose top-left corner
    is ``offset = (u, v)`` in the image)."""
    c = np.asarray(contour).reshape(-1, 2).astype(int)
    if border_px < 0:
        raise InvalidParameterError(f"border_px = {border_px} is outside the valid range [0, inf)")
    H, W = int(image_shape[0]), int(image_shape[1])
    ok = (c[:, 0] >= border_px) & (c[:, 0] < W - border_px) & (c[:, 1] >= border_px) & (c[:, 1] < H - border_px)
    if occluder is not None:
        u = np.clip(c[:, 0] - offset[0], 0, occluder.shape[1] - 1)
        v = np.clip(c[:, 1] - offset[1], 0, occluder.shape[0] - 1)
        ok &= ~occluder[v, u].astype(bool)
    return ok


def contour_bend(contour: np.ndarray, window: int = 8, smooth: int = 2) -> np.ndarray:
    """``(N,)`` px: the signed sagitta of a closed contour ``(N, 2)`` at each point, the distance of the point from
    the chord between its neighbours ``window`` points before and after it, positive outwards (a convex stretch,
    about ``window^2 / (2 r)`` on a circle of radius ``r``), negative where the contour bends inwards (a bite of an
    occluder, the junction of two fruit) and about 0 along a straight edge. A fruit's own outline is convex; an
    occluder in front of a fruit cuts a straight or concave edge into its silhouette, whatever colour it has. The
    orientation of the contour does not matter (its signed area gives the outside). ``smooth``: the sagitta is
    averaged over ``2 smooth + 1`` consecutive points (a digital straight edge's staircase reads up to ~0.5 px
    point by point, ~0.4 px averaged over 5 at ``window = 8``)."""
    c = np.asarray(contour, float).reshape(-1, 2)
    n = len(c)
    if n < 3:
        return np.zeros(n)
    k = max(1, min(int(window), (n - 1) // 2))
    a, b = np.roll(c, k, axis=0), np.roll(c, -k, axis=0)
    t = b - a
    cross = t[:, 0] * (c[:, 1] - a[:, 1]) - t[:, 1] * (c[:, 0] - a[:, 0])
    x, y = c[:, 0], c[:, 1]
    signed_area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    sign = -1.0 if signed_area >= 0 else 1.0
    bend = sign * cross / np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-9)
    if smooth > 0 and n > 2 * smooth + 1:  # the mean over 2 smooth + 1 points: less of the pixel staircase
        w = 2 * int(smooth) + 1
        bend = np.convolve(np.r_[bend[-smooth:], bend, bend[:smooth]], np.ones(w) / w, "valid")
    return bend
