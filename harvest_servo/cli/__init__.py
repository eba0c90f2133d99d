"""Command line ``harvest-servo``: one module per command group.

* ``demo`` (:mod:`.demo`): the seed's d_c = 140 mm citrus case, robust vs non-robust;
* ``reproduce <paper>`` (:mod:`.reproduce`): one subcommand per registered reproduction;
* ``analyze citrus-gains | dual-camera-gain`` (:mod:`.analyze`): gain design and gain intervals;
* ``config show | check`` (:mod:`.config`): presets as YAML, validation of a configuration file;
* ``run CONFIG`` (:mod:`.run`): one configured closed loop with its metrics, report, figures and log;
* ``sweep CONFIG`` (:mod:`.sweep`): a parameter grid times seeded trials, locally or on Ray;
* ``log summary FILE`` (:mod:`.log`): channels, message counts and time span of a run's MCAP log;
* ``simulate --world citrus|greenhouse`` (:mod:`.simulate`): a controller on MuJoCo physics with rendered cameras;
* ``perception eval | detect`` (:mod:`.perception`): detectors against rendered ground truth; detection on files;
* ``benchmark`` (:mod:`.benchmark`): controllers x scenarios (faults, latency, camera rate) x seeded trials;
* ``stress`` (:mod:`.stress`): N randomized trials (worlds, controllers, faults) counting crashes, NaN and over-limit
  commands (exit 3 when it finds any);
* ``ros run | sim | config`` (:mod:`.ros`): the ROS 1 node, its simulator, a robot's starting configuration;
* ``calibrate intrinsics | hand-eye | render-demo`` (:mod:`.calibrate`): camera calibration for a real robot;
* ``servo visp-4pts`` (:mod:`harvest_servo.cli_servo`, mounted when it imports).

Exit codes: 0 success; 2 bad input (one line on stderr naming the flag as typed and the valid range); 130
interrupted (Ctrl-C; an interrupted run leaves earlier results whole); 1 any other failure (one line, no
traceback; ``HARVEST_SERVO_DEBUG=1`` re-raises it).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

from harvest_servo import __version__
from harvest_servo.cli import analyze, demo, log, perception, reproduce, run, simulate, sweep
from harvest_servo.cli import benchmark as benchmark_cli
from harvest_servo.cli import config as config_cli
from harvest_servo.cli.inputs import PROG, Parser, choices_metavar, one_line
from harvest_servo.errors import HarvestServoError

EXIT_OK, EXIT_FAILURE, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def _mount_servo(sub: argparse._SubParsersAction) -> None:
    """``servo`` from :mod:`harvest_servo.cli_servo`, if that module exists and imports (it is optional here)."""
    try:
        from harvest_servo import cli_servo
    except Exception:  # an unfinished optional command group must not break the others
        return
    add = getattr(cli_servo, "add_servo_parser", None)
    if add is not None:
        add(sub)


def build_parser() -> Parser:
    p = Parser(prog=PROG, description="Vision-guided fruit-harvesting robots: reproductions of the seed papers, "
               f"the {demo.dc_label()} demo (the seed's 140 mm case), gain analyses, configured runs with Foxglove "
               "logs, Monte Carlo sweeps and classic visual-servoing baselines.",
               epilog="Exit codes: 0 ok, 2 bad input, 130 interrupted, 1 other failure.")
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}",
                   help="print the version and exit")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    demo.add_parser(sub)
    reproduce.add_parser(sub)
    analyze.add_parser(sub)
    config_cli.add_parser(sub)
    run.add_parser(sub)
    sweep.add_parser(sub)
    benchmark_cli.add_parser(sub)
    __import__("harvest_servo.cli.stress", fromlist=["add_parser"]).add_parser(sub)  # stress (issue 10)
    log.add_parser(sub)
    simulate.add_parser(sub)
    perception.add_parser(sub)
    __import__("harvest_servo.cli.calibrate", fromlist=["add_parser"]).add_parser(sub)  # calibrate (issue 11)
    __import__("harvest_servo.cli.ros", fromlist=["add_parser"]).add_parser(sub)  # ros run|sim|config
    _mount_servo(sub)
    sub.metavar = choices_metavar(sub)
    return p


def _say(message: str) -> None:
    print(f"{PROG}: {one_line(message)}", file=sys.stderr)


def _guard(work: Callable[[], int]) -> int:
    """Run ``work``; typed errors become one stderr line and an exit code (see the module docstring)."""
    try:
        return int(work())
    except KeyboardInterrupt:
        _say("interrupted")
        return EXIT_INTERRUPTED
    except HarvestServoError as exc:
        _say(f"error: {exc}")
        return EXIT_USAGE
    except BrokenPipeError:  # e.g. piped into head: nothing more to say
        try:
            sys.stdout = open(os.devnull, "w")  # stays open until exit
        except OSError:
            pass
        return EXIT_FAILURE
    except OSError as exc:
        _say(f"error: {exc}")
        return EXIT_FAILURE
    except Exception as exc:
        if os.environ.get("HARVEST_SERVO_DEBUG"):
            raise
        _say(f"internal error: {type(exc).__name__}: {exc} (HARVEST_SERVO_DEBUG=1 shows the traceback)")
        return EXIT_FAILURE


def run_command(func: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """Run a parsed command with the error handling of :func:`main`; returns the exit code."""
    return _guard(lambda: func(args))


def _parse_and_run(argv: list[str] | None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error already printed as one line
        return exc.code if isinstance(exc.code, int) else (EXIT_OK if exc.code is None else EXIT_USAGE)
    return int(args.func(args))


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``harvest-servo`` console script; returns the exit code."""
    return _guard(lambda: _parse_and_run(argv))


__all__ = ["build_parser", "main", "run_command"]
