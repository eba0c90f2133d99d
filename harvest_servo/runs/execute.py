"""Run one configuration: pick the world's builder by ``world.kind``, check that the robot and controller kinds
belong to that world, run, return a :class:`~harvest_servo.runs.result.RunResult`.

world kind -> robot kinds, controller kinds::

    citrus_kinematic   free_flyer, panda   robust_citrus, nonrobust_citrus, predictive_robust, fruit_ibvs,
                                           fruit_pbvs, dual_camera_citrus
    tomato_kinematic   scara               dual_camera_ibvs
    visp_free_camera   free_flyer          classic_ibvs, pbvs
"""

from __future__ import annotations

from collections.abc import Callable

from harvest_servo.config.load import ConfigKeyError
from harvest_servo.config.schema import RunConfig
from harvest_servo.runs.result import RunResult
from harvest_servo.stages.recorder import Recorder

#: world kind -> (robot kinds, controller kinds)
COMPATIBLE: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "citrus_kinematic": (("free_flyer", "panda"), ("robust_citrus", "nonrobust_citrus", "predictive_robust",
                                                    "fruit_ibvs", "fruit_pbvs", "dual_camera_citrus")),
    "tomato_kinematic": (("scara",), ("dual_camera_ibvs",)),
    "visp_free_camera": (("free_flyer",), ("classic_ibvs", "pbvs")),
}


def check_kinds(cfg: RunConfig) -> None:
    """Raise :class:`ConfigKeyError` naming ``robot.kind`` / ``controller.kind`` when it does not fit the world."""
    robots, controllers = COMPATIBLE[cfg.world.kind]
    errors = []
    if cfg.robot.kind not in robots:
        errors.append(("robot.kind", f"{cfg.robot.kind!r} does not run in world {cfg.world.kind!r}; "
                                     f"choose one of {list(robots)}"))
    if cfg.controller.kind not in controllers:
        errors.append(("controller.kind", f"{cfg.controller.kind!r} does not run in world {cfg.world.kind!r}; "
                                          f"choose one of {list(controllers)}"))
    if errors:
        raise ConfigKeyError(errors)


def _builder(kind: str) -> Callable[..., RunResult]:
    if kind == "citrus_kinematic":
        from harvest_servo.runs.citrus import run_citrus_config

        return run_citrus_config
    if kind == "tomato_kinematic":
        from harvest_servo.runs.tomato import run_tomato_config

        return run_tomato_config
    from harvest_servo.runs.visp import run_visp_config

    return run_visp_config


def execute(cfg: RunConfig, *, log: bool = True, progress: bool = False, tap: Recorder | None = None) -> RunResult:
    """Run ``cfg`` once. ``log=False`` keeps only the metrics (a sweep's trial); the result is a function of
    ``cfg`` alone (its ``seed`` seeds every random draw). ``tap``: a recorder that sees every controller tick beside
    the run's own (:class:`~harvest_servo.stages.recorder.TeeRecorder`; the runs on the runner: citrus, tomato)."""
    check_kinds(cfg)
    return _builder(cfg.world.kind)(cfg, log=log, progress=progress, tap=tap)


__all__ = ["COMPATIBLE", "check_kinds", "execute"]
