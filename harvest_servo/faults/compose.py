"""Compose fault models with a run's stages, seeded.

Fault ``i`` of the list draws from its own generator, ``default_rng(SeedSequence([FAULT_ENTROPY, seed]).spawn(n)
[i])``: the same seed gives the same draws; the run's own generator (``default_rng(seed)``) is never drawn from by a
fault, so the world, the cameras and the other stages draw exactly what they draw without faults; and a fault's
draws do not depend on the faults after it in the list. Faults are applied in the order of their
:class:`~harvest_servo.faults.base.FaultStage` (a gust replaces the world's fruit motion before an actuator fault
wraps the world; a camera fault wraps the camera before the estimator is wrapped), and in list order within one.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from harvest_servo.errors import require_range
from harvest_servo.faults.base import Fault, Stages
from harvest_servo.runner import Runner

#: mixed into every fault generator's seed, so that the faults' streams are not any other user's of the run seed
FAULT_ENTROPY = 0x66_61_75_6C_74  # "fault"


def fault_generators(seed: int, n: int) -> list[np.random.Generator]:
    """One independent generator per fault, from the run seed (see the module docstring)."""
    s = int(require_range("seed", seed, 0, 2**63 - 1))
    return [np.random.default_rng(c) for c in np.random.SeedSequence([FAULT_ENTROPY, s]).spawn(int(n))]


def apply_faults(stages: Stages, faults: Sequence[Fault | None], seed: int) -> Stages:
    """``stages`` with every fault applied (see the module docstring); an empty list returns ``stages`` itself. A
    ``None`` entry stands for a fault the caller applies itself (the tomato world's calibration offset): it keeps
    its place, so that the other faults draw what they draw with it."""
    if not faults:
        return stages
    rngs = fault_generators(seed, len(faults))
    present = [(i, f) for i, f in enumerate(faults) if f is not None]
    for i, f in sorted(present, key=lambda p: (int(p[1].stage), p[0])):
        stages = f.apply(stages, rngs[i])
    return stages


def runner_stages(runner: Runner) -> Stages:
    """The stages of ``runner`` a fault may wrap."""
    return Stages(runner.world, runner.robot, tuple(runner.cameras), dict(runner.perception), runner.estimator)


def with_faults(runner: Runner, faults: Sequence[Fault], seed: int) -> Runner:
    """A runner with ``runner``'s controller, safety stage, timing and recorder, and its other stages wrapped by
    ``faults`` (``runner`` itself when there are none)."""
    if not faults:
        return runner
    s = apply_faults(runner_stages(runner), faults, seed)
    assert s.world is not None and s.robot is not None and s.estimator is not None
    return Runner(s.world, s.robot, s.cameras, s.perception, s.estimator, runner.controller, runner.safety,
                  runner.timing, runner.recorder)


__all__ = ["FAULT_ENTROPY", "apply_faults", "fault_generators", "runner_stages", "with_faults"]
