"""``surveillance_synth verify GAME FILE --spec SPEC``: an answer checked independently.

A strategy (CONTRACT §4) or a counterexample (the output of ``solve --json``) is checked
against the exact belief-set game of Section II-B by :mod:`surveillance_synth.check.verify`,
which shares nothing with the solver. Exit 0 winning, 1 not, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from surveillance_msgs_py import exit_status
from surveillance_synth.cli.files import Files, Read
from surveillance_synth.cli.options import add_map_options
from surveillance_synth.formats.errors import InputError, StrategyError

HELP = "check a strategy, or a counterexample, against the exact belief game"
FILES = Files(
    reads=(Read("game", "GAME"), Read("strategy", "STRATEGY"), Read("overlay", "--overlay"))
)


def add_arguments(verb: argparse.ArgumentParser) -> None:
    """The arguments of ``verify``."""
    verb.add_argument("game", type=Path, help="surveillance-game/1 or grid-world file")
    verb.add_argument(
        "strategy",
        type=Path,
        help="surveillance-strategy/1 file, or a counterexample (the output of solve --json)",
    )
    verb.add_argument("--spec", required=True, help="specification to check")
    verb.add_argument("--json", action="store_true", help="print one JSON object")
    add_map_options(verb)


def run(args: argparse.Namespace) -> int:
    """Check the file; exit 0 when it is a win, 1 when not."""
    from surveillance_synth.check.verify import (
        verify_counterexample,
        verify_strategy,
    )
    from surveillance_synth.cli.options import map_options
    from surveillance_synth.formats.files.strict_json import load_json
    from surveillance_synth.formats.inputs import load_any
    from surveillance_synth.model.spec import parse_spec
    from surveillance_synth.refinement.concrete_counterexample import (
        ConcreteCounterexample,
    )
    from surveillance_synth.solve.strategy import FORMAT, strategy_from_json

    game, world = load_any(args.game, map_options(args))
    place = world.place if world is not None else str  # row, col and metres of a world
    where = world.place_target if world is not None else _target_place(game)
    spec = parse_spec(args.spec)
    spec.check_labels(game)
    data = load_json(args.strategy, "strategy or counterexample file", StrategyError)
    if (
        isinstance(data, dict)
        and data.get("format") != FORMAT
        and ("counterexample" in data or ("nodes" in data and "next" not in data))
    ):
        try:
            cex = ConcreteCounterexample.from_json(data, game)
        except InputError as exc:
            raise InputError(f"{args.strategy}: {exc}") from None
        verdict = verify_counterexample(game, spec, cex, place, where)
    else:
        try:
            strategy = strategy_from_json(data)
        except InputError as exc:
            raise InputError(f"{args.strategy}: {exc}") from None
        if not strategy.game.same_as(game):
            raise InputError(f"{args.strategy}: game: the embedded game is not {args.game}")
        verdict = verify_strategy(game, strategy, spec, place, where)
    if args.json:
        print(json.dumps(verdict.to_json()))
    else:
        status = "OK" if verdict.ok else f"FAILED ({verdict.kind})"
        print(f"{status}: {verdict.message}; {verdict.states} product states")
        for step in verdict.play[-10:]:
            print("  " + ", ".join(_shown(k, v, place, where) for k, v in step.items()))
    return exit_status.OK if verdict.ok else exit_status.FAILED


def _target_place(game: Any) -> Callable[[int], str]:
    """Target locations of a game file: an index, and its cell and misses with ``target.cells``."""
    from surveillance_synth.model.misses import describe_target

    if game.target_cells is None:
        return str
    return lambda t: f"{t} ({describe_target(game, t)})"


def _shown(key: str, value: Any, place: Callable[[int], str], where: Callable[[int], str]) -> str:
    """One field of a play's step, agent locations named by ``place``, the target's by ``where``."""
    if key == "agent" and isinstance(value, int):
        return f"agent {place(value)}"
    if key == "belief" and isinstance(value, list):
        return "belief [" + ", ".join(where(v) for v in value) + "]"
    return f"{key} {value}"
