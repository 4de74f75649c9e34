"""``surveillance_synth solve GAME``: a strategy, or a proof there is none (CONTRACT §5).

Runs the refinement loop of Sections III-V (:func:`surveillance_synth.refinement.loop.synthesize`)
from the given partition or the coarsest one that respects the labels.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from surveillance_msgs_py import exit_status
from surveillance_synth.cli.files import Files, Read, Written
from surveillance_synth.cli.options import (
    add_map_options,
    add_memory_option,
    check_positive,
    max_memory,
)
from surveillance_synth.formats.errors import InputError, one_line

if TYPE_CHECKING:
    from surveillance_synth.refinement.budget import Budget

HELP = "synthesize a strategy or prove there is none"
FILES = Files(
    reads=(Read("game", "GAME"), Read("partition", "--partition"), Read("overlay", "--overlay")),
    writes=(Written("strategy_out", "--strategy-out"),),
)


def add_arguments(verb: argparse.ArgumentParser) -> None:
    """The arguments of ``solve``."""
    verb.add_argument("game", type=Path, help="surveillance-game/1 or grid-world file")
    verb.add_argument(
        "--spec", help="specification, e.g. 'G p5 & GF goal' (default: the world file's spec)"
    )
    verb.add_argument(
        "--partition",
        help="initial partition: a JSON file listing blocks, or a partition of the world file",
    )
    verb.add_argument("--strategy-out", type=Path, help="write the strategy file here")
    verb.add_argument("--json", action="store_true", help="print one JSON object")
    verb.add_argument("--max-rounds", type=int, help="give up after this many refinements")
    verb.add_argument("--time-limit", type=float, help="give up after this many seconds")
    verb.add_argument(
        "--max-states",
        type=int,
        help="give up when an abstract game would have more belief states than this",
    )
    verb.add_argument(
        "--no-antichains",
        action="store_true",
        help="solve a GF pK spec by refinement too (by default, without --partition, it is "
        "first solved on antichains of beliefs)",
    )
    add_memory_option(verb)
    add_map_options(verb)


def run(args: argparse.Namespace) -> int:
    """Solve; exit 0 for either answer, 3 when a limit ran out."""
    from surveillance_synth.cli.options import loading_budget, map_options
    from surveillance_synth.cli.progress import progress_display
    from surveillance_synth.formats.inputs import load_any, load_partition
    from surveillance_synth.model.spec import parse_spec
    from surveillance_synth.refinement.budget import BudgetSpent
    from surveillance_synth.refinement.loop import RoundLimitError, synthesize

    started = time.perf_counter()  # the solve's clock (imports excluded, as before)

    # what costs nothing to check comes first: the spec, the limits (the files: FILES)
    spec = parse_spec(args.spec) if args.spec is not None else None
    check_positive(args, "max_rounds", "max_states", "time_limit")
    memory = max_memory(args)
    budget = loading_budget(args, memory, started)
    try:
        game, world = load_any(args.game, map_options(args), budget)
    except BudgetSpent as exc:  # the same answer as a limit in the solve
        return _stopped_loading(args, str(exc), budget)
    if spec is None:
        if world is None or not world.spec:
            raise InputError(f"--spec: required, {args.game} has no spec of its own")
        spec = parse_spec(world.spec)
    spec.check_labels(game)
    partition = load_partition(args.partition, game, world) if args.partition else None
    limited: RoundLimitError | None = None
    with progress_display(sys.stderr) as observer:
        try:
            result = synthesize(
                game,
                spec,
                partition,
                max_rounds=args.max_rounds,
                time_limit=args.time_limit,
                max_states=args.max_states,
                max_memory=memory,
                observer=observer,
                started=started,
                antichains=not args.no_antichains,
            )
        except RoundLimitError as exc:
            limited = exc
    if limited is not None:
        if args.json:
            print(json.dumps({"spec": spec.text, **limited.stats}))
        print(f"surveillance_synth: {one_line(str(limited))}", file=sys.stderr)
        return exit_status.LIMIT
    _write_strategy(args, result.strategy)
    if args.json:
        out: dict[str, Any] = {"spec": spec.text, **result.to_json()}
        print(json.dumps(out))
    else:
        verdict = "realizable" if result.realizable else "unrealizable"
        last = result.rounds[-1]
        print(
            f"{spec.text}: {verdict} after {result.iterations} refinement rounds; "
            f"{len(result.partition)} blocks, {last.target_states} abstract states, "
            f"{last.edges} edges, {result.seconds:.3f} s"
        )
        if result.strategy is not None and args.strategy_out:
            print(f"strategy: {len(result.strategy)} nodes -> {one_line(str(args.strategy_out))}")
    return exit_status.OK


def _stopped_loading(args: argparse.Namespace, message: str, budget: Budget) -> int:
    """A limit reached while the game was loaded: the limit's answer, phase ``load``."""
    from surveillance_synth.refinement.budget import peak_memory

    if args.json:
        stats = {
            "spec": args.spec,
            "realizable": None,
            "limit": message,
            "iterations": 0,
            "partition_size": 0,
            "seconds": round(budget.status.elapsed, 6),
            "path": "load",
            "phase": budget.status.phase,
            "peak_memory_mb": round(peak_memory() / 2**20, 1),
        }
        print(json.dumps(stats))
    print(f"surveillance_synth: {one_line(message)}", file=sys.stderr)
    return exit_status.LIMIT


def _write_strategy(args: argparse.Namespace, strategy: Any) -> None:
    if not args.strategy_out:
        return
    if strategy is None:
        print(
            "surveillance_synth: unrealizable: no strategy written to "
            f"{one_line(str(args.strategy_out))}",
            file=sys.stderr,
        )
        return
    from surveillance_synth.formats.files.reading import refuse_input_as_output

    refuse_input_as_output(args.strategy_out, "--strategy-out")
    try:
        strategy.write(args.strategy_out)
    except OSError as exc:
        raise InputError(
            f"{args.strategy_out}: cannot write strategy: {exc.strerror or exc}"
        ) from None
