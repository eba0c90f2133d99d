"""The registry of reproductions: every package under ``harvest_servo.experiments`` that exposes ``EXPERIMENT``
(see :mod:`harvest_servo.experiments.contract`)."""

from __future__ import annotations

import importlib
import pkgutil
from functools import cache

from harvest_servo import experiments
from harvest_servo.errors import require_option
from harvest_servo.experiments.contract import Reproduction


@cache
def experiments_by_name() -> dict[str, Reproduction]:
    found: dict[str, Reproduction] = {}
    for info in sorted(pkgutil.iter_modules(experiments.__path__), key=lambda i: i.name):
        if not info.ispkg:
            continue
        mod = importlib.import_module(f"{experiments.__name__}.{info.name}")
        exp = getattr(mod, "EXPERIMENT", None)
        if exp is not None:
            found[exp.name] = exp
    return found


def names() -> list[str]:
    return list(experiments_by_name())


def get_experiment(name: str) -> Reproduction:
    """The reproduction called ``name``; a typed error lists the valid names."""
    reg = experiments_by_name()
    return reg[require_option("paper", name, reg)]
