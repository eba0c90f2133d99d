"""Reproduction of Wang, Chu, Huang, Lian (seed ``003_7802d1acd4fdc398``): the dual-camera IBVS tomato harvester
of Sect. V in simulation. ``EXPERIMENT`` implements the reproduction contract."""

from __future__ import annotations

from harvest_servo.experiments.contract import ReproductionResult
from harvest_servo.experiments.wang.reproduction import WangConfig, run


class _Wang:
    name = "wang"
    title = "Wang, Chu, Huang, Lian: dual-camera IBVS tomato harvester (Sect. V)"
    seed_file = "003_7802d1acd4fdc398.txt"

    def config(self, *, quick: bool = False, seed: int = 0) -> WangConfig:
        return WangConfig(quick=quick, seed=seed)

    def run(self, config: WangConfig, *, progress: bool = False) -> ReproductionResult:
        return run(config, progress=progress)


EXPERIMENT = _Wang()

__all__ = ["EXPERIMENT", "WangConfig"]
