"""Cameras of the kinematic citrus world (ideal projections with pixel noise): the camera-in-hand, the fixed
camera, and the seed's fixed-camera localisation (the true fruit position; the seed's constant bias is added by the
estimator, :mod:`harvest_servo.estimation.citrus_estimator`).

Per capture the CIH sees the true fruit: centroid ``p = K X / z`` plus Gaussian noise (``pixel_noise_px``), the
silhouette area of :func:`~harvest_servo.analysis.depth_from_size.projected_area` scaled by ``1/xi^2`` (so the
size-based depth estimate is ``z_hat ~ xi z``; ``xi > 1`` models partial detection). Noise is drawn at capture time
from the run's generator, in camera order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest_servo.analysis.depth_from_size import projected_area
from harvest_servo.cameras.pinhole import PinholeCamera, add_pixel_noise
from harvest_servo.errors import require_range
from harvest_servo.geometry.se3 import SE3
from harvest_servo.stages.records import Detection, Frame
from harvest_servo.worlds.citrus_world import CitrusWorld


@dataclass
class HandCamera:
    """The camera-in-hand: ideal projection of the fruit with pixel noise."""

    model: PinholeCamera
    period_s: float | None = 1e-3
    latency_s: float = 0.0
    pixel_noise_px: float = 1.0
    xi: np.ndarray | float = 1.0
    name: str = "cih"

    def __post_init__(self) -> None:
        require_range("latency_s", self.latency_s, 0.0, 10.0)
        require_range("pixel_noise_px", self.pixel_noise_px, 0.0, 1e3)
        self._area_scale = 1.0 / np.asarray(self.xi, float) ** 2
        self._unit_scale = bool(np.all(self._area_scale == 1.0))  # x * 1.0 == x: skip it
        self._area_k: tuple[object, float] | None = None

    def capture(self, world: CitrusWorld, t: float, rng: np.random.Generator) -> Frame:
        X = world.truth().fruit_in_camera
        cam = self.model
        fruit = world.scene.fruit
        if cam.has_distortion:
            p, z = cam.project(X)
            area = projected_area(z, cam, fruit)
        else:  # PinholeCamera.project and projected_area inline, sharing z (the same expressions)
            z = X[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                zs = np.where(z > 0, z, np.nan)
                p = np.empty((X.shape[0], 2))
                p[:, 0] = cam.u0 + cam.fx * X[:, 0] / zs
                p[:, 1] = cam.v0 + cam.fy * X[:, 1] / zs
                if self._area_k is None or self._area_k[0] is not fruit:
                    self._area_k = (fruit, np.pi * cam.fx * cam.fy * fruit.d_ox * fruit.d_oy)
                area = self._area_k[1] / (4.0 * zs * zs)
        p_noisy = add_pixel_noise(p, self.pixel_noise_px, rng)
        if not self._unit_scale:
            area = area * self._area_scale
        det = Detection(p_noisy, area, z > 0, depth_m=z)
        return Frame(self.name, t, cam, (det,), arrival_s=t + self.latency_s)


@dataclass
class FixedCamera:
    """A calibrated fixed camera at ``pose`` (base frame) observing the fruit (ideal projection, pixel noise)."""

    model: PinholeCamera
    pose: SE3
    period_s: float | None = 1e-3
    latency_s: float = 0.0
    pixel_noise_px: float = 1.0
    name: str = "fixed"

    def __post_init__(self) -> None:
        self._inv = self.pose.inverse()

    def capture(self, world: CitrusWorld, t: float, rng: np.random.Generator) -> Frame:
        tr = world.truth()
        p, z = self.model.project(self._inv.apply(tr.fruit_b))
        p = add_pixel_noise(p, self.pixel_noise_px, rng)
        det = Detection(p, projected_area(z, self.model, world.scene.fruit), z > 0, depth_m=z)
        return Frame(self.name, t, self.model, (det,), arrival_s=t + self.latency_s)


@dataclass
class FruitLocaliser:
    """The seed's fixed-camera localisation as a sensor: the fruit position in the base frame (its constant bias
    is the estimator's business). ``Detection.extra["position_b"]`` carries the position (m)."""

    period_s: float | None = 1e-3
    latency_s: float = 0.0
    name: str = "fixed"

    def __post_init__(self) -> None:
        self._blank: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def capture(self, world: CitrusWorld, t: float, rng: np.random.Generator) -> Frame:
        tr = world.truth()
        B = tr.fruit_b.shape[0]
        if self._blank is None or self._blank[0].shape[0] != B:  # constant (read-only) fields, built once
            blank = (np.full((B, 2), np.nan), np.full(B, np.nan), np.ones(B, bool))
            for a in blank:
                a.flags.writeable = False
            self._blank = blank
        p, area, valid = self._blank
        det = Detection(p, area, valid, extra={"position_b": tr.fruit_b})
        return Frame(self.name, t, None, (det,), arrival_s=t + self.latency_s)
