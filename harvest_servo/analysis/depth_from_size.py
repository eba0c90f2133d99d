"""Fruit depth from known fruit size, Mehta 2016 eqs. (5)-(6), for either camera.

(6) turns the fruit's image area ``A_p`` (px^2) and the known eccentricity ``e`` of its outline into image
axes ``d_ix = 2 sqrt(A_p / (pi sqrt(1-e^2)))`` and ``d_iy = 2 sqrt(A_p sqrt(1-e^2) / pi)`` (px), so that the
ellipse ``pi d_ix d_iy / 4`` has area ``A_p``. (5) then averages the two similar-triangle depths:
``z_hat = f (lambda_x d_ox d_iy + lambda_y d_oy d_ix) / (2 d_ix d_iy) = (fx d_ox / d_ix + fy d_oy / d_iy) / 2``
with ``fx = f lambda_x``, ``fy = f lambda_y`` (px) and ``d_ox, d_oy`` the mean major/minor fruit axes (m).
The result is in metres. Everything is vectorised; with ``validate=True`` bad inputs raise
:class:`~harvest_servo.errors.InvalidMeasurementError`, otherwise they give NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import InvalidMeasurementError, require_positive, require_range


@dataclass(frozen=True)
class FruitGeometry:
    """Mean axes of an ellipsoidal fruit variety (m). ``d_ox >= d_oy``; eccentricity from the axes unless given."""

    d_ox: float
    d_oy: float
    eccentricity: float | None = None

    def __post_init__(self) -> None:
        require_positive("d_ox", self.d_ox)
        require_positive("d_oy", self.d_oy)
        if self.d_oy > self.d_ox:
            raise InvalidMeasurementError(
                f"d_oy = {self.d_oy:g} m must not exceed d_ox = {self.d_ox:g} m (major axis first)")
        if self.eccentricity is not None:
            require_range("eccentricity", self.eccentricity, 0.0, 1.0, hi_open=True, error=InvalidMeasurementError)

    @property
    def e(self) -> float:
        """Eccentricity of the outline, ``sqrt(1 - (d_oy/d_ox)^2)`` unless given explicitly."""
        if self.eccentricity is not None:
            return self.eccentricity
        return float(np.sqrt(max(0.0, 1.0 - (self.d_oy / self.d_ox) ** 2)))

    @property
    def radius(self) -> float:
        """Mean radius (m), used for contact and proximity."""
        return 0.25 * (self.d_ox + self.d_oy)


# A Valencia-orange-like citrus: 76 mm x 72 mm mean axes (our choice; the seed gives none).
CITRUS = FruitGeometry(0.076, 0.072)


def image_axes(area_px: np.ndarray | float, eccentricity: float, *, validate: bool = True
               ) -> tuple[np.ndarray, np.ndarray]:
    """(6): image major/minor axes ``(d_ix, d_iy)`` in px from the image area (px^2)."""
    a = np.asarray(area_px, float)
    if validate:
        _check_area_ecc(a, eccentricity)
    s = np.sqrt(1.0 - eccentricity**2)
    with np.errstate(invalid="ignore"):
        a = np.where(a > 0, a, np.nan)
        d_ix = 2.0 * np.sqrt(a / (np.pi * s))
        d_iy = 2.0 * np.sqrt(a * s / np.pi)
    return d_ix, d_iy


def depth_from_area(area_px: np.ndarray | float, cam: PinholeCamera, fruit: FruitGeometry, *,
                    validate: bool = True) -> np.ndarray:
    """(5)-(6): estimated depth (m) of a fruit of geometry ``fruit`` whose image area is ``area_px`` in ``cam``."""
    fx, fy = cam.fx, cam.fy
    d_ix, d_iy = image_axes(area_px, fruit.e, validate=validate)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (fx * fruit.d_ox * d_iy + fy * fruit.d_oy * d_ix) / (2.0 * d_ix * d_iy)


def area_for_depth(z: np.ndarray | float, cam: PinholeCamera, fruit: FruitGeometry, *,
                   validate: bool = True) -> np.ndarray:
    """Exact inverse of :func:`depth_from_area`: the image area (px^2) the estimator maps to depth ``z`` (m).

    (5)-(6) give ``z_hat = K / sqrt(A_p)`` with ``K = sqrt(pi)/4 (fx d_ox s^(1/2) + fy d_oy s^(-1/2))`` and
    ``s = sqrt(1-e^2)``, hence ``A_p = (K / z)^2``.
    """
    z = np.asarray(z, float)
    if validate and (not np.all(np.isfinite(z)) or np.any(z <= 0)):
        raise InvalidMeasurementError("z must be finite and > 0 m; valid range (0, inf)")
    s = np.sqrt(1.0 - fruit.e**2)
    fx, fy = cam.fx, cam.fy
    K = np.sqrt(np.pi) / 4.0 * (fx * fruit.d_ox * np.sqrt(s) + fy * fruit.d_oy / np.sqrt(s))
    return (K / z) ** 2


def projected_area(z: np.ndarray | float, cam: PinholeCamera, fruit: FruitGeometry) -> np.ndarray:
    """Physical image area (px^2) of the fruit's silhouette at depth ``z`` (m), for a fruit facing the camera
    with its major axis along image x: an ellipse with axes ``fx d_ox / z`` and ``fy d_oy / z``.

    (Weak-perspective approximation of the silhouette; exact for a sphere on the optical axis.)"""
    z = np.asarray(z, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        zz = np.where(z > 0, z, np.nan)
        return np.pi * cam.fx * cam.fy * fruit.d_ox * fruit.d_oy / (4.0 * zz * zz)


def _check_area_ecc(a: np.ndarray, ecc: float) -> None:
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        bad = a[~(np.isfinite(a) & (a > 0))].ravel()[0] if a.size else a
        raise InvalidMeasurementError(f"area_px = {bad} is invalid; the fruit image area must be in (0, inf) px^2")
    require_range("eccentricity", ecc, 0.0, 1.0, hi_open=True, error=InvalidMeasurementError)
