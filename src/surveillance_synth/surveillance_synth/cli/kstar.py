"""``surveillance_synth kstar GAME``: the least K of a spec form, proved both ways.

Bisection over K with the refinement loop (:mod:`surveillance_synth.check.kstar`), or,
with ``--jobs J`` or ``--scheduler ADDRESS``, J values of K checked at once as tasks on a
Dask cluster (:mod:`surveillance_synth.check.parallel_kstar`, the same answer); the
strategy at K* and the counterexample at K*-1 are checked by ``verify``'s code. Exit 0
when proved, 1 if a proof failed its check, 3 for a limit (time or states): then the
answer is the bracket settled so far, ``k_lower`` and ``k_upper``, with their proofs
checked and written where asked.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from surveillance_msgs_py import exit_status
from surveillance_synth.cli.files import Files, Read, Written
from surveillance_synth.cli.options import (
    add_cluster_options,
    add_map_options,
    add_memory_option,
    check_positive,
    max_memory,
)
from surveillance_synth.cli.program import say
from surveillance_synth.formats.errors import InputError

if TYPE_CHECKING:
    from surveillance_synth.check.kstar import Check, LeastK

HELP = "the least K for which a spec form such as 'G p{K}' is realizable"
#: From this many cells a world stopped by a limit is pointed to ``regions``.
REGIONS_HINT_CELLS = 100
FILES = Files(
    reads=(Read("game", "GAME"), Read("partition", "--partition"), Read("overlay", "--overlay")),
    writes=(
        Written("strategy_out", "--strategy-out"),
        Written("counterexample_out", "--counterexample-out"),
    ),
)


def add_arguments(verb: argparse.ArgumentParser) -> None:
    """The arguments of ``kstar``."""
    verb.add_argument("game", type=Path, help="surveillance-game/1 or grid-world file")
    verb.add_argument(
        "--spec-form", default="G p{K}", help="the spec with {K} for the bound (default 'G p{K}')"
    )
    verb.add_argument("--strategy-out", type=Path, help="write the strategy at K* here")
    verb.add_argument(
        "--counterexample-out", type=Path, help="write the counterexample at K*-1 here"
    )
    verb.add_argument("--json", action="store_true", help="print one JSON object")
    verb.add_argument("--time-limit", type=float, help="give up after this many seconds")
    verb.add_argument(
        "--max-states",
        type=int,
        help="give up when a game of a check would have more belief states than this",
    )
    verb.add_argument(
        "--partition",
        help="initial partition of every check: a JSON file, or a partition of the world file",
    )
    verb.add_argument(
        "--bracket",
        type=int,
        nargs=2,
        metavar=("LO", "HI"),
        help="start from this bracket (a limited run's k_lower and k_upper); both ends are "
        "checked again",
    )
    add_cluster_options(verb, "values of K checked at once (default 1: bisection here)")
    add_memory_option(verb)
    add_map_options(verb)


def run(args: argparse.Namespace) -> int:
    """Find and prove K*."""
    from surveillance_synth.check.kstar import LeastK, least_k, n_cells, spec_at
    from surveillance_synth.cli.options import loading_budget, map_options
    from surveillance_synth.formats.inputs import load_any, load_partition
    from surveillance_synth.refinement.budget import BudgetSpent

    started = time.perf_counter()  # the solve's clock (imports excluded, as before)

    spec_at(args.spec_form, 1)
    check_positive(args, "time_limit", "max_states", "jobs")
    memory = max_memory(args)
    try:
        game, world = load_any(args.game, map_options(args), loading_budget(args, memory, started))
    except BudgetSpent as exc:  # nothing settled: the bracket is every K
        answer = LeastK(args.spec_form, None, limit=str(exc))
        answer.seconds = time.perf_counter() - started
        if args.json:
            print(json.dumps(answer.to_json()))
        else:
            _print_answer(args.spec_form, 0, answer)
        say("surveillance_synth", str(exc))
        return exit_status.LIMIT
    spec_at(args.spec_form, 1).check_labels(game)
    partition = load_partition(args.partition, game, world) if args.partition else None
    options: dict[str, Any] = {
        "time_limit": args.time_limit,
        "max_states": args.max_states,
        "max_memory": memory,
        "started": started,
        "partition": partition,
        "bracket": None if args.bracket is None else (args.bracket[0], args.bracket[1]),
    }
    jobs = args.jobs or 1
    if args.scheduler or jobs > 1:
        from surveillance_synth.check.cluster import connected
        from surveillance_synth.check.parallel_kstar import least_k_on

        with connected(jobs, args.scheduler) as cluster:
            if not args.scheduler:
                options["max_memory"] = memory // jobs  # the checks share this machine
            answer = least_k_on(cluster, game, args.spec_form, **options)
    else:
        answer = least_k(game, args.spec_form, **options)
    out = answer.to_json()
    _write_proofs(args, answer, out)
    if args.json:
        print(json.dumps(out))
    else:
        _print_answer(args.spec_form, n_cells(game), answer)
    if answer.limit is not None and answer.k_star is None:
        say("surveillance_synth", answer.limit + _regions_hint(args.game, world, n_cells(game)))
        return exit_status.LIMIT
    return exit_status.OK if answer.proved else exit_status.FAILED


def _regions_hint(path: Path, world: object, cells: int) -> str:
    """After a limit on a large world: the way on, one drone a region (``regions``)."""
    if world is None or cells < REGIONS_HINT_CELLS:
        return ""
    return (
        f"; a world of {cells} cells is split among drones by `regions {path} --count 2 "
        "--kstar` (each region a smaller game; docs/teams-and-regions.md)"
    )


def _write_proofs(args: argparse.Namespace, answer: LeastK, out: dict[str, Any]) -> None:
    """The strategy at K* and the counterexample at K*-1, where asked for."""
    from surveillance_synth.cli.options import write_output
    from surveillance_synth.formats.files.reading import refuse_input_as_output

    for path, check, key in (
        (args.strategy_out, answer.at, "strategy"),
        (args.counterexample_out, answer.below, "counterexample"),
    ):
        if path is None or check is None:
            continue
        if key == "strategy":
            assert check.result.strategy is not None
            refuse_input_as_output(path, "--strategy-out")
            try:
                check.result.strategy.write(path)
            except OSError as exc:
                raise InputError(f"{path}: cannot write: {exc.strerror or exc}") from None
        else:
            data = {"spec": check.spec, **check.result.to_json()}
            text = json.dumps(data, separators=(",", ":")) + "\n"
            write_output(path, text, "--counterexample-out", "counterexample")
        out[key]["file"] = str(path)


def _print_answer(form: str, n_target: int, answer: LeastK) -> None:
    if answer.limit is not None and answer.k_star is None:
        upper = "?" if answer.k_upper is None else answer.k_upper
        print(f"{form}: K* in [{answer.k_lower}, {upper}] (stopped by a limit)")
        for check, what in ((answer.at, "realizable"), (answer.below, "unrealizable")):
            if check is not None:
                print(f"  {check.spec}: {what}, {_checked(check)}, {check.seconds:.3f} s")
        return
    if answer.k_star is None:
        below = answer.below
        assert below is not None
        print(
            f"{form}: no K up to {n_target} is realizable "
            f"({below.spec} has a counterexample, {_checked(below)})"
        )
        return
    at = answer.at
    assert at is not None
    print(f"{form}: K* = {answer.k_star}")
    print(
        f"  {at.spec}: realizable, strategy of {len(at.result.strategy or [])} nodes, "
        f"{_checked(at)}, {at.seconds:.3f} s"
    )
    if answer.below is not None:
        b = answer.below
        nodes = len(b.result.counterexample or [])
        print(
            f"  {b.spec}: unrealizable, counterexample of {nodes} nodes, "
            f"{_checked(b)}, {b.seconds:.3f} s"
        )


def _checked(check: Check) -> str:
    return "verified" if check.verdict is not None and check.verdict.ok else "NOT verified"
