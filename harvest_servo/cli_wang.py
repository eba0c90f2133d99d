"""The Wang et al. command-line pieces under their former names, for callers that mount them on a parser of their
own. The main CLI (:mod:`harvest_servo.cli`) builds ``reproduce wang`` from the registry and ``analyze
dual-camera-gain`` in :mod:`harvest_servo.cli.analyze`; these functions add the same subcommands, and their
``func`` returns the exit code (2 for bad input, with one line on stderr) instead of raising.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from harvest_servo.cli import analyze, reproduce, run_command


def _guarded(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    func: Callable[[argparse.Namespace], int] = p.get_default("func")
    p.set_defaults(func=lambda ns: run_command(func, ns))
    return p


def add_analyze_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """``dual-camera-gain`` (``--f-eth PX --f-eih PX --z-eth MIN MAX --z-eih MIN MAX [--json]``)."""
    return _guarded(analyze.add_dual_camera_gain_parser(subparsers))


def add_reproduce_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """``wang`` (``--out DIR [--quick] [--seed N] [--no-progress]``)."""
    return _guarded(reproduce.add_experiment_parser(subparsers, "wang"))


__all__ = ["add_analyze_parser", "add_reproduce_parser"]
