"""``harvest-servo ros run CONFIG`` / ``ros sim CONFIG`` / ``ros config``: the ROS 1 node and its simulator
(docs/ros.md).

CONFIG is a YAML file, a preset name, or ``ros_citrus`` (``ros_citrus_vga``: 640 x 480 cameras), the ``mehta2016``
preset with the settings a loop over the wire needs (:data:`harvest_servo.node.configs.ROS_CITRUS_OVERRIDES`);
``ros config`` prints that YAML to start a robot's file from. Both commands need a running roscore
(``ROS_MASTER_URI``) and the ROS packages (``sh scripts/ensure_ros.sh``); without them they exit 2 with one line.
"""

from __future__ import annotations

import argparse

from harvest_servo.cli.inputs import CliInputError, add_number

ENCODINGS = ("rgb8", "bgr8")


def _config(ns: argparse.Namespace):  # type: ignore[no-untyped-def]
    from harvest_servo.config.presets import PRESETS
    from harvest_servo.node.configs import node_config

    src = ns.config
    if src not in PRESETS and src not in ("ros_citrus", "ros_citrus_vga"):
        from pathlib import Path

        if not Path(src).is_file():
            raise CliInputError(f"argument CONFIG: {src!r} is neither a preset (ros_citrus, ros_citrus_vga, "
                                f"{', '.join(sorted(PRESETS))}) nor a readable file")
    return node_config(src, list(ns.set or []))


def _run(ns: argparse.Namespace) -> int:
    from harvest_servo.ros.node import run_node

    return run_node(_config(ns))


def _sim(ns: argparse.Namespace) -> int:
    from harvest_servo.ros.sim import run_sim

    return run_sim(_config(ns), stop_cameras_after_s=ns.stop_cameras_after, duration_s=ns.duration,
                   image_encoding=ns.encoding, depth=not ns.no_depth)


def _show(ns: argparse.Namespace) -> int:
    from harvest_servo.config.load import to_yaml
    from harvest_servo.node.configs import ros_citrus_config

    print(to_yaml(ros_citrus_config(vga=ns.vga)), end="")
    return 0


def _add_config(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", metavar="CONFIG", help="ros_citrus, ros_citrus_vga, a preset name or a YAML file")
    p.add_argument("--set", action="append", metavar="KEY.PATH=VALUE", default=[],
                   help="override a configuration key (repeatable)")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("ros", help="the ROS 1 node (ros run) and its simulator (ros sim)", description=__doc__)
    rsub = p.add_subparsers(dest="ros_command", metavar="{run,sim,config}", required=True)
    r = rsub.add_parser("run", help="the citrus node: images in, camera twists out (needs roscore)",
                        description=__doc__)
    _add_config(r)
    r.set_defaults(func=_run)
    s = rsub.add_parser("sim", help="the simulator: rendered cameras out, twists in (needs roscore)",
                        description=__doc__)
    _add_config(s)
    add_number(s, "--stop-cameras-after", lo=0.0, hi=1e6, unit="s", default=None,
               help="stop publishing images after this much simulated time (the halt test)")
    add_number(s, "--duration", lo=0.0, hi=1e6, lo_open=True, unit="s", default=None,
               help="exit after this much simulated time (default: run until SIGINT)")
    s.add_argument("--encoding", choices=ENCODINGS, default="rgb8", help="colour image encoding")
    s.add_argument("--no-depth", action="store_true", help="do not publish the depth images")
    s.set_defaults(func=_sim)
    c = rsub.add_parser("config", help="print the ros_citrus configuration as YAML", description=__doc__)
    c.add_argument("--vga", action="store_true", help="640 x 480 cameras")
    c.set_defaults(func=_show)
    return p


__all__ = ["add_parser"]
