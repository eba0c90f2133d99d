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
(1)-(10), :mod:`harvest_servo.control.tomato_event`). MuJoCo grove (the Panda): one representative of each law --
``ours``, ``robust_bounding`` (the ``mehta2016-panda`` preset's gammas, bounding a 0.4 m stem's 10 deg sway at 7
rad/s, more than the grove's short stems swing), ``nonrobust``, ``ibvs_current``, ``pbvs``, ``dual_camera_ibvs``;
the other variants are not applicable there (:data:`MUJOCO_ONLY_REPRESENTATIVES`).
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
#: Why a citrus variant does not run in the MuJoCo grove.
MUJOCO_ONLY_REPRESENTATIVES = ("a variant of a law the MuJoCo grove runs once (its rendered trials are costly): "
                               "the grove runs ours, robust_bounding, nonrobust, ibvs_current, pbvs and "
                               "dual_camera_ibvs")
_PAPER_GAINS = ("the printed gammas (55)-(57) belong to the seed's scene; on the Panda in the grove the robust law "
                "runs with the preset's bounding gammas (robust_bounding)")
_MJ = (BenchWorld.CITRUS, BenchWorld.MUJOCO)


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
    world_reasons: tuple[tuple[BenchWorld, str], ...] = ()

    def applies(self, world: BenchWorld) -> bool:
        return world in self.worlds

    def reason_for(self, world: BenchWorld) -> str | None:
        """Why this controller does not run in ``world`` (``None`` where it runs)."""
        if self.applies(world):
            return None
        reasons = dict(self.world_reasons)
        if world is BenchWorld.MUJOCO:
            return reasons.get(world, MUJOCO_ONLY_REPRESENTATIVES)
        return reasons.get(world, self.not_applicable)

    def overrides_for(self, world: BenchWorld) -> tuple[tuple[str, Any], ...]:
        """The overrides in ``world`` (key path -> value)."""
        return dict(self.world_overrides).get(world, self.overrides)


def _ibvs(name: str, label: str, interaction: str = "current", adaptive: list[float] | None = None,
          worlds: tuple[BenchWorld, ...] = (BenchWorld.CITRUS,)) -> BenchController:
    ov: tuple[tuple[str, Any], ...] = (("controller.kind", "fruit_ibvs"), ("controller.ibvs.lambda_", 1.5),
                                        ("controller.ibvs.interaction", interaction),
                                        ("controller.ibvs.adaptive", adaptive))
    return BenchController(name, label, worlds, ov, _CITRUS_ONLY)


_LIST = (
    BenchController(OURS, "ours (sway-predictive robust)", _MJ,
                    (("controller.kind", "predictive_robust"),), _CITRUS_ONLY),
    BenchController("robust_paper", "Mehta robust, printed gains", (BenchWorld.CITRUS,),
                    (("controller.kind", "robust_citrus"),), _CITRUS_ONLY,
                    world_reasons=((BenchWorld.MUJOCO, _PAPER_GAINS),)),
    BenchController("robust_bounding", "Mehta robust, bounding gammas", _MJ,
                    (("controller.kind", "robust_citrus"),), _CITRUS_ONLY, bounding_gammas=True),
    BenchController("nonrobust", "Mehta non-robust", _MJ,
                    (("controller.kind", "nonrobust_citrus"),), _CITRUS_ONLY),
    _ibvs("ibvs_current", "IBVS, current L", worlds=_MJ),
    _ibvs("ibvs_desired", "IBVS, desired L", "desired"),
    _ibvs("ibvs_mean", "IBVS, mean L", "mean"),
    _ibvs("ibvs_adaptive", "IBVS, current L, adaptive gain", adaptive=[3.0, 1.0, 5.0]),
    BenchController("pbvs", "PBVS", _MJ,
                    (("controller.kind", "fruit_pbvs"), ("controller.ibvs.lambda_", 1.5)), _CITRUS_ONLY),
    BenchController("dual_camera_ibvs", "Wang dual-camera IBVS", (*_MJ, BenchWorld.TOMATO),
                    (("controller.kind", "dual_camera_ibvs"),), "",
                    world_overrides=((BenchWorld.CITRUS, (("controller.kind", "dual_camera_citrus"),)),
                                     (BenchWorld.MUJOCO, (("controller.kind", "dual_camera_citrus"),)))),
)

BENCH_CONTROLLERS: dict[str, BenchController] = {c.name: c for c in _LIST}
DEFAULT_CONTROLLERS: tuple[str, ...] = tuple(BENCH_CONTROLLERS)


def bench_controller(name: str) -> BenchController:
    """The controller ``name`` (one of :data:`BENCH_CONTROLLERS`)."""
    return BENCH_CONTROLLERS[require_option("controller", name, BENCH_CONTROLLERS)]


__all__ = ["BENCH_CONTROLLERS", "DEFAULT_CONTROLLERS", "MUJOCO_ONLY_REPRESENTATIVES", "OURS", "SEED_CONTROLLERS",
           "BenchController", "bench_controller"]
