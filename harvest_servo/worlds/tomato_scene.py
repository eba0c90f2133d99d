"""Plant scenes of the Wang et al. simulation (Sect. III, V): what stands in front of the robot, in the base frame.

Tomatoes are spheres (ripe or not) with a pedicel, a capsule from the calyx (the top of the fruit) to its tip;
leaves are discs facing the camera, held by a petiole at their rest position (``attach``), that a collision can
drag; the main stem is a vertical cylinder; background fruit hang 10-25 cm behind the target. Lengths m, angles
rad. :func:`sample_scene` draws one randomized scene (the campaign's first random draws per event).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_positive, require_range


@dataclass(frozen=True)
class PlantParameters:
    """Distributions of one randomized plant scene (uniform ranges unless stated). Lengths m, angles rad.

    The target box is where the selected fruit's centre lies (in the base frame); truss mates hang next to it,
    background fruit 10-25 cm behind. Pedicel tilt is from the vertical, its azimuth uniform. Leaves: a Poisson
    count placed in front of the target (between the robot and the fruit). Stem: vertical, ``stem_gap`` from the
    fruit surface at a bearing measured from "directly behind the fruit" (+y_B)."""

    fruit_radius_m: tuple[float, float] = (0.026, 0.034)
    target_x_m: tuple[float, float] = (-0.34, -0.04)
    target_y_m: tuple[float, float] = (0.32, 0.40)
    target_z_m: tuple[float, float] = (0.42, 0.66)
    truss_mates: tuple[int, int] = (1, 3)
    background_fruit: tuple[int, int] = (1, 3)
    ripe_fraction: float = 0.6
    pedicel_length_m: tuple[float, float] = (0.02, 0.05)
    pedicel_radius_m: float = 0.005
    pedicel_tilt_rad: tuple[float, float] = (0.0, math.radians(75.0))
    leaf_count_mean: float = 2.0
    leaf_radius_m: tuple[float, float] = (0.025, 0.045)
    leaf_dx_m: tuple[float, float] = (-0.14, 0.14)
    leaf_dy_m: tuple[float, float] = (-0.16, -0.03)
    leaf_dz_m: tuple[float, float] = (-0.12, 0.12)
    stem_radius_m: float = 0.006
    stem_gap_m: tuple[float, float] = (0.003, 0.10)
    stem_bearing_rad: tuple[float, float] = (-math.radians(100.0), math.radians(100.0))
    confidence_clear: tuple[float, float] = (0.86, 0.97)

    def __post_init__(self) -> None:
        require_range("ripe_fraction", self.ripe_fraction, 0.0, 1.0)
        require_range("leaf_count_mean", self.leaf_count_mean, 0.0, 20.0)
        require_positive("pedicel_radius_m", self.pedicel_radius_m)
        require_positive("stem_radius_m", self.stem_radius_m)


@dataclass
class Tomato:
    """One fruit: centre (m, base frame), radius (m), ripeness, the detector's confidence on a clear view of it,
    and the pedicel tip (m); the pedicel runs from the calyx (the top of the sphere) to the tip."""

    id: int
    centre: np.ndarray
    radius: float
    ripe: bool
    confidence_clear: float
    pedicel_tip: np.ndarray

    @property
    def calyx(self) -> np.ndarray:
        return self.centre + np.array([0.0, 0.0, self.radius])


@dataclass
class Leaf:
    """A leaf disc facing the camera: centre and radius (m); ``hit`` once the gripper body touched it."""

    centre: np.ndarray
    radius: float
    attach: np.ndarray  # where the petiole holds it (its rest position)
    hit: bool = False


@dataclass(frozen=True)
class Stem:
    """The main stem: a vertical cylinder at (x, y) (m, base frame) of the given radius (m)."""

    x: float
    y: float
    radius: float


@dataclass
class PlantScene:
    """The fruit, leaves and stem of one event (mutable: collisions move leaves). ``pedicel_radius_m`` is the
    radius of every pedicel capsule (m)."""

    tomatoes: list[Tomato]
    leaves: list[Leaf]
    stem: Stem
    intended_target: int = 0
    pedicel_radius_m: float = 0.005

    def by_id(self, tid: int) -> Tomato:
        for t in self.tomatoes:
            if t.id == tid:
                return t
        raise InvalidParameterError(f"tomato id {tid} is not in the scene (ids 0..{len(self.tomatoes) - 1})")


def _pedicel_tip(rng: np.random.Generator, calyx: np.ndarray, p: PlantParameters) -> np.ndarray:
    tilt = rng.uniform(*p.pedicel_tilt_rad)
    az = rng.uniform(0.0, 2 * math.pi)
    L = rng.uniform(*p.pedicel_length_m)
    return calyx + L * np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt)])


def make_tomato(tid: int, centre: np.ndarray, radius: float, ripe: bool, conf: float,
                pedicel_dir: np.ndarray, pedicel_length: float) -> Tomato:
    """A tomato with an explicit pedicel direction (unit, base frame) and length (m)."""
    c = np.asarray(centre, float)
    d = np.asarray(pedicel_dir, float)
    d = d / np.linalg.norm(d)
    return Tomato(tid, c, radius, ripe, conf, c + np.array([0, 0, radius]) + pedicel_length * d)


def sample_scene(rng: np.random.Generator, p: PlantParameters | None = None) -> PlantScene:
    """One random plant scene around a ripe intended target (whether it is selected is up to Sect. IV-A)."""
    p = p or PlantParameters()
    tomatoes: list[Tomato] = []

    def add(centre: np.ndarray, ripe: bool) -> bool:
        r = rng.uniform(*p.fruit_radius_m)
        for t in tomatoes:
            if np.linalg.norm(t.centre - centre) < t.radius + r + 0.004:
                return False
        calyx = centre + np.array([0.0, 0.0, r])
        tomatoes.append(Tomato(len(tomatoes), centre, r, ripe, rng.uniform(*p.confidence_clear),
                               _pedicel_tip(rng, calyx, p)))
        return True

    c0 = np.array([rng.uniform(*p.target_x_m), rng.uniform(*p.target_y_m), rng.uniform(*p.target_z_m)])
    add(c0, True)
    for _ in range(rng.integers(p.truss_mates[0], p.truss_mates[1] + 1)):
        for _try in range(10):
            c = c0 + np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.02, 0.05), rng.uniform(-0.08, 0.04)])
            if add(c, bool(rng.random() < p.ripe_fraction)):
                break
    for _ in range(rng.integers(p.background_fruit[0], p.background_fruit[1] + 1)):
        for _try in range(10):
            c = c0 + np.array([rng.uniform(-0.12, 0.12), rng.uniform(0.10, 0.25), rng.uniform(-0.12, 0.12)])
            if add(c, bool(rng.random() < p.ripe_fraction)):
                break
    leaves = []
    for _ in range(rng.poisson(p.leaf_count_mean)):
        c = c0 + np.array([rng.uniform(*p.leaf_dx_m), rng.uniform(*p.leaf_dy_m), rng.uniform(*p.leaf_dz_m)])
        leaves.append(Leaf(c.copy(), rng.uniform(*p.leaf_radius_m), c.copy()))
    r0 = tomatoes[0].radius
    gap = rng.uniform(*p.stem_gap_m)
    bearing = rng.uniform(*p.stem_bearing_rad)
    dist = r0 + p.stem_radius_m + gap
    stem = Stem(float(c0[0] + dist * math.sin(bearing)), float(c0[1] + dist * math.cos(bearing)), p.stem_radius_m)
    return PlantScene(tomatoes, leaves, stem, 0, p.pedicel_radius_m)


__all__ = ["Leaf", "PlantParameters", "PlantScene", "Stem", "Tomato", "make_tomato", "sample_scene"]
