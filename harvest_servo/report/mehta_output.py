"""Writers of the Mehta 2016 reproduction and demo (edge layer): metrics.json, report.md, PNG figures."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from harvest_servo.experiments.mehta2016 import reproduction as mehta2016
from harvest_servo.report import mehta_figures, mehta_report


def reproduce(out_dir: Path, quick: bool = False, seed: int = 0, with_arm: bool = True,
              progress: bool = True) -> dict[str, Any]:
    """Run the reproduction, write ``metrics.json``, ``report.md`` and the figures into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics, traces, cfg = mehta2016.run(quick=quick, seed=seed, with_arm=with_arm, progress=progress)
    metrics["figures"] = mehta_figures.write_all(out_dir, cfg, traces, metrics)
    (out_dir / "metrics.json").write_text(json.dumps(mehta2016.jsonable(metrics), indent=1))
    (out_dir / "report.md").write_text(mehta_report.render(metrics))
    return metrics


def demo(out_dir: Path, seed: int = 0, progress: bool = True) -> dict[str, Any]:
    """The d_c = 140 mm demo: figures, ``metrics.json`` and ``report.md`` in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    res, cases, trace, cfg = mehta2016.demo_run(seed=seed, progress=progress)
    stem = cases[0].stem_m
    names = []
    for c, g, f in (("robust", "paper", "image_robust_paper.png"), ("robust", "bounding", "image_robust_bounding.png"),
                    ("nonrobust", "paper", "image_nonrobust.png")):
        title = f"{c}, {g} gammas, d_c = {res['d_c_mm']:.0f} mm"
        mehta_figures.image_plane(out_dir / f, cfg, cases, trace, c, g, title)
        names.append(f)
    mehta_figures.error_plots(out_dir / "rotation_error.png", out_dir / "translation_error.png", cases, trace, stem,
                              res["bounds"])
    mehta_figures.trajectory(out_dir / "trajectory.png", cases, trace, stem)
    res["figures"] = [*names, "rotation_error.png", "translation_error.png", "trajectory.png"]
    (out_dir / "metrics.json").write_text(json.dumps(mehta2016.jsonable(res), indent=1))
    (out_dir / "report.md").write_text(mehta_report.render_demo(res))
    return res
