"""Writers of the reproductions, one per registered experiment name, and of the demo.

A writer takes a :class:`~harvest_servo.experiments.contract.ReproductionResult` and a directory and writes
``metrics.json`` (``result.metrics_json()`` plus the list of figures; strict JSON: no NaN or Infinity),
``report.md`` and the PNG figures; it returns the names of the files it wrote. The command line writes into a
staging directory (:class:`~harvest_servo.report.output_dir.AtomicOutputDir`) and renames it into place.
An experiment without a writer of its own gets :func:`write_generic` (metrics and the claims table, no figures).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from harvest_servo.experiments.contract import Claim, ReproductionResult, jsonable
from harvest_servo.report import mehta_figures, mehta_report, wang_figures, wang_report
from harvest_servo.report.markdown import claims_table

Writer = Callable[[ReproductionResult, Path], list[str]]


def dump_json(path: Path, obj: Any) -> None:
    """Strict JSON (``allow_nan=False``): non-finite floats must already be ``None`` (see ``jsonable``)."""
    path.write_text(json.dumps(jsonable(obj), indent=1, allow_nan=False) + "\n")


def _metrics_with_figures(result: ReproductionResult, figures: list[str]) -> dict[str, Any]:
    return {**result.metrics_json(), "figures": figures}


def _write(result: ReproductionResult, out_dir: Path, figures: list[str],
           render: Callable[[dict[str, Any], list[Claim], list[str]], str]) -> list[str]:
    """metrics.json (with the figure list) and report.md beside the figures already written."""
    metrics = _metrics_with_figures(result, figures)
    dump_json(out_dir / "metrics.json", metrics)
    (out_dir / "report.md").write_text(render(metrics, result.claims, figures))
    return ["metrics.json", "report.md", *figures]


def write_mehta2016(result: ReproductionResult, out_dir: Path) -> list[str]:
    """Figures 3-7, B.13-B.15, the camera-rate and arm figures, metrics.json and report.md."""
    out_dir = Path(out_dir)
    figures = mehta_figures.write_all(out_dir, result.config, result.artifacts["traces"], result.metrics,
                                      result.artifacts.get("arm_traces"))
    return _write(result, out_dir, figures, mehta_report.render)


def write_wang(result: ReproductionResult, out_dir: Path) -> list[str]:
    """Gain analysis, gain study, events and campaign figures, metrics.json and report.md."""
    out_dir = Path(out_dir)
    figures = [p.name for p in wang_figures.write_figures(out_dir, result.metrics)]
    return _write(result, out_dir, figures, wang_report.render)


def write_generic(result: ReproductionResult, out_dir: Path) -> list[str]:
    """For an experiment without a writer of its own: metrics.json and a report with the claims table."""
    def render(metrics: dict[str, Any], claims: list[Claim], figures: list[str]) -> str:
        return "\n".join([f"# Reproduction: {result.name}", "", "## Claims", "", *claims_table(claims), ""])

    return _write(result, Path(out_dir), [], render)


#: name of a registered experiment -> its writer
WRITERS: dict[str, Writer] = {"mehta2016": write_mehta2016, "wang": write_wang}


def writer_for(name: str) -> Writer:
    return WRITERS.get(name, write_generic)


def _summary_mehta2016(result: ReproductionResult) -> str:
    m = result.metrics
    return f"{len(m['runs'])} runs in {m.get('wall_time_s', 0.0):.1f} s"


def _summary_wang(result: ReproductionResult) -> str:
    cp = jsonable(result.metrics["campaign"])

    def n(x: Any, nd: int = 2) -> str:
        return "—" if x is None else f"{x:.{nd}f}"

    return (f"success {n(100 * cp['success_rate'], 1)} % (paper 68.4 %), first-event iterations "
            f"{n(cp['mean_iterations_first_event'])} (3.10), time {n(cp['mean_time_first_event_s'])} s (21.20)")


#: name -> one line of headline numbers, printed by ``harvest-servo reproduce`` after the claim tally
SUMMARIES: dict[str, Callable[[ReproductionResult], str]] = {"mehta2016": _summary_mehta2016,
                                                             "wang": _summary_wang}


def summary_line(result: ReproductionResult) -> str:
    """``<name>: <headline numbers>; <k>/<n> claims matched``."""
    head = SUMMARIES.get(result.name)
    parts = []
    if head is not None:
        try:
            parts.append(head(result))
        except (KeyError, TypeError, ValueError):  # a headline must not fail a run whose results are written
            pass
    parts.append(f"{result.matched}/{len(result.claims)} claims matched")
    return f"{result.name}: " + "; ".join(parts)


# -- the demo (the seed's d_c = 140 mm case; not a registered reproduction) --------------------------------------

DEMO_FIGURES = (("robust", "paper", "image_robust_paper.png"), ("robust", "bounding", "image_robust_bounding.png"),
                ("nonrobust", "paper", "image_nonrobust.png"))


def write_demo(res: dict[str, Any], cases: list[Any], trace: Any, cfg: Any, out_dir: Path) -> list[str]:
    """The output of ``mehta2016.reproduction.demo_run``: three image-plane figures, the error plots, the
    trajectory, metrics.json and report.md."""
    out_dir = Path(out_dir)
    stem = cases[0].stem_m
    names: list[str] = []
    for c, g, f in DEMO_FIGURES:
        gam = "no gammas" if c == "nonrobust" else f"{g} gammas"
        title = f"{c}, {gam}, d_c = {res['d_c_mm']:.0f} mm, {res['camera_hz']:g} Hz"
        mehta_figures.image_plane(out_dir / f, cfg, cases, trace, c, g, title)
        names.append(f)
    mehta_figures.error_plots(out_dir / "rotation_error.png", out_dir / "translation_error.png", cases, trace, stem,
                              res["bounds"])
    names += ["rotation_error.png", "translation_error.png"]
    if mehta_figures.trajectory(out_dir / "trajectory.png", cases, trace, stem):
        names.append("trajectory.png")
    metrics = jsonable({**res, "figures": names})
    dump_json(out_dir / "metrics.json", metrics)
    (out_dir / "report.md").write_text(mehta_report.render_demo(metrics, names))
    return ["metrics.json", "report.md", *names]


__all__ = ["SUMMARIES", "WRITERS", "Writer", "dump_json", "summary_line", "write_demo",
           "write_generic", "write_mehta2016", "write_wang", "writer_for"]
