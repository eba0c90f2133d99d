"""Field cases of issue 10 (pure data): a swaying fruit seen by a slow, late hand camera on the kinematic citrus
world, as configuration overrides of the ``mehta2016`` preset (Mehta 2016 Sect. 7's scene, gains, start pose).

"140 mm sway" is the seed's ``d_c = 140`` mm case: the pendulum sway (53)-(54) with stem ``r = 400`` mm, amplitude
10 deg and ``omega = 7`` rad/s (``world.motion``); its centroid sweeps ``d_c = 2 r sin(10 deg) = 138.9`` mm
(:mod:`harvest_servo.worlds.fruit_motion`; the seed rounds it to 140). Every field case runs the controller at the
camera rate (one command per image, as the reproduction's 30 Hz and 100 Hz runs) unless ``controller_hz`` says
otherwise. ``random_phase``: the sway's phase ``phase_rad`` is drawn uniformly in ``[0, 2 pi)`` from the run's seed
(``numpy.random.default_rng(seed)``), so that seeds differ in where the fruit is in its swing when the robot starts,
not only in the pixel noise.

The named case ``sway140_cam30_lat100`` (30 Hz hand camera, 100 ms latency, 140 mm sway) is issue 10's field case;
the others are the comparisons the issue asks for (fast cameras without latency, a still fruit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from harvest_servo.errors import require_option, require_range

BASE_PRESET = "mehta2016"


@dataclass(frozen=True)
class FieldCase:
    """One field case: hand-camera rate (Hz) and latency (ms), the sway's stem (mm; 0 with ``amplitude_deg = 0``
    for a still fruit), amplitude (deg) and frequency (rad/s), the controller rate (Hz; ``None`` = the camera's),
    the run's duration (s) and whether the sway's phase is drawn from the seed."""

    name: str
    camera_hz: float
    latency_ms: float
    stem_mm: float = 400.0
    amplitude_deg: float = 10.0
    omega_rad_s: float = 7.0
    controller_hz: float | None = None
    duration_s: float = 8.0
    random_phase: bool = True

    def __post_init__(self) -> None:
        require_range("camera_hz", self.camera_hz, 0.0, 3000.0, lo_open=True)
        require_range("latency_ms", self.latency_ms, 0.0, 10_000.0)
        require_range("stem_mm", self.stem_mm, 0.0, 10_000.0)
        require_range("amplitude_deg", self.amplitude_deg, 0.0, 90.0)
        require_range("duration_s", self.duration_s, 0.0, 3600.0, lo_open=True)

    @property
    def sweep_mm(self) -> float:
        """``d_c = 2 r sin(A)`` (mm), the sway's sweep."""
        return 2.0 * self.stem_mm * math.sin(math.radians(self.amplitude_deg))

    def phase_rad(self, seed: int) -> float:
        """The sway's phase for ``seed`` (rad): uniform in ``[0, 2 pi)`` from ``default_rng(seed)``, or 0."""
        if not self.random_phase:
            return 0.0
        return float(np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi))

    def overrides(self, seed: int) -> dict[str, Any]:
        """``key.path -> value`` overrides of :data:`BASE_PRESET` for one run with ``seed``."""
        ctrl_hz = self.camera_hz if self.controller_hz is None else self.controller_hz
        return {
            "name": self.name,
            "seed": int(seed),
            "duration_s": self.duration_s,
            "world.motion.r_mm": self.stem_mm,
            "world.motion.amplitude_deg": self.amplitude_deg,
            "world.motion.omega_rad_s": self.omega_rad_s,
            "world.motion.phase_rad": self.phase_rad(seed),
            "cameras.hand.rate_hz": self.camera_hz,
            "cameras.hand.latency_ms": self.latency_ms,
            "cameras.fixed.rate_hz": ctrl_hz,
            "controller.rate_hz": ctrl_hz,
        }


FIELD_CASES: dict[str, FieldCase] = {c.name: c for c in (
    FieldCase("sway140_cam30_lat100", 30.0, 100.0),
    FieldCase("sway140_cam100_lat0", 100.0, 0.0),
    FieldCase("sway140_cam1000_lat0", 1000.0, 0.0),
    FieldCase("sway140_cam30_lat0", 30.0, 0.0),
    FieldCase("still_cam30_lat100", 30.0, 100.0, amplitude_deg=0.0, random_phase=False),
    FieldCase("still_cam1000_lat0", 1000.0, 0.0, amplitude_deg=0.0, random_phase=False),
)}

#: Issue 10's field case.
FIELD_CASE = FIELD_CASES["sway140_cam30_lat100"]


def field_case(name: str) -> FieldCase:
    """The field case ``name`` (one of :data:`FIELD_CASES`)."""
    return FIELD_CASES[require_option("field case", name, FIELD_CASES)]


__all__ = ["BASE_PRESET", "FIELD_CASE", "FIELD_CASES", "FieldCase", "field_case"]
