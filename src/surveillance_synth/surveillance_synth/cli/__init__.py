"""The command line of CONTRACT §5: ``python -m surveillance_synth VERB ...``.

- ``solve GAME --spec SPEC [--partition FILE] [--strategy-out FILE] [--json]``
  (:mod:`.solve`)
- ``verify GAME STRATEGY|COUNTEREXAMPLE --spec SPEC [--json]`` (:mod:`.verify`)
- ``kstar GAME [--spec-form 'G p{K}'] [--partition P] [--json]``: the least K, proved
  both ways (:mod:`.kstar`)
- ``export WORLD`` (:mod:`.export`)
- ``import-map MAP --overlay OVERLAY [--cell 1.0] -o WORLD``: a Nav2 / map_server map
  made a ``surveillance-world/1`` file (:mod:`.import_map`)
- ``regions WORLD [--count N] [--kstar] [-o WORLD]``: regions of a map, each region's
  least K and the team's composed bound (:mod:`.regions`)
- ``detector-budget --miss-rate Q --steps N --risk E [WORLD]``: the consecutive misses
  to plan for, and the K* they cost on a world (:mod:`.detector_budget`)

GAME is a ``surveillance-game/1`` file or a ``surveillance-world/1`` grid-world file;
for a world, ``--partition`` may also name one of the world's partitions. With
``--overlay``, GAME (or WORLD) is a map_server map YAML, imported on the fly.

Each verb is a module with ``add_arguments`` and ``run``, as ros2cli's verbs are, and
``FILES``, what it reads and writes (:mod:`.files`, checked before it runs); a verb
imports the solver, the map reader or numpy only when it runs. The rules every program
of the suite follows (one-line errors, exit statuses) are :mod:`.program`'s.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Sequence

from surveillance_msgs_py import exit_status
from surveillance_synth import __version__
from surveillance_synth.cli import (
    detector_budget,
    export,
    import_map,
    kstar,
    regions,
    solve,
    verify,
)
from surveillance_synth.cli.files import FILES_DEST
from surveillance_synth.cli.program import OneLineParser, Program, run, say
from surveillance_synth.formats.files import limits

VERBS = {"solve": solve, "verify": verify, "kstar": kstar, "export": export}
VERBS["import-map"] = import_map
VERBS["regions"] = regions
VERBS["detector-budget"] = detector_budget


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``surveillance_synth`` and each verb's own (``VERBS``)."""
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="log more (-vv: debug)")
    parser.add_argument(
        "--max-locations",
        type=int,
        help=f"refuse games and maps with more locations (default {limits.MAX_LOCATIONS})",
    )
    parser.add_argument(
        "--max-file-mb",
        type=float,
        help=f"refuse larger input files (default {limits.MAX_FILE_BYTES >> 20} MB)",
    )
    verbs = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=OneLineParser)
    for name, module in VERBS.items():
        verb = verbs.add_parser(name, help=module.HELP)
        module.add_arguments(verb)
        verb.set_defaults(run=module.run, **{FILES_DEST: module.FILES})


def _run_verb(args: argparse.Namespace) -> int:
    if args.verb is None:
        say(
            PROGRAM.prog,
            "error: a verb is expected: solve, verify, kstar, export, import-map, regions or "
            "detector-budget "
            "(--help says more)",
        )
        return exit_status.BAD_INPUT
    for option, name, value in (
        ("--max-locations", "SURVEILLANCE_MAX_LOCATIONS", args.max_locations),
        ("--max-file-mb", "SURVEILLANCE_MAX_FILE_MB", args.max_file_mb),
    ):
        if value is not None:
            if not (value > 0 and math.isfinite(value) and value <= limits.MAX_SETTING):
                most = limits.MAX_SETTING
                say(PROGRAM.prog, f"error: {option}: expected a positive number up to {most}")
                return exit_status.BAD_INPUT
            os.environ[name] = str(value)
    status: int = args.run(args)
    return status


PROGRAM = Program(
    prog="surveillance_synth",
    description=(
        "Synthesize surveillance strategies by belief abstraction and "
        "counterexample-guided refinement (Bharadwaj, Dimitrova, Topcu)."
    ),
    add_arguments=add_arguments,
    run=_run_verb,
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``surveillance_synth`` and its verbs."""
    parser = OneLineParser(prog=PROGRAM.prog, description=PROGRAM.description)
    add_arguments(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    return run(PROGRAM, argv)
