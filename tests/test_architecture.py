"""Layers never import upward (../shared/ARCHITECTURE.md): geometry/cameras/analysis <- stages <- worlds <- edges."""

import ast
import pathlib

import harvest_servo

LAYER = {"errors": 0, "geometry": 1, "cameras": 1, "analysis": 1, "stages": 1,
         "perception": 2, "estimation": 2, "control": 2, "safety": 2, "robots": 2, "calibration": 2,
         "worlds": 3, "runner": 3, "faults": 3,
         "experiments": 4, "mission": 4, "benchmark": 4, "scenarios": 4,
         "config": 5, "logs": 5, "report": 5,
         "runs": 6, "sweeps": 7, "node": 7, "cli": 8, "cli_servo": 8, "ros": 8}
ROOT = pathlib.Path(harvest_servo.__file__).parent


def _layer_of(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] != "harvest_servo" or len(parts) < 2:
        return None
    return LAYER.get(parts[1])


def test_no_upward_imports():
    bad = []
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT)
        if rel.name == "__init__.py" and len(rel.parts) == 1:
            continue
        own = _layer_of("harvest_servo." + ".".join(rel.with_suffix("").parts))
        assert own is not None, f"{rel} is in no layer"
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            for n in names:
                lay = _layer_of(n)
                if lay is not None and lay > own:
                    bad.append(f"{rel} (layer {own}) imports {n} (layer {lay})")
    assert not bad, "\n".join(bad)


def test_maths_has_no_io_or_plotting():
    for path in [p for d in ("geometry", "cameras", "analysis") for p in (ROOT / d).rglob("*.py")]:
        src = path.read_text()
        for forbidden in ("matplotlib", "open(", "print(", "tqdm", "json"):
            assert forbidden not in src, f"{path.name} uses {forbidden}"
