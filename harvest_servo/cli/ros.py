"""``harvest-servo ros run CONFIG`` / ``ros sim CONFIG`` / ``ros config``: the ROS 1 node and its simulator
(docs/ros.md); ``ros replay CONFIG BAG`` replays a recorded bag into the node offline (JSON summary on stdout);
``ros export-calibration BAG --out DIR`` writes a bag's images and tf poses in the calibration format.

CONFIG is a YAML file, a preset name, or ``ros_citrus`` (``ros_citrus_vga``: 640 x 480 cameras), the ``mehta2016``
preset with the settings a loop over the wire needs (:data:`harvest_servo.node.configs.ROS_CITRUS_OVERRIDES`), or
``ros_tomato`` (the ``wang`` preset with 15 Hz cameras): a tomato configuration (``world.kind: tomato_kinematic``, as
``wang``) runs the tomato SCARA node and sim (joint setpoints instead of twists). ``ros sim --world mujoco`` runs the
MuJoCo citrus world (rendered cameras, a Panda driven by the received twists) instead of the synthetic one;
``ros config`` prints that YAML to start a robot's file from. Both commands need a running roscore
(``ROS_MASTER_URI``) and the ROS packages (``sh scripts/ensure_ros.sh``); without them they exit 2 with one line.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from harvest_servo.cli.inputs import CliInputError, OutputDirType, add_number, staged_output

ENCODINGS = ("rgb8", "bgr8")


def _config(ns: argparse.Namespace):  # type: ignore[no-untyped-def]
    from harvest_servo.config.presets import PRESETS
    from harvest_servo.node.configs import node_config

    src = ns.config
    if src not in PRESETS and src not in ("ros_citrus", "ros_citrus_vga", "ros_tomato"):
        from pathlib import Path

        if not Path(src).is_file():
            raise CliInputError(f"argument CONFIG: {src!r} is neither a preset (ros_citrus, ros_citrus_vga, "
                                f"ros_tomato, {', '.join(sorted(PRESETS))}) nor a readable file")
    return node_config(src, list(ns.set or []))


def _run(ns: argparse.Namespace) -> int:
    from harvest_servo.ros.node import run_node

    return run_node(_config(ns))


def _sim(ns: argparse.Namespace) -> int:
    from harvest_servo.node.configs import is_tomato_config
    from harvest_servo.ros.sim import run_sim

    cfg = _config(ns)
    if ns.world == "mujoco" and is_tomato_config(cfg):
        raise CliInputError("argument --world: mujoco is the citrus world; a tomato CONFIG has only 'synthetic'")
    if ns.joint_speed_scale != 1.0 and not is_tomato_config(cfg):
        raise CliInputError("argument --joint-speed-scale: only the tomato sim has a joint-position arm")
    return run_sim(cfg, stop_cameras_after_s=ns.stop_cameras_after, duration_s=ns.duration,
                   image_encoding=ns.encoding, depth=not ns.no_depth, world=ns.world,
                   depth_encoding=ns.depth_encoding, joint_speed_scale=float(ns.joint_speed_scale))


def _show(ns: argparse.Namespace) -> int:
    from harvest_servo.config.load import to_yaml
    from harvest_servo.node.configs import ros_citrus_config

    print(to_yaml(ros_citrus_config(vga=ns.vga)), end="")
    return 0


def _bag(ns: argparse.Namespace) -> str:
    from pathlib import Path

    if not Path(ns.bag).is_file():
        raise CliInputError(f"argument BAG: {ns.bag!r} is not a readable file")
    return str(ns.bag)


def _replay(ns: argparse.Namespace) -> int:
    import json
    import math

    import numpy as np

    from harvest_servo.ros.bag import replay_bag

    bag = _bag(ns)
    res = replay_bag(bag, _config(ns))
    cmds = [o for o in res.commands if math.isfinite(o.image_stamp_s)]
    lat = [o for o in res.outputs if o.publish]
    seen = sum(1 for o in cmds if o.detections.get("hand"))
    v = np.array([np.linalg.norm(o.v) for o in lat]) if lat else np.zeros(0)
    summary = {"bag": bag, "images": res.images, "commands": len(lat), "commands_from_images": len(cmds),
               "images_with_hand_detection": seen,
               "max_speed_m_s": float(v.max()) if v.size else 0.0,
               "final_node_status": str(res.outputs[-1].node_status) if res.outputs else None}
    print(json.dumps(summary, indent=2))
    return 0


def _export(ns: argparse.Namespace) -> int:
    from harvest_servo.ros.bag import export_calibration

    bag = _bag(ns)
    with staged_output("--out", ns.out) as tmp:  # an unwritable --out fails before the bag is read
        try:
            res = export_calibration(bag, tmp, image_topic_name=ns.image_topic, base_frame=ns.base,
                                     flange_frame=ns.flange, every=int(ns.every), max_images=ns.max_images)
        except (UnicodeDecodeError, ValueError, OSError) as exc:
            raise CliInputError(f"argument BAG: {bag!r} is not a readable rosbag ({type(exc).__name__})") from exc
        except Exception as exc:  # rosbag's own exceptions (ROSBagException, ...) without importing rosbag here
            if type(exc).__module__.startswith("rosbag"):
                raise CliInputError(f"argument BAG: {bag!r} is not a readable rosbag ({exc})") from exc
            raise
    poses = Path(ns.out) / Path(res.poses_path).name
    print(f"{res.written} images with poses ({res.skipped} without a tf at their stamp) -> {poses}")
    return 0 if res.written else 1


def _add_config(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", metavar="CONFIG",
                   help="ros_citrus, ros_citrus_vga, ros_tomato, a preset name (wang: tomato) or a YAML file")
    p.add_argument("--set", action="append", metavar="KEY.PATH=VALUE", default=[],
                   help="override a configuration key (repeatable)")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("ros", help="the ROS 1 node (ros run) and its simulator (ros sim)", description=__doc__)
    rsub = p.add_subparsers(dest="ros_command", metavar="{run,sim,replay,export-calibration,config}",
                             required=True)
    r = rsub.add_parser("run", help="the node: images in, camera twists (citrus) or joint setpoints (tomato) out "
                        "(needs roscore)",
                        description=__doc__)
    _add_config(r)
    r.set_defaults(func=_run)
    s = rsub.add_parser("sim", help="the simulator: rendered cameras out, twists / joint setpoints in (needs roscore)",
                        description=__doc__)
    _add_config(s)
    add_number(s, "--stop-cameras-after", lo=0.0, hi=1e6, unit="s", default=None,
               help="stop publishing images after this much simulated time (the halt test)")
    add_number(s, "--duration", lo=0.0, hi=1e6, lo_open=True, unit="s", default=None,
               help="exit after this much simulated time (default: run until SIGINT)")
    s.add_argument("--encoding", choices=ENCODINGS, default="rgb8", help="colour image encoding")
    s.add_argument("--no-depth", action="store_true", help="do not publish the depth images")
    s.add_argument("--world", choices=("synthetic", "mujoco"), default="synthetic",
                   help="citrus: the synthetic sim or the MuJoCo world (rendered cameras, Panda arm)")
    s.add_argument("--depth-encoding", choices=("16UC1", "32FC1"), default="16UC1",
                   help="tomato: the ETH depth image (16UC1 mm or 32FC1 m)")
    add_number(s, "--joint-speed-scale", lo=0.0, hi=100.0, lo_open=True, default=1.0,
               help="tomato: scale the arm's joint speeds (a slow arm for the halt test)")
    s.set_defaults(func=_sim)
    rp = rsub.add_parser("replay", help="replay a recorded bag into the node offline (no roscore); JSON summary",
                         description=__doc__)
    _add_config(rp)
    rp.add_argument("bag", metavar="BAG", help="a bag with the camera images, camera_info and tf")
    rp.set_defaults(func=_replay)
    e = rsub.add_parser("export-calibration", help="a bag's images + tf poses in the calibration format",
                        description=__doc__)
    e.add_argument("bag", metavar="BAG", help="a bag with an image topic and tf")
    e.add_argument("--out", type=OutputDirType(), metavar="DIR", required=True,
                   help="directory for img_NNN.png and poses.yaml (docs/calibration.md)")
    e.add_argument("--image-topic", default="/camera_hand/image_raw", help="the image topic")
    e.add_argument("--base", default="base", help="the robot's base frame")
    e.add_argument("--flange", default=None, help="the flange frame (default: the images' frame_id)")
    add_number(e, "--every", lo=1, hi=1e6, integer=True, default=1, help="keep every n-th image")
    add_number(e, "--max-images", lo=1, hi=1e6, integer=True, default=None, help="stop after this many images")
    e.set_defaults(func=_export)
    c = rsub.add_parser("config", help="print the ros_citrus configuration as YAML", description=__doc__)
    c.add_argument("--vga", action="store_true", help="640 x 480 cameras")
    c.set_defaults(func=_show)
    return p


__all__ = ["add_parser"]
