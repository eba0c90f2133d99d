"""The contract every reproduction implements, and its claim records.

A reproduction is a package under ``harvest_servo.experiments`` whose ``__init__`` exposes ``EXPERIMENT``: an
object with a ``name``, a ``title``, the seed file it reproduces, ``config(quick=..., seed=...)`` returning its
frozen configuration, and ``run(config, progress=...)`` returning a :class:`ReproductionResult` (no I/O). The
command line's ``reproduce`` subcommands and the report writers are built from the registry
(:mod:`harvest_servo.experiments.registry`); a third paper is one new package.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Protocol

import numpy as np


class Verdict(Enum):
    """How a claim of the paper fares in our reproduction."""

    MATCHED = "matched"
    DEVIATES = "deviates"
    NOT_APPLICABLE = "not applicable"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class Claim:
    """One claim of a paper: what the paper says, what we measured, the verdict and the reason for it.

    ``condition`` names the setting the claim was checked under (e.g. ``"bounding gammas"``)."""

    claim: str
    paper: str
    ours: str
    verdict: Verdict
    reason: str = ""
    condition: str = ""

    def to_dict(self) -> dict[str, str]:
        return {"claim": self.claim, "paper": self.paper, "ours": self.ours, "verdict": self.verdict.value,
                "reason": self.reason, "condition": self.condition}


@dataclass
class ReproductionResult:
    """What ``run`` returns: the metrics (JSON-able numbers and records), the claims, the configuration and
    in-memory artefacts (traces) that the figure writers need but that are not serialised."""

    name: str
    metrics: dict[str, Any]
    claims: list[Claim]
    config: Any
    artifacts: dict[str, Any] = field(default_factory=dict)

    @property
    def matched(self) -> int:
        return sum(c.verdict is Verdict.MATCHED for c in self.claims)

    def metrics_json(self) -> dict[str, Any]:
        """The metrics with the claims as records, finite numbers only (NaN and inf become ``null``)."""
        return jsonable({**self.metrics, "claims": [c.to_dict() for c in self.claims]})


class Reproduction(Protocol):
    """The contract of a paper package."""

    name: str
    title: str
    seed_file: str

    def config(self, *, quick: bool = False, seed: int = 0) -> Any: ...

    def run(self, config: Any, *, progress: bool = False) -> ReproductionResult: ...


def jsonable(x: Any) -> Any:
    """Plain JSON types; non-finite floats become ``None`` (JSON has no NaN or Infinity); enums by value."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, Enum):
        return jsonable(x.value)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    return x
