"""Pinhole camera: intrinsics ``A`` (Mehta 2016 eq. (4)), projection, back-projection, field of view, noise.

Frame convention (both seeds): the optical axis is +z, image u grows with +x, v grows with +y; a point is in
front of the camera when z > 0. Pixel coordinates are in px; Euclidean coordinates in metres.
``A = [[fx, 0, u0], [0, fy, v0], [0, 0, 1]]`` with ``fx = f * lambda_x`` (px) as in the seed's (16).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_positive, require_range


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics in pixels and the image size (px)."""

    fx: float
    fy: float
    u0: float
    v0: float
    width: int
    height: int

    def __post_init__(self) -> None:
        require_positive("fx", self.fx)
        require_positive("fy", self.fy)
        require_range("width", self.width, 1, 1e6)
        require_range("height", self.height, 1, 1e6)
        require_range("u0", self.u0, 0.0, float(self.width))
        require_range("v0", self.v0, 0.0, float(self.height))

    @staticmethod
    def from_matrix(A: np.ndarray, width: int, height: int) -> PinholeCamera:
        A = np.asarray(A, float)
        if A.shape != (3, 3) or abs(A[2, 2] - 1.0) > 1e-12 or abs(A[1, 0]) + abs(A[2, 0]) + abs(A[2, 1]) > 0:
            raise InvalidParameterError("A must be an upper-triangular 3x3 intrinsic matrix with A[2,2] = 1")
        if abs(A[0, 1]) > 1e-12:
            raise InvalidParameterError("A[0,1] (skew) must be 0; skewed pixels are not supported")
        return PinholeCamera(float(A[0, 0]), float(A[1, 1]), float(A[0, 2]), float(A[1, 2]), int(width), int(height))

    @property
    def A(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.u0], [0.0, self.fy, self.v0], [0.0, 0.0, 1.0]])

    @property
    def principal_point(self) -> np.ndarray:
        """``p_d = [u0, v0]`` (px), the desired image point of the seed's (7)."""
        return np.array([self.u0, self.v0])

    @property
    def half_fov(self) -> tuple[float, float]:
        """Half field-of-view angles (rad) about x (horizontal) and y, measured from the principal point to the
        nearer image border."""
        hx = np.arctan(min(self.u0, self.width - self.u0) / self.fx)
        hy = np.arctan(min(self.v0, self.height - self.v0) / self.fy)
        return float(hx), float(hy)

    def project(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project points ``(..., 3)`` in the camera frame to pixels. Returns ``(p (..., 2), z (...))``.

        Points with ``z <= 0`` give NaN pixels (they cannot be seen)."""
        return project(X, self.fx, self.fy, self.u0, self.v0)

    def backproject(self, p: np.ndarray, z: np.ndarray | float) -> np.ndarray:
        """Inverse of (4): the 3-D point at depth ``z`` (m) seen at pixel ``p``."""
        return backproject(p, z, self.fx, self.fy, self.u0, self.v0)

    def in_image(self, p: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """True where the pixel lies inside the image shrunk by ``margin_px`` (NaN -> False)."""
        p = np.asarray(p, float)
        with np.errstate(invalid="ignore"):
            return (
                (p[..., 0] >= margin_px)
                & (p[..., 0] <= self.width - margin_px)
                & (p[..., 1] >= margin_px)
                & (p[..., 1] <= self.height - margin_px)
            )


def project(X: np.ndarray, fx: float, fy: float, u0: float, v0: float) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection ``[p; 1] = A m`` with ``m = X / z`` (eqs. (2), (4)); NaN where ``z <= 0``."""
    X = np.asarray(X, float)
    z = X[..., 2]
    zs = np.where(z > 0, z, np.nan)
    u = u0 + fx * X[..., 0] / zs
    v = v0 + fy * X[..., 1] / zs
    return np.stack([u, v], -1), z


def backproject(p: np.ndarray, z: np.ndarray | float, fx: float, fy: float, u0: float, v0: float) -> np.ndarray:
    """``X = z A^{-1} [p; 1]`` (m)."""
    p = np.asarray(p, float)
    z = np.asarray(z, float)
    x = (p[..., 0] - u0) / fx * z
    y = (p[..., 1] - v0) / fy * z
    return np.stack([x, y, np.broadcast_to(z, x.shape)], -1)


def add_pixel_noise(p: np.ndarray, sigma_px: float, rng: np.random.Generator) -> np.ndarray:
    """Zero-mean Gaussian pixel noise of standard deviation ``sigma_px`` (the seed's Section 7 uses 1 px)."""
    require_range("sigma_px", sigma_px, 0.0)
    if sigma_px == 0.0:
        return np.asarray(p, float)
    return np.asarray(p, float) + rng.normal(0.0, sigma_px, size=np.shape(p))


# Mehta 2016 eq. (58): the experiment's calibration matrices (px). The seed does not give the image size;
# the principal point (162, 115) suggests a 320 x 240 image, which we adopt.
MEHTA_CIH = PinholeCamera(382.23, 383.80, 162.11, 114.83, 320, 240)
MEHTA_FIXED = PinholeCamera(436.06, 437.19, 155.85, 119.57, 320, 240)
