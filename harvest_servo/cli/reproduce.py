"""``harvest-servo reproduce <paper>``: one subcommand per registered reproduction
(:mod:`harvest_servo.experiments.registry`), each with ``--out``, ``--quick``, ``--seed``, ``--no-progress`` and
the options of its hook in :data:`OPTION_HOOKS` (``--no-arm`` for mehta2016). A new paper package gets its
subcommand without a change here."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from harvest_servo.cli.inputs import add_no_progress, add_out, add_seed, choices_metavar, show_progress, staged_output
from harvest_servo.experiments import registry


@dataclass(frozen=True)
class OptionHook:
    """Experiment-specific options: ``add`` puts them on the subcommand, ``config_kwargs`` turns the parsed
    values into keyword arguments of the experiment's ``config``."""

    add: Callable[[argparse.ArgumentParser], None]
    config_kwargs: Callable[[argparse.Namespace], dict[str, Any]]


def _add_mehta2016(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-arm", action="store_true", help="skip the 7-DOF arm comparison")


OPTION_HOOKS: dict[str, OptionHook] = {
    "mehta2016": OptionHook(_add_mehta2016, lambda ns: {"with_arm": not ns.no_arm}),
}


def _reproduce(ns: argparse.Namespace) -> int:
    from harvest_servo.report.writers import summary_line, writer_for

    exp = registry.get_experiment(ns.paper)
    hook = OPTION_HOOKS.get(ns.paper)
    cfg = exp.config(quick=ns.quick, seed=ns.seed, **(hook.config_kwargs(ns) if hook else {}))
    with staged_output("--out", ns.out) as tmp:
        result = exp.run(cfg, progress=show_progress(ns))
        files = writer_for(ns.paper)(result, tmp)
    print(summary_line(result))
    print(f"wrote {len(files)} files to {ns.out}/ (see report.md)")
    return 0


def add_experiment_parser(papers: argparse._SubParsersAction, name: str) -> argparse.ArgumentParser:
    """The ``reproduce <name>`` subcommand of one registered experiment."""
    exp = registry.get_experiment(name)
    p = papers.add_parser(name, help=exp.title,
                          description=f"{exp.title}. Seed file {exp.seed_file}. Runs the reproduction and writes "
                                      "metrics.json, report.md and PNG figures into --out.")
    add_out(p)
    p.add_argument("--quick", action="store_true", help="reduced grids and campaigns (for tests and smoke runs)")
    add_seed(p)
    add_no_progress(p)
    hook = OPTION_HOOKS.get(name)
    if hook is not None:
        hook.add(p)
    p.set_defaults(func=_reproduce, paper=name)
    return p


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """``reproduce`` with one subcommand per registered experiment. If the registry cannot be loaded (a paper
    package that does not import), the other commands still work and ``reproduce`` says why it cannot."""
    try:
        names = registry.names()
    except Exception as exc:  # the rest of the command line must not depend on every paper package importing
        problem = f"{type(exc).__name__}: {exc}"
        rep = sub.add_parser("reproduce", help=f"unavailable: the experiment registry failed to load ({problem})")
        rep.add_argument("paper", nargs=argparse.REMAINDER, help="(unavailable)")

        def _unavailable(ns: argparse.Namespace) -> int:
            raise RuntimeError(f"reproduce is unavailable: the experiment registry failed to load ({problem})")

        rep.set_defaults(func=_unavailable)
        return rep
    rep = sub.add_parser("reproduce", help="reproduce a seed paper: " + ", ".join(names),
                         description="Reproduce a seed paper in simulation; one subcommand per registered "
                                     "reproduction.")
    papers = rep.add_subparsers(dest="paper", metavar="PAPER", required=True)
    for name in names:
        add_experiment_parser(papers, name)
    papers.metavar = choices_metavar(papers)
    return rep
