"""Reproduction of Mehta, MacKunis & Burks 2016 (seed ``000_57fd8b265aa3594f``): Section 7, Appendix B, the
gain design of Sect. 6 and the 7-DOF arm comparison. ``EXPERIMENT`` implements the reproduction contract."""

from __future__ import annotations

from dataclasses import replace

from harvest_servo.experiments.contract import ReproductionResult
from harvest_servo.experiments.mehta2016.reproduction import Mehta2016Config, run


class _Mehta2016:
    name = "mehta2016"
    title = "Mehta, MacKunis, Burks 2016: robust visual servo control of a citrus harvester (Sect. 7, App. B)"
    seed_file = "000_57fd8b265aa3594f.txt"

    def config(self, *, quick: bool = False, seed: int = 0, with_arm: bool = True) -> Mehta2016Config:
        cfg = Mehta2016Config.quick_config() if quick else Mehta2016Config()
        return replace(cfg, seed=seed, with_arm=with_arm)

    def run(self, config: Mehta2016Config, *, progress: bool = False) -> ReproductionResult:
        return run(config, progress=progress)


EXPERIMENT = _Mehta2016()

__all__ = ["EXPERIMENT", "Mehta2016Config"]
