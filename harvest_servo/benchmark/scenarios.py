"""The benchmark's scenarios (pure data): the field cases of :mod:`harvest_servo.scenarios.field_case` with the
faults of :mod:`harvest_servo.faults`, as configuration overrides of the ``mehta2016`` preset (kinematic citrus
world, Mehta, MacKunis, Burks 2016 Sect. 7) or of the ``wang`` preset (kinematic tomato SCARA world, Wang et al.).

Citrus scenarios run the hand camera at 100 Hz without latency unless named otherwise, the controller at the
camera rate, 8 s, the sway's phase drawn from the seed (as the field cases). The sway cases are the seed's ``d_c``
cases: the pendulum sway (53)-(54) with stem ``r = 400`` mm and amplitude ``A = asin(d_c / 2 r)`` (``d_c = 35, 70,
210`` mm), except ``sway140``, which is the field case's ``A = 10`` deg (``d_c = 138.9`` mm, the seed's "140").
Fault scenarios add a fault to ``sway140`` (``gust``: to the still fruit). ``sway140_cam30_lat100`` is issue 10's
field case exactly (:data:`~harvest_servo.scenarios.field_case.FIELD_CASE`).

MuJoCo scenarios (world ``citrus_mujoco``, only with ``harvest-servo benchmark --mujoco``): the Panda approaches
a seeded target fruit of the MuJoCo grove (:mod:`harvest_servo.worlds.mj.grove`, the default grove, seed 0) through
the rendered segmentation, every stem swung 10 deg out at the start, under the grove's seeded wind gusts (the
``wind_seed`` and the target drawn from the trial's seed; :mod:`harvest_servo.runs.benchmark_mujoco`):
``grove_wind`` the default gusts (0.5 gusts/s, mean peak 0.3 N), ``grove_gust_strong`` stronger and more frequent
gusts (1.5 gusts/s, mean peak 1.5 N); ``grove`` holds the :class:`GroveParams` overrides (field -> value).

``levels`` place a scenario on the report's plots: ``{plot family: level}`` (e.g. ``sway140`` is at ``d_c = 140``
mm on the sway plot, at 0 ms on the latency plot, at 100 Hz on the camera-rate plot, at 0 % on the drop-out plot).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

from harvest_servo.errors import require_option
from harvest_servo.scenarios.field_case import FIELD_CASE, FieldCase


class BenchWorld(enum.StrEnum):
    """Which world (and base preset) a scenario runs on."""

    CITRUS = "citrus_kinematic"
    TOMATO = "tomato_kinematic"
    MUJOCO = "citrus_mujoco"


BASE_PRESETS = {BenchWorld.CITRUS: "mehta2016", BenchWorld.TOMATO: "wang", BenchWorld.MUJOCO: "mehta2016-panda"}
STEM_MM = 400.0


@dataclass(frozen=True)
class BenchScenario:
    """One scenario: its ``world``, the citrus field case (``None`` in the tomato world), further ``overrides``
    (key path -> value), ``faults`` (the ``faults:`` list, plain mappings), plot ``levels`` and a description; in
    the MuJoCo world ``grove`` (GroveParams field -> value) and the episode's ``duration_s`` (s)."""

    name: str
    world: BenchWorld
    description: str
    case: FieldCase | None = None
    overrides: tuple[tuple[str, Any], ...] = ()
    faults: tuple[dict[str, Any], ...] = ()
    levels: dict[str, float] = field(default_factory=dict)
    grove: tuple[tuple[str, Any], ...] = ()
    duration_s: float = 5.0

    @property
    def mujoco(self) -> bool:
        return self.world is BenchWorld.MUJOCO

    @property
    def preset(self) -> str:
        return BASE_PRESETS[self.world]

    def config_overrides(self, seed: int) -> dict[str, Any]:
        """``key.path -> value`` overrides of :attr:`preset` for one run with ``seed``."""
        ov: dict[str, Any] = dict(self.case.overrides(seed)) if self.case is not None else {"seed": int(seed)}
        ov["name"] = self.name
        ov.update(dict(self.overrides))
        ov["faults"] = [dict(f) for f in self.faults]
        return ov


def _amplitude_deg(d_c_mm: float) -> float:
    return math.degrees(math.asin(d_c_mm / (2.0 * STEM_MM)))


def _case(name: str, camera_hz: float = 100.0, latency_ms: float = 0.0, d_c_mm: float | None = 140.0) -> FieldCase:
    if d_c_mm is None:
        return FieldCase(name, camera_hz, latency_ms, amplitude_deg=0.0, random_phase=False)
    amp = 10.0 if d_c_mm == 140.0 else _amplitude_deg(d_c_mm)
    return FieldCase(name, camera_hz, latency_ms, stem_mm=STEM_MM, amplitude_deg=amp)


def _citrus(name: str, description: str, case: FieldCase | None = None, faults: tuple[dict[str, Any], ...] = (),
            overrides: tuple[tuple[str, Any], ...] = (), **levels: float) -> BenchScenario:
    return BenchScenario(name, BenchWorld.CITRUS, description, case or _case(name), overrides, faults, levels)


def _dropout(p: float) -> dict[str, Any]:
    return {"kind": "detection_dropout", "probability": p}


_OUTLIERS = {"kind": "pixel_outliers", "probability": 0.1, "magnitude_px": 50.0}
_CALIB_CITRUS = {"kind": "calibration_offset", "translation_mm": [40.0, 0.0, 0.0], "rotation_deg": [0.0, 2.0, 0.0]}
_CALIB_TOMATO = {"kind": "calibration_offset", "translation_mm": [20.0, 0.0, 0.0]}
_GUST = {"kind": "gust", "time_s": 1.0, "impulse_mm_s": [300.0, 0.0, 100.0]}

_LIST: tuple[BenchScenario, ...] = (
    _citrus("still", "still fruit, 100 Hz camera", _case("still", d_c_mm=None), sway=0.0),
    _citrus("sway35", "35 mm sway (d_c), 100 Hz", _case("sway35", d_c_mm=35.0), sway=35.0),
    _citrus("sway70", "70 mm sway, 100 Hz", _case("sway70", d_c_mm=70.0), sway=70.0),
    _citrus("sway140", "140 mm sway, 100 Hz, no latency", _case("sway140"), sway=140.0, latency=0.0,
            camera_rate=100.0, dropout=0.0),
    _citrus("sway210", "210 mm sway, 100 Hz", _case("sway210", d_c_mm=210.0), sway=210.0),
    _citrus("dropout10", "140 mm sway, 10 % detection drop-out", _case("dropout10"), (_dropout(0.1),), dropout=10.0),
    _citrus("dropout30", "140 mm sway, 30 % detection drop-out", _case("dropout30"), (_dropout(0.3),), dropout=30.0),
    _citrus("dropout50", "140 mm sway, 50 % detection drop-out", _case("dropout50"), (_dropout(0.5),), dropout=50.0),
    _citrus("lat50", "140 mm sway, 100 Hz, 50 ms latency", _case("lat50", latency_ms=50.0), latency=50.0),
    _citrus("lat100", "140 mm sway, 100 Hz, 100 ms latency", _case("lat100", latency_ms=100.0), latency=100.0),
    _citrus("lat150", "140 mm sway, 100 Hz, 150 ms latency", _case("lat150", latency_ms=150.0), latency=150.0),
    _citrus("cam30", "140 mm sway, 30 Hz camera, no latency", _case("cam30", camera_hz=30.0), camera_rate=30.0),
    _citrus("cam1000", "140 mm sway, 1 kHz camera, no latency", _case("cam1000", camera_hz=1000.0),
            camera_rate=1000.0),
    _citrus("outliers", "140 mm sway, 10 % of centroids 50 px off", _case("outliers"), (_OUTLIERS,)),
    _citrus("calib", "140 mm sway, fixed camera mis-calibrated by 40 mm and 2 deg (localised by the fixed camera)",
            _case("calib"), (_CALIB_CITRUS,), (("estimator.fixed_camera_source", "fixed_camera"),)),
    _citrus("gust", "still fruit, a wind gust (0.3 m/s impulse) at t = 1 s", _case("gust", d_c_mm=None), (_GUST,)),
    _citrus(FIELD_CASE.name, "issue 10's field case: 140 mm sway, 30 Hz camera, 100 ms latency", FIELD_CASE),
    BenchScenario("tomato_still", BenchWorld.TOMATO, "Wang's tomato plant, one harvest event"),
    BenchScenario("tomato_dropout30", BenchWorld.TOMATO, "tomato event, 30 % EIH detection drop-out",
                  faults=(_dropout(0.3),)),
    BenchScenario("tomato_outliers", BenchWorld.TOMATO, "tomato event, 10 % EIH centroids 50 px off",
                  faults=(_OUTLIERS,)),
    BenchScenario("tomato_calib", BenchWorld.TOMATO, "tomato event, ETH camera dislocated by 20 mm",
                  faults=(_CALIB_TOMATO,)),
)

_MUJOCO: tuple[BenchScenario, ...] = (
    BenchScenario("grove_wind", BenchWorld.MUJOCO, "MuJoCo grove, Panda, a seeded target fruit, the default wind "
                  "gusts (0.5 /s, mean peak 0.3 N)"),
    BenchScenario("grove_gust_strong", BenchWorld.MUJOCO, "MuJoCo grove, Panda, a seeded target fruit, strong "
                  "gusts (1.5 /s, mean peak 1.5 N)",
                  grove=(("wind_gust_rate_hz", 1.5), ("wind_mean_force_n", 1.5))),
)

BENCH_SCENARIOS: dict[str, BenchScenario] = {s.name: s for s in (*_LIST, *_MUJOCO)}
#: What ``harvest-servo benchmark`` runs without ``--scenarios``: every kinematic scenario.
DEFAULT_SCENARIOS: tuple[str, ...] = tuple(s.name for s in _LIST)
#: The MuJoCo scenarios ``--mujoco`` adds.
MUJOCO_SCENARIOS: tuple[str, ...] = tuple(s.name for s in _MUJOCO)
#: Plot families: name -> (axis label, scenario names along it).
PLOT_FAMILIES: dict[str, str] = {"sway": "sway d_c (mm)", "dropout": "detection drop-out (%)",
                                 "latency": "camera latency (ms), 100 Hz", "camera_rate": "camera rate (Hz)"}


def bench_scenario(name: str) -> BenchScenario:
    """The scenario ``name`` (one of :data:`BENCH_SCENARIOS`)."""
    return BENCH_SCENARIOS[require_option("scenario", name, BENCH_SCENARIOS)]


__all__ = ["BASE_PRESETS", "BENCH_SCENARIOS", "DEFAULT_SCENARIOS", "MUJOCO_SCENARIOS", "PLOT_FAMILIES", "BenchScenario",
           "BenchWorld", "bench_scenario"]
