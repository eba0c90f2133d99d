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
    A = np.empty((len(q), 3))
    A[:, :2] = q
    A[:, 2] = 1.0
    b = -(q[:, 0] ** 2 + q[:, 1] ** 2)
    sol = np.linalg.lstsq(A, b, rcond=None)[0]
    c = -0.5 * sol[:2]
    r2 = float(c @ c - sol[2])
    return c + mu, float(np.sqrt(max(r2, 0.0)))


#: Relative bound (with margin) on the rounding of ``sqrt(dx^2 + dy^2)`` against ``np.hypot`` and of the residual.
_SQRT_EPS = 16.0 * float(np.finfo(float).eps)


def _near_circle(px: np.ndarray, py: np.ndarray, cx: np.ndarray | float, cy: np.ndarray | float,
                 r: np.ndarray | float, tol: float) -> np.ndarray:
    """``|hypot(px - cx, py - cy) - r| < tol``: ``(N,)`` for one circle (scalars ``cx, cy, r``), ``(M, N)`` for
    ``M`` circles (1-D ``cx, cy, r``) and the points ``px, py (N,)``. The distances are ``sqrt(dx^2 + dy^2)``
    (``cv2.magnitude``, several times faster than ``np.hypot``); the few entries within rounding of the threshold
    are recomputed with ``np.hypot``, so the result is exactly the ``np.hypot`` one."""
    many = np.ndim(cx) > 0
    if many:
        cx, cy, r = np.asarray(cx, float), np.asarray(cy, float), np.asarray(r, float)
        dx, dy, rr = np.subtract.outer(cx, px), np.subtract.outer(cy, py), r[:, None]
    else:
        dx, dy, rr = px - cx, py - cy, r
    if dx.size == 0:
        return np.zeros(dx.shape, bool)
    d = cv2.magnitude(dx, dy).reshape(dx.shape)
    e = np.abs(d - rr)
    e -= tol
    out = e < 0.0
    band = _SQRT_EPS * (float(d.max()) + float(np.max(np.abs(r))) + tol)
    amb = np.abs(e) <= band if np.isfinite(band) else np.ones(e.shape, bool)
    if amb.any():
        if many:
            i, j = np.nonzero(amb)
            out[i, j] = np.abs(np.hypot(px[j] - cx[i], py[j] - cy[i]) - r[i]) < tol
        else:
            out[amb] = np.abs(np.hypot(px[amb] - cx, py[amb] - cy) - r) < tol
    return out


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
    s = p[idx]  # (iterations, 3, 2)
    ax, bx, cx = s[:, 0, 0], s[:, 1, 0], s[:, 2, 0]
    ay, by, cy = s[:, 0, 1], s[:, 1, 1], s[:, 2, 1]
    d = 2.0 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    ok = np.abs(d) > 1e-9
    d = np.where(ok, d, 1.0)
    sa, sb, sc = ax**2 + ay**2, bx**2 + by**2, cx**2 + cy**2
    ux = (sa * (by - cy) + sb * (cy - ay) + sc * (ay - by)) / d
    uy = (sa * (cx - bx) + sb * (ax - cx) + sc * (bx - ax)) / d
    rad = np.hypot(ax - ux, ay - uy)
    # score the hypotheses on at most _SCORE_POINTS points (every k-th along the contour), refine on all
    q = p[:: max(1, -(-n // _SCORE_POINTS))]
    score = np.count_nonzero(_near_circle(q[:, 0], q[:, 1], ux, uy, rad, tol_px), axis=1)
    score[~ok] = -1
    best = int(np.argmax(score))
    px, py = p[:, 0], p[:, 1]
    inl = _near_circle(px, py, float(ux[best]), float(uy[best]), float(rad[best]), tol_px)
    if np.count_nonzero(inl) < 3:
        centre, r = _circle_lsq(p)
    else:
        centre, r = _circle_lsq(p[inl])
        inl = _near_circle(px, py, float(centre[0]), float(centre[1]), r, tol_px)
    return CircleFit(centre, r, float(np.count_nonzero(inl) / len(inl)), inl)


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
    a = np.concatenate((c[n - k:], c[:n - k]))  # np.roll(c, k, axis=0)
    b = np.concatenate((c[k:], c[:k]))  # np.roll(c, -k, axis=0)
    t = b - a
    cross = t[:, 0] * (c[:, 1] - a[:, 1]) - t[:, 1] * (c[:, 0] - a[:, 0])
    x, y = c[:, 0], c[:, 1]
    x1, y1 = np.concatenate((x[1:], x[:1])), np.concatenate((y[1:], y[:1]))  # rolled by -1
    signed_area = 0.5 * float(np.sum(x * y1 - x1 * y))
    sign = -1.0 if signed_area >= 0 else 1.0
    bend = sign * cross / np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-9)
    if smooth > 0 and n > 2 * smooth + 1:  # the mean over 2 smooth + 1 points: less of the pixel staircase
        w = 2 * int(smooth) + 1
        bend = np.convolve(np.concatenate((bend[-smooth:], bend, bend[:smooth])), np.full(w, 1.0 / w), "valid")
    return bend
