"""``harvest-servo simulate --world citrus|greenhouse --controller NAME [--config FILE] --out DIR``: a controller
on MuJoCo physics with rendered cameras. Writes metrics.json (per fruit: reached, cycle_s, final_error_px,
contacts, stem_natural_frequency_hz; the real-time factor), report.md, key frames (PNG), cameras.mp4 (every camera
side by side with overlays) and run.mcap (with the images)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from harvest_servo.cli.inputs import CliInputError, add_no_progress, add_number, add_out, add_seed, staged_output

if TYPE_CHECKING:
    from harvest_servo.config.schema import RunConfig

CONTROLLERS = {"citrus": ("robust_citrus", "nonrobust_citrus"), "greenhouse": ("dual_camera_ibvs",)}
#: --perception per world: citrus colour / rendered segmentation; greenhouse colour from pixels / the seed's
#: confidence model on the rendered views (``perception.tomato_pixels.TomatoPerception``).
PERCEPTIONS = {"citrus": ("color", "segmentation"), "greenhouse": ("color", "model")}


def _config(ns: argparse.Namespace) -> RunConfig:
    from harvest_servo.config.load import load_config

    if ns.config is None:
        base: str | Path = "mehta2016-panda" if ns.world == "citrus" else "wang"
    else:
        base = Path(ns.config)
        if not base.is_file():
            raise CliInputError(f"argument --config: {ns.config!r} is not a readable file")
    return load_config(base, [*(ns.set or []), f"controller.kind={ns.controller}", f"seed={ns.seed}"])


def _simulate(ns: argparse.Namespace) -> int:
    valid = CONTROLLERS[ns.world]
    ns.controller = ns.controller.replace("-", "_")  # dual-camera-ibvs == dual_camera_ibvs
    if ns.controller not in valid:
        raise CliInputError(f"argument --controller: {ns.controller!r} does not run in the {ns.world} world; "
                            f"choose one of {list(valid)}")
    cfg = _config(ns)
    from harvest_servo.runs.simulation import write_simulation

    valid_perception = PERCEPTIONS[ns.world]
    if ns.perception is not None and ns.perception not in valid_perception:
        raise CliInputError(f"argument --perception: {ns.perception!r} does not run in the {ns.world} world; "
                            f"choose one of {list(valid_perception)}")
    if ns.mission:
        if ns.world == "greenhouse":
            return _mission_greenhouse(ns, cfg)
        return _mission(ns, cfg)
    with staged_output("--out", ns.out) as tmp:
        if ns.world == "citrus":
            from harvest_servo.runs.simulate_citrus import CitrusSimulation, simulate_citrus
            from harvest_servo.worlds.mj.grove import GroveParams

            grove = GroveParams(n_fruit=ns.fruits, n_leaves=ns.leaves, seed=ns.scene_seed,
                                prescribed_motion=ns.prescribed)
            sim = CitrusSimulation(grove=grove, duration_s=ns.duration, config=cfg, video=not ns.no_video,
                                   wind=not ns.no_wind, seed=ns.seed, perception=ns.perception or "segmentation")
            result = simulate_citrus(sim, progress=not ns.no_progress)
        else:
            from harvest_servo.perception.tomato_pixels import TomatoPerception
            from harvest_servo.runs.simulate_greenhouse import simulate_greenhouse
            from harvest_servo.worlds.mj.greenhouse import GreenhouseParams

            result = simulate_greenhouse(params=GreenhouseParams(seed=ns.scene_seed), n_events=ns.fruits,
                                         seed=ns.seed, gain=cfg.controller.ibvs.dual_camera_gain,
                                         max_iterations=cfg.controller.ibvs.dual_camera_max_iterations,
                                         video=not ns.no_video,
                                         perception=TomatoPerception(ns.perception or "model"))
        files = write_simulation(result, tmp)
    m = result.metrics()
    print(f"{result.controller} in the {result.world}: {m['n_reached']} of {m['n_fruits']} fruit reached, "
          f"{result.sim_time_s:.2f} s simulated, real-time factor {m['real_time_factor']:.2f}")
    for f in result.fruits:
        cyc = "—" if f.cycle_s is None else f"{f.cycle_s:.2f} s"
        err = "—" if f.final_error_px is None else f"{f.final_error_px:.1f} px"
        print(f"  fruit {f.fruit_id}: reached {f.reached}, cycle {cyc}, final error {err}")
    print(f"wrote {len(files)} files to {ns.out}/ (see report.md, cameras.mp4)")
    return 0


def _mission_greenhouse(ns: argparse.Namespace, cfg: RunConfig) -> int:
    import json

    from harvest_servo.experiments.contract import jsonable
    from harvest_servo.perception.tomato_pixels import TomatoPerception
    from harvest_servo.runs.mission_greenhouse import run_greenhouse_mission
    from harvest_servo.runs.simulation import write_simulation
    from harvest_servo.worlds.mj.greenhouse import GreenhouseParams

    with staged_output("--out", ns.out) as tmp:
        result, m = run_greenhouse_mission(GreenhouseParams(seed=ns.scene_seed), seed=ns.seed,
                                           gain=cfg.controller.ibvs.dual_camera_gain,
                                           max_iterations=cfg.controller.ibvs.dual_camera_max_iterations,
                                           video=not ns.no_video,
                                           perception=TomatoPerception(ns.perception or "color"))
        files = write_simulation(result, tmp)
        metrics = json.loads((tmp / "metrics.json").read_text())
        metrics["mission"] = m
        metrics["perception"] = result.settings["perception"]
        (tmp / "metrics.json").write_text(json.dumps(jsonable(metrics), indent=1, allow_nan=False) + "\n")
        with open(tmp / "report.md", "a") as f:
            f.write("\n## Mission\n\n" + "\n".join(f"- {k}: {v}" for k, v in m.items()) + "\n")
    print(f"harvest mission ({ns.controller}, perception {result.settings['perception']}): present "
          f"{m['present']}, detected {m['detected']}, attempted "
          f"{m['attempted']}, harvested {m['harvested']}; failures {m['failures'] or 'none'}")
    print(f"wrote {len(files)} files to {ns.out}/ (see report.md)")
    return 0


def _mission(ns: argparse.Namespace, cfg: RunConfig) -> int:
    ns.perception = ns.perception or "color"
    from harvest_servo.runs.mission_citrus import run_citrus_mission
    from harvest_servo.runs.simulation import write_mission
    from harvest_servo.worlds.mj.grove import GroveParams

    grove = GroveParams(n_fruit=ns.fruits, n_leaves=ns.leaves, seed=ns.scene_seed, prescribed_motion=ns.prescribed)
    with staged_output("--out", ns.out) as tmp:
        report, extra = run_citrus_mission(grove, seed=ns.seed, perception=ns.perception, video=not ns.no_video,
                                           wind=not ns.no_wind, config=cfg)
        files = write_mission(report, extra, tmp, world="citrus grove", controller=ns.controller,
                              perception=ns.perception)
    m = report.to_json()
    print(f"harvest mission ({ns.controller}, perception {ns.perception}): present {m['present']}, detected "
          f"{m['detected']}, attempted {m['attempted']}, harvested {m['harvested']}; "
          f"failures {m['failures'] or 'none'}")
    print(f"wrote {len(files)} files to {ns.out}/ (see report.md)")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("simulate", help="a controller on MuJoCo physics with rendered cameras (grove, greenhouse)",
                       description=__doc__)
    p.add_argument("--world", choices=sorted(CONTROLLERS), default="citrus", help="the MuJoCo world")
    p.add_argument("--controller", default=None, metavar="NAME",
                   help="robust_citrus or nonrobust_citrus (citrus), dual_camera_ibvs (greenhouse; also spelt "
                        "dual-camera-ibvs); default: the world's first")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="a run configuration (YAML) for the gains, switching and limits (default: the "
                        "mehta2016-panda / wang preset)")
    p.add_argument("--set", action="append", metavar="KEY.PATH=VALUE", default=[],
                   help="override a configuration key (repeatable)")
    add_out(p, what="simulation's outputs")
    add_number(p, "--duration", lo=0.0, hi=3600.0, lo_open=True, unit="s", default=6.0,
               help="the longest approach per fruit")
    add_number(p, "--fruits", lo=1, hi=50, integer=True, default=3,
               help="citrus: fruit in the grove (one approach each); greenhouse: harvest events")
    add_number(p, "--leaves", lo=0, hi=1000, integer=True, default=120, help="citrus: leaves (occlusion level)")
    add_number(p, "--scene-seed", lo=0, hi=2**31 - 1, integer=True, default=0, help="seed of the generated scene")
    add_seed(p)
    p.add_argument("--no-video", action="store_true", help="no RGB rendering, video, key frames or image log")
    p.add_argument("--no-wind", action="store_true", help="citrus: no wind gusts")
    p.add_argument("--mission", action="store_true",
                   help="the whole harvest: citrus (survey, map, order, approach, grip, detach, retrieve, drop per "
                        "fruit) instead of one approach per fruit; greenhouse: events until no ripe target is left")
    p.add_argument("--perception", choices=("color", "model", "segmentation"), default=None,
                   help="citrus: the detector of the approach's cameras (and of the mission's survey): colour from "
                        "pixels, or the rendered segmentation (default: segmentation for the approaches, color with "
                        "--mission); greenhouse: colour from pixels, or the seed's confidence model on the rendered "
                        "views (default: model for the events, color with --mission)")
    p.add_argument("--prescribed", action="store_true",
                   help="citrus: the fruit follow the seed's sway (53)-(54) (mocap) instead of their stems' physics")
    add_no_progress(p)

    def run(ns: argparse.Namespace) -> int:
        if ns.controller is None:
            ns.controller = CONTROLLERS[ns.world][0]
        return _simulate(ns)

    p.set_defaults(func=run)
    return p
