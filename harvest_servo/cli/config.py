"""``harvest-servo config show PRESET | check FILE [--set key.path=value ...]``: print a preset as YAML (what it
prints loads back to the same configuration), or validate a configuration file. A bad file or override exits 2
with the key path and the valid range (``controller.gains.k_omega: must be > 0 ..., got -1``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from harvest_servo.cli.inputs import CliInputError


def _overrides(ns: argparse.Namespace) -> list[str]:
    return list(ns.set or [])


def _show(ns: argparse.Namespace) -> int:
    from harvest_servo.config.load import load_config, to_yaml

    print(to_yaml(load_config(ns.preset, _overrides(ns))), end="")
    return 0


def _check(ns: argparse.Namespace) -> int:
    from harvest_servo.config.load import load_config

    path = Path(ns.file)
    if not path.is_file():
        raise CliInputError(f"argument FILE: {ns.file!r} is not a readable file")
    cfg = load_config(path, _overrides(ns))
    print(f"{path}: ok ({cfg.world.kind} world, {cfg.controller.kind} controller)")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    from harvest_servo.config.presets import PRESETS

    p = sub.add_parser("config", help="show a preset configuration or check a configuration file",
                       description=__doc__)
    cs = p.add_subparsers(dest="config_command", metavar="{show,check}", required=True)
    s = cs.add_parser("show", help="print a preset as YAML", description="Print a preset as YAML.")
    s.add_argument("preset", choices=sorted(PRESETS), help="preset name")
    s.add_argument("--set", action="append", metavar="KEY.PATH=VALUE", help="override a key (repeatable)")
    s.set_defaults(func=_show)
    c = cs.add_parser("check", help="validate a YAML configuration file", description="Validate a configuration.")
    c.add_argument("file", metavar="FILE", help="the YAML file")
    c.add_argument("--set", action="append", metavar="KEY.PATH=VALUE", help="override a key (repeatable)")
    c.set_defaults(func=_check)
