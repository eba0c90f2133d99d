"""Refactors keep the numbers: both reproductions (quick grids) against the metrics stored before the stages /
runner restructuring (``tests/snapshots``). Floats compare with a relative tolerance for float noise; wall times
and figure lists are excluded. A number that must change because a bug is fixed is updated here *and* named in
the closing note of the issue that fixed it."""

from __future__ import annotations

import json
import math
import pathlib
from typing import Any

import pytest

from harvest_servo.experiments.registry import get_experiment

SNAP = pathlib.Path(__file__).parent / "snapshots"
EXCLUDED = {"wall_time_s", "figures", "_traces"}


def _diff(a: Any, b: Any, path: str, out: list[str], rtol: float = 1e-6, atol: float = 1e-9) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in EXCLUDED:
                continue
            if k not in a or k not in b:
                out.append(f"{path}.{k}: missing on one side")
                continue
            _diff(a[k], b[k], f"{path}.{k}", out, rtol, atol)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: length {len(a)} != {len(b)}")
            return
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _diff(x, y, f"{path}[{i}]", out, rtol, atol)
    elif isinstance(a, bool) or isinstance(b, bool) or a is None or b is None or isinstance(a, str):
        if a != b:
            out.append(f"{path}: {a!r} != {b!r}")
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)):
        if not math.isclose(float(a), float(b), rel_tol=rtol, abs_tol=atol):
            out.append(f"{path}: {a!r} != {b!r}")
    elif a != b:
        out.append(f"{path}: {a!r} != {b!r}")


@pytest.mark.parametrize("paper", ["mehta2016", "wang"])
def test_reproduction_matches_snapshot(paper: str) -> None:
    exp = get_experiment(paper)
    result = exp.run(exp.config(quick=True, seed=0), progress=False)
    got = json.loads(json.dumps(result.metrics_json()))
    want = json.loads((SNAP / f"{paper}_quick.json").read_text())
    mismatches: list[str] = []
    _diff(want, got, paper, mismatches)
    assert not mismatches, "\n".join(mismatches[:40])
