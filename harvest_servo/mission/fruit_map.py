"""The 3-D fruit map of a harvest mission: fruit positions with uncertainty, merged across views and cameras.

**Observation** (:func:`observe`). A detection in a calibrated camera at a known pose becomes a 3-D point in the
base frame with a covariance: the centroid ``(u, v)`` (px) back-projected (Mehta 2016 (4)) at the depth ``z`` (m)
from the fruit's size ((5)-(6), or a depth camera's median depth), with independent errors ``sigma_px`` on each pixel
coordinate and a relative depth error ``sigma_z_rel``; to first order, in the camera frame,
``Sigma_c = J diag(sigma_px^2, sigma_px^2, (sigma_z_rel z)^2) J^T`` with ``J = d(x, y, z) / d(u, v, z)``, and
``Sigma_b = R Sigma_c R^T + sigma_m^2 I`` in the base frame, where ``sigma_m`` is an isotropic floor for what moves
the fruit between views (it swings on its stem: a few cm) and the camera pose's own error. Depth dominates: the
ellipsoid is long along the viewing ray.

**Fusion** (:class:`FruitMap`). Each fruit is a Gaussian ``(mean, covariance)``; an observation is associated with
the fruit of smallest Mahalanobis distance (on the sum of both covariances) below the gate ``gate_chi2`` (chi-square,
3 degrees of freedom; 11.34 = 99 %), else it starts a new fruit. Association is greedy by distance (each fruit takes
at most one observation per view); an observation outside every gate but closer than ``new_fruit_separation_m`` to a
mapped fruit is ambiguous (the same fruit seen with a larger error than modelled, or a neighbour: it can't tell) and
is ignored, so a second look never duplicates a fruit. Update: the product of Gaussians (information filter), so two
views from different directions shrink the ellipsoid to their intersection. Ripeness is a vote (ripe / unripe
counts) and each fruit carries a mission status. Positions in m, covariances in m^2.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import InvalidMeasurementError, require_range
from harvest_servo.geometry.se3 import SE3
from harvest_servo.stages.records import FruitClass

CHI2_3DOF_99 = 11.345


class FruitStatus(Enum):
    """Where a mapped fruit stands in the mission."""

    MAPPED = "mapped"
    UNRIPE = "unripe"  # left on the plant
    ATTEMPTED = "attempted"
    HARVESTED = "harvested"
    FAILED = "failed"  # retries exhausted


@dataclass(frozen=True, eq=False)
class Observation:
    """A fruit seen once: ``mean`` (3,) m and ``cov`` (3, 3) m^2 in the base frame, its class, the camera, time."""

    mean: np.ndarray
    cov: np.ndarray
    label: FruitClass = FruitClass.FRUIT
    camera: str = ""
    stamp_s: float = 0.0


def observe(camera: PinholeCamera, pose: SE3, centroid_px: Sequence[float], depth_m: float, *,
            sigma_px: float = 1.0, sigma_z_rel: float = 0.05, sigma_m: float = 0.0,
            label: FruitClass = FruitClass.FRUIT, camera_name: str = "", stamp_s: float = 0.0) -> Observation:
    """The observation of the module docstring (``pose``: the camera's optical frame in the base frame)."""
    u, v = (float(x) for x in centroid_px)
    z = float(depth_m)
    if not (np.isfinite(u) and np.isfinite(v) and np.isfinite(z) and z > 0):
        raise InvalidMeasurementError(f"centroid ({u}, {v}) px and depth {z} m must be finite, depth > 0")
    require_range("sigma_px", sigma_px, 0.0, 1e4, lo_open=True)
    require_range("sigma_z_rel", sigma_z_rel, 0.0, 10.0, lo_open=True)
    require_range("sigma_m", sigma_m, 0.0, 10.0)
    x, y, _ = camera.backproject_point(u, v, z)
    J = np.array([[z / camera.fx, 0.0, x / z], [0.0, z / camera.fy, y / z], [0.0, 0.0, 1.0]])
    S = np.diag([sigma_px**2, sigma_px**2, (sigma_z_rel * z) ** 2])
    cov_c = J @ S @ J.T
    R = np.asarray(pose.R, float)
    mean = R @ np.array([x, y, z]) + np.asarray(pose.t, float)
    return Observation(mean, R @ cov_c @ R.T + sigma_m**2 * np.eye(3), label, camera_name, float(stamp_s))


@dataclass(eq=False)
class MappedFruit:
    """One fruit of the map: its Gaussian, ripeness votes, observation count, status and attempts."""

    id: int
    mean: np.ndarray
    cov: np.ndarray
    ripe_votes: int = 0
    unripe_votes: int = 0
    n_obs: int = 1
    status: FruitStatus = FruitStatus.MAPPED
    attempts: int = 0
    last_seen_s: float = 0.0

    @property
    def ripe(self) -> bool:
        """More ripe than unripe votes (a fruit of unknown class counts as ripe)."""
        return self.ripe_votes >= self.unripe_votes

    @property
    def sigma_m(self) -> np.ndarray:
        """Standard deviations along the covariance's principal axes (m), largest first."""
        return np.sqrt(np.clip(np.linalg.eigvalsh(self.cov), 0.0, None))[::-1]


@dataclass(eq=False)
class FruitMap:
    """Fruit Gaussians fused from observations (see the module docstring)."""

    gate_chi2: float = CHI2_3DOF_99
    new_fruit_separation_m: float = 0.0
    fruit: list[MappedFruit] = field(default_factory=list)
    _next: int = 0

    def __post_init__(self) -> None:
        require_range("gate_chi2", self.gate_chi2, 0.0, 1e6, lo_open=True)
        require_range("new_fruit_separation_m", self.new_fruit_separation_m, 0.0, 10.0)

    def add_view(self, observations: Sequence[Observation]) -> list[int]:
        """Fuse one view's observations; returns the map id each observation went to (new or existing; -1: ignored
        as ambiguous, see ``new_fruit_separation_m``)."""
        obs = list(observations)
        pairs = []
        for i, o in enumerate(obs):
            for f in self.fruit:
                d = o.mean - f.mean
                m2 = float(d @ np.linalg.solve(o.cov + f.cov, d))
                if m2 <= self.gate_chi2:
                    pairs.append((m2, i, f.id))
        pairs.sort()
        taken_o: dict[int, int] = {}
        taken_f: set[int] = set()
        for _, i, fid in pairs:
            if i in taken_o or fid in taken_f:
                continue
            taken_o[i] = fid
            taken_f.add(fid)
        out = []
        for i, o in enumerate(obs):
            if i in taken_o:
                f = self.get(taken_o[i])
                info = np.linalg.inv(f.cov) + np.linalg.inv(o.cov)
                cov = np.linalg.inv(info)
                f.mean = cov @ (np.linalg.solve(f.cov, f.mean) + np.linalg.solve(o.cov, o.mean))
                f.cov = 0.5 * (cov + cov.T)
                f.n_obs += 1
                f.last_seen_s = max(f.last_seen_s, o.stamp_s)
                target = f
            else:
                near = [float(np.linalg.norm(o.mean - f.mean)) for f in self.fruit]
                if near and min(near) < self.new_fruit_separation_m:
                    out.append(-1)
                    continue
                target = MappedFruit(self._next, o.mean.copy(), o.cov.copy(), last_seen_s=o.stamp_s)
                self._next += 1
                self.fruit.append(target)
            if o.label is FruitClass.RIPE:
                target.ripe_votes += 1
            elif o.label is FruitClass.UNRIPE:
                target.unripe_votes += 1
            if not target.ripe and target.status is FruitStatus.MAPPED:
                target.status = FruitStatus.UNRIPE
            elif target.ripe and target.status is FruitStatus.UNRIPE:
                target.status = FruitStatus.MAPPED
            out.append(target.id)
        return out

    def get(self, fruit_id: int) -> MappedFruit:
        for f in self.fruit:
            if f.id == fruit_id:
                return f
        raise InvalidMeasurementError(f"fruit id {fruit_id} is not in the map; ids {[f.id for f in self.fruit]}")

    def to_pick(self) -> list[MappedFruit]:
        """Ripe fruit still to harvest (status MAPPED)."""
        return [f for f in self.fruit if f.status is FruitStatus.MAPPED]


__all__ = ["CHI2_3DOF_99", "FruitMap", "FruitStatus", "MappedFruit", "Observation", "observe"]
