"""The benchmark's controllers (pure data): which law, with which configuration overrides, runs in which world,
and why a controller is not applicable where it is not.

Citrus world (camera-twist robot, Mehta 2016's stages): ``ours`` (:mod:`harvest_servo.control.predictive_robust`),
``robust_paper`` (Mehta (12), (20), (23) with the printed gains (55)-(57)), ``robust_bounding`` (the same with the
gammas bounding the scenario's sway, :func:`~harvest_servo.experiments.mehta2016.reproduction.gammas_for`; set by
:mod:`harvest_servo.runs.benchmark`), ``nonrobust`` (gamma = 0), the classic fruit baselines
(:mod:`harvest_servo.control.fruit_ibvs` with the current, desired and mean interaction matrix at ``lambda = 1.5``
1/s and with ViSP's adaptive gain ``(3, 1, 5)``; :mod:`harvest_servo.control.fruit_pbvs` at ``lambda = 1.5`` 1/s;
our choice of gain: a 1.5 m approach in about 3 s, no overshoot behind a 100 ms latency), and ``dual_camera_ibvs``,
Wang et al.'s discrete dual-camera IBVS (1)-(10) on the free flyer
(:mod:`harvest_servo.control.dual_camera_citrus`: the fixed-camera estimate's setpoint, one (4)-(7) step per settled
hand-camera capture, the approach along the optical axis; Wang's gain 0.2 and 10 iterations, moves at ours' approach
speed bound). Tomato world (SCARA position setpoints, one harvest event): ``dual_camera_ibvs`` (Wang et al.
(1)-(10), :mod:`harvest_servo.control.tomato_event`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from harvest_servo.benchmark.scenarios import BenchWorld
from harvest_servo.errors import require_option

#: The seed papers' controllers ours is compared with in the field-case claim (Mehta 2016's and Wang et al.'s).
SEED_CONTROLLERS = ("robust_paper", "robust_bounding", "nonrobust", "dual_camera_ibvs")
OURS = "ours"

_CITRUS_ONLY = ("a camera-twist law of the citrus world; the tomato world's SCARA takes one position setpoint per "
                "capture (Wang's event), and no twist adapter exists there")


@dataclass(frozen=True)
class BenchController:
    """One controller: ``name``, a ``label`` for the report, the ``worlds`` it runs in, the ``overrides`` (key path
    -> value; ``world_overrides`` replaces them in the worlds it names) and the reason it is not applicable
    elsewhere."""

    name: str
    label: str
    worlds: tuple[BenchWorld, ...]
    overrides: tuple[tuple[str, Any], ...]
    not_applicable: str
    bounding_gammas: bool = False
    world_overrides: tuple[tuple[BenchWorld, tuple[tuple[str, Any], ...]], ...] = ()

    def applies(self, world: BenchWorld) -> bool:
        return world in self.worlds

    def overrides_for(self, world: BenchWorld) -> tuple[tuple[str, Any], ...]:
        """The overrides in ``world`` (key path -> value)."""
        return dict(self.world_overrides).get(world, self.overrides)


def _ibvs(name: str, label: str, interaction: str = "current", adaptive: list[float] | None = None
          ) -> BenchController:
    ov: tuple[tuple[str, Any], ...] = (("controller.kind", "fruit_ibvs"), ("controller.ibvs.lambda_", 1.5),
                                        ("controller.ibvs.interaction", interaction),
                                        ("controller.ibvs.adaptive", adaptive))
    return BenchController(name, label, (BenchWorld.CITRUS,), ov, _CITRUS_ONLY)


_LIST = (
    BenchController(OURS, "ours (sway-predictive robust)", (BenchWorld.CITRUS,),
                    (("controller.kind", "predictive_robust"),), _CITRUS_ONLY),
    BenchController("robust_paper", "Mehta robust, printed gains", (BenchWorld.CITRUS,),
                    (("controller.kind", "robust_citrus"),), _CITRUS_ONLY),
    BenchController("robust_bounding", "Mehta robust, bounding gammas", (BenchWorld.CITRUS,),
                    (("controller.kind", "robust_citrus"),), _CITRUS_ONLY, bounding_gammas=True),
    BenchController("nonrobust", "Mehta non-robust", (BenchWorld.CITRUS,),
                    (("controller.kind", "nonrobust_citrus"),), _CITRUS_ONLY),
    _ibvs("ibvs_current", "IBVS, current L"),
    _ibvs("ibvs_desired", "IBVS, desired L", "desired"),
    _ibvs("ibvs_mean", "IBVS, mean L", "mean"),
    _ibvs("ibvs_adaptive", "IBVS, current L, adaptive gain", adaptive=[3.0, 1.0, 5.0]),
    BenchController("pbvs", "PBVS", (BenchWorld.CITRUS,),
                    (("controller.kind", "fruit_pbvs"), ("controller.ibvs.lambda_", 1.5)), _CITRUS_ONLY),
    BenchController("dual_camera_ibvs", "Wang dual-camera IBVS", (BenchWorld.CITRUS, BenchWorld.TOMATO),
                    (("controller.kind", "dual_camera_ibvs"),), "",
                    world_overrides=((BenchWorld.CITRUS, (("controller.kind", "dual_camera_citrus"),)),)),
)

BENCH_CONTROLLERS: dict[str, BenchController] = {c.name: c for c in _LIST}
DEFAULT_CONTROLLERS: tuple[str, ...] = tuple(BENCH_CONTROLLERS)


def bench_controller(name: str) -> BenchController:
    """The controller ``name`` (one of :data:`BENCH_CONTROLLERS`)."""
    return BENCH_CONTROLLERS[require_option("controller", name, BENCH_CONTROLLERS)]


__all__ = ["BENCH_CONTROLLERS", "DEFAULT_CONTROLLERS", "OURS", "SEED_CONTROLLERS", "BenchController",
           "bench_controller"]
