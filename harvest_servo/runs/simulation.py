"""The result of a MuJoCo simulation run (``harvest-servo simulate``) and its writer.

A :class:`SimulationResult` holds per-fruit outcomes (:class:`FruitOutcome`), the simulated and wall-clock time
(their ratio is the real-time factor), the video frames (every camera side by side with overlays, one per
controller tick that had fresh images), key frames per camera, and the run log (with compressed images).
:func:`write_simulation` writes ``metrics.json``::

    {"world": ..., "controller": ..., "fruits": [{"fruit_id", "reached", "cycle_s", "final_error_px",
      "contacts", "stem_natural_frequency_hz", ...}, ...], "real_time_factor": ..., ...}

``report.md``, ``keyframe_<camera>_<k>.png``, ``cameras.mp4`` and ``run.mcap``. Times in s, errors in px.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from harvest_servo.logs.runlog import RunLog
from harvest_servo.report.markdown import format_value
from harvest_servo.runs.result import MetricValue

_value = partial(format_value, digits=3)


@dataclass(frozen=True, eq=False)
class FruitOutcome:
    """One fruit's approach: ``reached`` (the IR switch / the grasp condition fired), ``cycle_s`` the simulated
    time to it (None when not reached), ``final_error_px`` the image error at the end (true image of the target
    against the desired point), ``contacts`` the contact counts by kind (physics steps with such a contact),
    ``stem_natural_frequency_hz`` of the fruit's stem pendulum (None where the world has none), ``extra`` any
    other flat metrics (JSON-safe)."""

    fruit_id: int
    reached: bool
    cycle_s: float | None
    final_error_px: float | None
    contacts: Mapping[str, int]
    stem_natural_frequency_hz: float | None
    extra: Mapping[str, MetricValue] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"fruit_id": self.fruit_id, "reached": self.reached, "cycle_s": self.cycle_s,
                "final_error_px": self.final_error_px, "contacts": dict(self.contacts),
                "stem_natural_frequency_hz": self.stem_natural_frequency_hz, **dict(self.extra)}


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """See the module docstring. ``video`` frames are RGB uint8 of one size; ``video_fps`` their rate;
    ``keyframes`` maps a camera name to ``(t, rgb)`` pairs; ``settings`` the run's parameters (JSON-safe)."""

    world: str
    controller: str
    fruits: Sequence[FruitOutcome]
    sim_time_s: float
    wall_time_s: float
    settings: Mapping[str, Any] = field(default_factory=dict)
    video: Sequence[np.ndarray] = ()
    video_fps: float = 30.0
    keyframes: Mapping[str, Sequence[tuple[float, np.ndarray]]] = field(default_factory=dict)
    log: RunLog | None = None
    summary: tuple[str, ...] = ()
    timings: Mapping[str, float] = field(default_factory=dict)

    @property
    def real_time_factor(self) -> float | None:
        """Simulated seconds per wall-clock second (> 1: faster than real time)."""
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else None

    def metrics(self) -> dict[str, Any]:
        rtf = self.real_time_factor
        return {"world": self.world, "controller": self.controller, "fruits": [f.to_json() for f in self.fruits],
                "n_fruits": len(self.fruits), "n_reached": sum(f.reached for f in self.fruits),
                "sim_time_s": self.sim_time_s, "wall_time_s": self.wall_time_s,
                "real_time_factor": None if rtf is None else float(rtf), "timings_s": dict(self.timings),
                "settings": dict(self.settings)}




def render_simulation_report(result: SimulationResult, files: Sequence[str]) -> str:
    m = result.metrics()
    rtf = m["real_time_factor"]
    lines = [f"# Simulation: {result.controller} in the {result.world}", "",
             f"{m['n_reached']} of {m['n_fruits']} fruit reached; {result.sim_time_s:.2f} s simulated in "
             f"{result.wall_time_s:.2f} s wall time (real-time factor {rtf:.2f}).", "", *result.summary, "",
             "## Fruit", "", "| fruit | reached | cycle (s) | final error (px) | contacts | stem f_n (Hz) |",
             "|---|---|---|---|---|---|"]
    for f in result.fruits:
        lines.append(f"| {f.fruit_id} | {f.reached} | {_value(f.cycle_s)} | {_value(f.final_error_px)} | "
                     f"{_value(dict(f.contacts))} | {_value(f.stem_natural_frequency_hz)} |")
    if result.timings:
        lines += ["", "## Where the time went (s)", "", "| part | wall s |", "|---|---|"]
        lines += [f"| {k} | {v:.2f} |" for k, v in result.timings.items()]
    pngs = [f for f in files if f.endswith(".png")]
    if pngs:
        lines += ["", "## Key frames", ""] + [f"![{f}]({f})" for f in pngs]
    lines += ["", "## Files", "", *(f"- `{f}`" for f in files), ""]
    return "\n".join(lines)


def write_simulation(result: SimulationResult, out_dir: Path) -> list[str]:
    """Write the outputs of the module docstring into ``out_dir``; returns the file names."""
    from harvest_servo.experiments.contract import jsonable
    from harvest_servo.report.video import VideoWriter, write_png

    out_dir = Path(out_dir)
    files = ["metrics.json"]
    for cam, frames in result.keyframes.items():
        for k, (_, rgb) in enumerate(frames):
            name = f"keyframe_{cam}_{k}.png"
            write_png(out_dir / name, rgb)
            files.append(name)
    if result.video:
        with VideoWriter(out_dir / "cameras.mp4", result.video_fps) as v:
            for frame in result.video:
                v.add(frame)
        files.append("cameras.mp4")
    if result.log is not None:
        from harvest_servo.logs.mcap_writer import write_mcap

        write_mcap(result.log, out_dir / "run.mcap")
        files.append("run.mcap")
    (out_dir / "metrics.json").write_text(json.dumps(jsonable(result.metrics()), indent=1, allow_nan=False) + "\n")
    files.append("report.md")
    (out_dir / "report.md").write_text(render_simulation_report(result, files))
    return files




def write_mission(report: object, extra: dict[str, Any], out_dir: Path, *, world: str, controller: str,
                  perception: str, fps: float = 10.0) -> list[str]:
    """The outputs of a harvest mission (``simulate --mission``): ``metrics.json`` with ``"mission"``
    (:meth:`~harvest_servo.mission.mission.MissionReport.to_json`), the real-time factor and the ground-truth harvest,
    ``report.md``, ``mission_timeline.png`` (:func:`~harvest_servo.report.mission_figures.mission_timeline`),
    ``cameras.mp4`` of the video frames when there are any and ``run.mcap`` when ``extra["run_log"]`` holds a
    :class:`~harvest_servo.logs.runlog.RunLog`."""
    from harvest_servo.experiments.contract import jsonable
    from harvest_servo.report.mission_figures import mission_timeline
    from harvest_servo.report.video import VideoWriter

    out_dir = Path(out_dir)
    mission = report.to_json()  # type: ignore[attr-defined]
    files = ["metrics.json", "report.md"]
    title = f"Harvest mission: {controller} in the {world} ({perception})"
    if mission_timeline(out_dir / "mission_timeline.png", mission, title):
        files.append("mission_timeline.png")
    frames = list(extra.get("frames") or [])
    if frames:
        with VideoWriter(out_dir / "cameras.mp4", fps) as v:
            for f in frames:
                v.add(f)
        files.append("cameras.mp4")
    run_log = extra.get("run_log")
    if isinstance(run_log, RunLog):
        from harvest_servo.logs.mcap_writer import write_mcap

        write_mcap(run_log, out_dir / "run.mcap")
        files.append("run.mcap")
    metrics = {"world": world, "controller": controller, "perception": perception, "mission": mission,
               "harvested_truth": list(extra.get("harvested_truth", [])), "sim_time_s": extra.get("sim_s"),
               "wall_time_s": extra.get("wall_s"), "real_time_factor": extra.get("real_time_factor")}
    (out_dir / "metrics.json").write_text(json.dumps(jsonable(metrics), indent=1, allow_nan=False) + "\n")
    m = mission
    lines = [f"# Harvest mission: {controller} in the {world}, perception {perception}", "",
             f"Fruit present {m['present']}, detected {m['detected']}, attempted {m['attempted']}, harvested "
             f"{m['harvested']} (success rate {_value(m['success_rate'])}); cycle time per fruit mean "
             f"{_value(m['cycle_s_mean'])} s, p95 {_value(m['cycle_s_p95'])} s; damage events {m['damage_events']}; "
             f"real-time factor {_value(metrics['real_time_factor'])}.", "", "## Failures by cause", ""]
    lines += [f"- {k}: {v}" for k, v in m["failures"].items()] or ["- none"]
    if "mission_timeline.png" in files:
        lines += ["", "## Timeline", "", "![mission timeline](mission_timeline.png)"]
    lines += ["", "## Attempts", "", "| fruit | attempt | start (s) | steps | ok | cause | s |",
              "|---|---|---|---|---|---|---|"]
    for a in m["attempts"]:
        lines.append(f"| {a['fruit_id']} | {a['attempt']} | {a['start_s']:.2f} | {' > '.join(a['steps'])} | "
                     f"{a['ok']} | {_value(a['cause'])} | {a['duration_s']:.2f} |")
    if "run.mcap" in files:
        lines += ["", "Open `run.mcap` in Foxglove (layout: `docs/foxglove_layout.json`): the arm and camera frames, "
                  "the fruit, each camera's images with its detections, and the mission step on `/mission/status`."]
    lines += ["", "## Files", "", *(f"- `{f}`" for f in files), ""]
    (out_dir / "report.md").write_text("\n".join(lines))
    return files


__all__ = ["FruitOutcome", "SimulationResult", "render_simulation_report", "write_mission", "write_simulation"]
