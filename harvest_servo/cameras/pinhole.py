"""The one camera model: pinhole intrinsics ``K`` (Mehta 2016 eq. (4), where it is called ``A``), image size, and
optional lens distortion in OpenCV's convention; projection, back-projection, field of view, pixel noise, and
conversion to and from OpenCV's ``(K, dist, size)`` and a ROS ``sensor_msgs/CameraInfo``-style dict.

Frame convention (both seeds, OpenCV, ROS optical frames): the optical axis is +z, image u grows with +x, v grows
with +y; a point is in front of the camera when z > 0. Pixel coordinates in px; Euclidean coordinates in metres.
``K = [[fx, 0, u0], [0, fy, v0], [0, 0, 1]]`` with ``fx = f * lambda_x`` (px) as in the seed's (16); ``u0, v0``
are OpenCV's ``cx, cy``.

Distortion (OpenCV's "plumb_bob", coefficients ``(k1, k2, p1, p2, k3)``) acts on normalised coordinates
``x = X/Z, y = Y/Z``, ``r^2 = x^2 + y^2``:

    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y

and the pixel is ``u = fx x_d + u0, v = fy y_d + v0``. Undistortion inverts this by Newton iterations on the
2x2 Jacobian (converges to 1e-12 px where OpenCV's fixed-point ``undistortPoints`` stops after a few steps).
With zero distortion every function is the plain pinhole model of the seeds.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_positive, require_range

NO_DISTORTION: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics in pixels, the image size (px) and OpenCV distortion ``(k1, k2, p1, p2, k3)``."""

    fx: float
    fy: float
    u0: float
    v0: float
    width: int
    height: int
    distortion: tuple[float, float, float, float, float] = NO_DISTORTION

    def __post_init__(self) -> None:
        require_positive("fx", self.fx)
        require_positive("fy", self.fy)
        require_range("width", self.width, 1, 1e6)
        require_range("height", self.height, 1, 1e6)
        require_range("u0", self.u0, 0.0, float(self.width))
        require_range("v0", self.v0, 0.0, float(self.height))
        d = tuple(float(x) for x in self.distortion)
        if len(d) != 5:
            raise InvalidParameterError(f"distortion must hold 5 coefficients (k1, k2, p1, p2, k3); got {len(d)}")
        for name, x in zip(("k1", "k2", "p1", "p2", "k3"), d, strict=True):
            require_range(f"distortion.{name}", x, -1e3, 1e3)
        object.__setattr__(self, "distortion", d)

    # --- construction and conversion ----------------------------------------------------------------------
    @staticmethod
    def from_opencv(K: object, dist: object | None, size: tuple[int, int]) -> PinholeCamera:
        """From OpenCV's camera matrix, distortion vector (4, 5 or more coefficients; only the first five, the
        plumb-bob model, are supported, the rest must be zero) and ``size = (width, height)``."""
        K = np.asarray(K, float)
        if K.shape != (3, 3) or abs(K[2, 2] - 1.0) > 1e-12 or abs(K[1, 0]) + abs(K[2, 0]) + abs(K[2, 1]) > 0:
            raise InvalidParameterError("K must be an upper-triangular 3x3 intrinsic matrix with K[2,2] = 1")
        if abs(K[0, 1]) > 1e-12:
            raise InvalidParameterError("K[0,1] (skew) must be 0; skewed pixels are not supported")
        d = np.zeros(5) if dist is None else np.asarray(dist, float).ravel()
        if d.size < 4:
            raise InvalidParameterError(f"dist must hold at least 4 coefficients (k1, k2, p1, p2); got {d.size}")
        if d.size > 5 and np.any(d[5:] != 0):
            raise InvalidParameterError("dist: only the plumb-bob model (k1, k2, p1, p2, k3) is supported; "
                                        "rational / thin-prism / tilt coefficients must be 0")
        d5 = np.zeros(5)
        d5[: min(5, d.size)] = d[:5]
        w, h = size
        return PinholeCamera(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(w), int(h),
                             tuple(float(x) for x in d5))  # type: ignore[arg-type]

    @staticmethod
    def from_matrix(K: object, width: int, height: int) -> PinholeCamera:
        """Undistorted camera from its intrinsic matrix."""
        return PinholeCamera.from_opencv(K, None, (width, height))

    def to_opencv(self) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
        """``(K, dist (5,), (width, height))`` for OpenCV."""
        return self.K, np.array(self.distortion), (self.width, self.height)

    def to_camera_info(self, frame_id: str = "camera") -> dict[str, Any]:
        """A ROS ``sensor_msgs/CameraInfo``-style dict (``D``, ``K``, ``R``, ``P`` row-major lists)."""
        K = self.K
        P = np.zeros((3, 4))
        P[:, :3] = K
        return {"header": {"frame_id": frame_id}, "width": self.width, "height": self.height,
                "distortion_model": "plumb_bob", "D": list(self.distortion), "K": K.ravel().tolist(),
                "R": np.eye(3).ravel().tolist(), "P": P.ravel().tolist(), "binning_x": 0, "binning_y": 0}

    @staticmethod
    def from_camera_info(info: Mapping[str, Any]) -> PinholeCamera:
        """Inverse of :meth:`to_camera_info` (also accepts ROS's lower-case ``d``/``k`` field names)."""
        def field(name: str) -> Any:
            for key in (name, name.lower()):
                if key in info:
                    return info[key]
            raise InvalidParameterError(f"camera_info lacks the field {name!r}")
        model = str(info.get("distortion_model", "plumb_bob"))
        if model not in ("plumb_bob", "rational_polynomial", ""):
            raise InvalidParameterError(f"camera_info.distortion_model = {model!r} is not supported; "
                                        "choose 'plumb_bob'")
        K = np.asarray(field("K"), float).reshape(3, 3)
        D = np.asarray(field("D"), float).ravel()
        return PinholeCamera.from_opencv(K, D if D.size else None, (int(field("width")), int(field("height"))))

    # --- properties ----------------------------------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        """The intrinsic matrix (the seed's ``A`` of (4))."""
        return np.array([[self.fx, 0.0, self.u0], [0.0, self.fy, self.v0], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        return any(x != 0.0 for x in self.distortion)

    @property
    def principal_point(self) -> np.ndarray:
        """``p_d = [u0, v0]`` (px), the desired image point of the seed's (7)."""
        return np.array([self.u0, self.v0])

    @property
    def focal(self) -> np.ndarray:
        """``[fx, fy]`` (px)."""
        return np.array([self.fx, self.fy])

    @property
    def half_fov(self) -> tuple[float, float]:
        """Half field-of-view angles (rad) about x (horizontal) and y, measured from the principal point to the
        nearer image border (undistorted model)."""
        hx = np.arctan(min(self.u0, self.width - self.u0) / self.fx)
        hy = np.arctan(min(self.v0, self.height - self.v0) / self.fy)
        return float(hx), float(hy)

    @property
    def image_radius_px(self) -> float:
        """Largest distance from the principal point to an image corner (px)."""
        return float(np.hypot(max(self.u0, self.width - self.u0), max(self.v0, self.height - self.v0)))

    # --- normalised <-> pixel ------------------------------------------------------------------------------
    def distort_normalized(self, xy: np.ndarray) -> np.ndarray:
        """Apply the distortion model to normalised coordinates ``(..., 2)``."""
        xy = np.asarray(xy, float)
        if not self.has_distortion:
            return xy
        k1, k2, p1, p2, k3 = self.distortion
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return np.stack([xd, yd], -1)

    def undistort_normalized(self, xy_d: np.ndarray, iterations: int = 20) -> np.ndarray:
        """Invert :meth:`distort_normalized` (Newton's method, vectorised)."""
        xy_d = np.asarray(xy_d, float)
        if not self.has_distortion:
            return xy_d
        k1, k2, p1, p2, k3 = self.distortion
        xy = xy_d.copy()
        for _ in range(iterations):
            x, y = xy[..., 0], xy[..., 1]
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
            fx_ = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xy_d[..., 0]
            fy_ = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - xy_d[..., 1]
            a = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
            b = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
            c = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
            d = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
            det = a * d - b * c
            with np.errstate(divide="ignore", invalid="ignore"):
                dx = (d * fx_ - b * fy_) / det
                dy = (a * fy_ - c * fx_) / det
            xy = np.stack([x - dx, y - dy], -1)
            if np.all(np.abs(dx) < 1e-15) and np.all(np.abs(dy) < 1e-15):
                break
        return xy

    def pixel_to_normalized(self, p: np.ndarray) -> np.ndarray:
        """Pixels ``(..., 2)`` -> undistorted normalised coordinates ``(X/Z, Y/Z)``."""
        p = np.asarray(p, float)
        xy_d = np.stack([(p[..., 0] - self.u0) / self.fx, (p[..., 1] - self.v0) / self.fy], -1)
        return self.undistort_normalized(xy_d)

    def normalized_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """Undistorted normalised coordinates -> (distorted) pixels."""
        xy_d = self.distort_normalized(xy)
        return np.stack([self.u0 + self.fx * xy_d[..., 0], self.v0 + self.fy * xy_d[..., 1]], -1)

    def undistort_pixels(self, p: np.ndarray) -> np.ndarray:
        """Pixels of the real (distorted) image -> pixels of the ideal pinhole image with the same ``K``."""
        xy = self.pixel_to_normalized(p)
        return np.stack([self.u0 + self.fx * xy[..., 0], self.v0 + self.fy * xy[..., 1]], -1)

    # --- 3-D ----------------------------------------------------------------------------------------------
    def project(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project points ``(..., 3)`` in the camera frame to pixels: ``(p (..., 2), z (...))``, (2), (4).

        Points with ``z <= 0`` give NaN pixels (they cannot be seen)."""
        X = np.asarray(X, float)
        z = X[..., 2]
        zs = np.where(z > 0, z, np.nan)
        if not self.has_distortion:
            u = self.u0 + self.fx * X[..., 0] / zs
            v = self.v0 + self.fy * X[..., 1] / zs
            return np.stack([u, v], -1), z
        xy = np.stack([X[..., 0] / zs, X[..., 1] / zs], -1)
        return self.normalized_to_pixel(xy), z

    def backproject(self, p: np.ndarray, z: np.ndarray | float) -> np.ndarray:
        """Inverse of (4): the 3-D point (m, camera frame) at depth ``z`` seen at pixel ``p``."""
        z = np.asarray(z, float)
        xy = self.pixel_to_normalized(p)
        return np.stack([xy[..., 0] * z, xy[..., 1] * z, np.broadcast_to(z, xy[..., 0].shape)], -1)

    def backproject_point(self, u: float, v: float, z: float) -> tuple[float, float, float]:
        """Scalar :meth:`backproject` for one pixel (plain floats; the hot path of the discrete IBVS)."""
        if self.has_distortion:
            x, y, zz = self.backproject(np.array([u, v]), z)
            return float(x), float(y), float(zz)
        return (u - self.u0) * z / self.fx, (v - self.v0) * z / self.fy, z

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
