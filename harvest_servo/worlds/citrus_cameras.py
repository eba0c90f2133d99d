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

    def capture(self, world: CitrusWorld, t: float, rng: np.random.Generator) -> Frame:
        tr = world.truth()
        X = tr.camera_pose.apply_inverse(tr.fruit_b)
        cam = self.model
        p, z = cam.project(X)
        p_noisy = add_pixel_noise(p, self.pixel_noise_px, rng)
        area = projected_area(z, cam, world.scene.fruit) * self._area_scale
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

    def capture(self, world: CitrusWorld, t: float, rng: np.random.Generator) -> Frame:
        tr = world.truth()
        B = tr.fruit_b.shape[0]
        det = Detection(np.full((B, 2), np.nan), np.full(B, np.nan), np.ones(B, bool),
                        extra={"position_b": tr.fruit_b})
        return Frame(self.name, t, None, (det,), arrival_s=t + self.latency_s)
