"""The command line of CONTRACT §5: ``python -m surveillance_synth VERB ...``.

- ``solve GAME --spec SPEC [--partition FILE] [--strategy-out FILE] [--json]``
- ``verify GAME STRATEGY|COUNTEREXAMPLE --spec SPEC [--json]``
- ``kstar GAME [--spec-form 'G p{K}'] [--partition P] [--json]``: the least K, proved
  both ways
- ``export WORLD``
- ``import-map MAP --overlay OVERLAY [--cell 1.0] -o WORLD``: a Nav2 / map_server map
  made a ``surveillance-world/1`` file (:mod:`surveillance_synth.formats.nav2_map`)

GAME is a ``surveillance-game/1`` file or a ``surveillance-world/1`` grid-world file;
for a world, ``--partition`` may also name one of the world's partitions. With
``--overlay``, GAME (or WORLD) is a map_server map YAML, imported on the fly.

User mistakes (bad files, bad specs) end with one line on standard error naming the
problem and exit status 2; they never show a traceback. ``verify`` exits 1 when the
strategy is not winning.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from surveillance_msgs_py import exit_status
from surveillance_synth import __version__
from surveillance_synth.check.kstar import Check, least_k, spec_at
from surveillance_synth.check.verify import verify_counterexample, verify_strategy
from surveillance_synth.cli.progress import progress_display
from surveillance_synth.formats import bounded as files
from surveillance_synth.formats.bounded import load_json
from surveillance_synth.formats.errors import InputError, StrategyError, one_line, shown
from surveillance_synth.formats.loaders import (
    MapOptions,
    load_any,
    load_partition,
    load_world_or_map,
)
from surveillance_synth.formats.nav2_map import import_map
from surveillance_synth.formats.world_file import dump_world
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.refinement.loop import RoundLimitError, synthesize
from surveillance_synth.solve.strategy import FORMAT as STRATEGY_FORMAT
from surveillance_synth.solve.strategy import strategy_from_json

log = logging.getLogger(__name__)

EXIT_OK = exit_status.OK
EXIT_FAILED = exit_status.FAILED
EXIT_BAD_INPUT = exit_status.BAD_INPUT
EXIT_LIMIT = exit_status.LIMIT
EXIT_INTERRUPTED = exit_status.INTERRUPTED


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit status 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _map_options(verb: argparse.ArgumentParser, *, required: bool = False) -> None:
    """The options that make a map_server map a world (:class:`MapOptions`)."""
    group = verb.add_argument_group("a map_server map (Nav2) as the world")
    group.add_argument(
        "--overlay",
        type=Path,
        required=required,
        help="surveillance-overlay/1 file: starts, labels and partitions in map metres; "
        "the file given is then a map_server map YAML",
    )
    group.add_argument("--cell", type=float, default=1.0, help="cell size in metres (default 1.0)")
    group.add_argument(
        "--block-fraction",
        type=float,
        default=0.0,
        help="a cell is blocked when more than this fraction of its pixels is occupied or "
        "unknown (default 0: any)",
    )
    group.add_argument(
        "--unknown",
        choices=("blocked", "free"),
        default="blocked",
        help="unknown map space (default: blocked, as an obstacle)",
    )


def _options(args: argparse.Namespace) -> MapOptions:
    cell, fraction = args.cell, args.block_fraction
    if not (cell > 0 and math.isfinite(cell)):
        raise InputError(f"--cell: expected a positive number of metres, got {cell}")
    if not 0.0 <= fraction < 1.0:
        raise InputError(f"--block-fraction: expected a fraction in [0, 1), got {fraction}")
    return MapOptions(args.overlay, cell, fraction, args.unknown == "free")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``surveillance_synth`` and its verbs."""
    parser = _Parser(
        prog="surveillance_synth",
        description=(
            "Synthesize surveillance strategies by belief abstraction and "
            "counterexample-guided refinement (Bharadwaj, Dimitrova, Topcu)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="log more (-vv: debug)")
    parser.add_argument(
        "--max-locations",
        type=int,
        help=f"refuse games and maps with more locations (default {files.MAX_LOCATIONS})",
    )
    parser.add_argument(
        "--max-file-mb",
        type=float,
        help=f"refuse larger input files (default {files.MAX_FILE_BYTES >> 20} MB)",
    )
    verbs = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)

    solve = verbs.add_parser("solve", help="synthesize a strategy or prove there is none")
    solve.add_argument("game", type=Path, help="surveillance-game/1 or grid-world file")
    solve.add_argument(
        "--spec", help="specification, e.g. 'G p5 & GF goal' (default: the world file's spec)"
    )
    solve.add_argument(
        "--partition",
        help="initial partition: a JSON file listing blocks, or a partition of the world file",
    )
    solve.add_argument("--strategy-out", type=Path, help="write the strategy file here")
    solve.add_argument("--json", action="store_true", help="print one JSON object")
    solve.add_argument("--max-rounds", type=int, help="give up after this many refinements")
    solve.add_argument("--time-limit", type=float, help="give up after this many seconds")
    solve.add_argument(
        "--max-states",
        type=int,
        help="give up when an abstract game would have more belief states than this",
    )
    _map_options(solve)

    verify = verbs.add_parser(
        "verify", help="check a strategy, or a counterexample, against the exact belief game"
    )
    verify.add_argument("game", type=Path, help="surveillance-game/1 or grid-world file")
    verify.add_argument(
        "strategy",
        type=Path,
        help="surveillance-strategy/1 file, or a counterexample (the output of solve --json)",
    )
    verify.add_argument("--spec", required=True, help="specification to check")
    verify.add_argument("--json", action="store_true", help="print one JSON object")
    _map_options(verify)

    kstar = verbs.add_parser(
        "kstar", help="the least K for which a spec form such as 'G p{K}' is realizable"
    )
    kstar.add_argument("game", type=Path, help="surveillance-game/1 or grid-world file")
    kstar.add_argument(
        "--spec-form", default="G p{K}", help="the spec with {K} for the bound (default 'G p{K}')"
    )
    kstar.add_argument("--strategy-out", type=Path, help="write the strategy at K* here")
    kstar.add_argument(
        "--counterexample-out", type=Path, help="write the counterexample at K*-1 here"
    )
    kstar.add_argument("--json", action="store_true", help="print one JSON object")
    kstar.add_argument("--time-limit", type=float, help="give up after this many seconds")
    kstar.add_argument(
        "--partition",
        help="initial partition of every check: a JSON file, or a partition of the world file",
    )
    _map_options(kstar)

    export = verbs.add_parser("export", help="print the surveillance-game/1 form of a world")
    export.add_argument("world", type=Path, help="surveillance-world/1 grid-world file")
    _map_options(export)

    imp = verbs.add_parser(
        "import-map", help="make a Nav2 / map_server map and an overlay a grid-world file"
    )
    imp.add_argument("map", type=Path, help="map_server map YAML (its image: PGM, PNG or BMP)")
    imp.add_argument("-o", "--output", type=Path, required=True, help="world file to write")
    imp.add_argument("--json", action="store_true", help="print one JSON object")
    _map_options(imp, required=True)
    return parser


def _check_output(path: Path, option: str) -> None:
    """Refuse an output path that cannot be a file written in place (before any work)."""
    if not path.name or path.is_dir():
        raise InputError(f"{option}: {shown(str(path))} is a folder, expected a file name")
    target = path.resolve() if path.is_symlink() else path
    if path.is_symlink() and not target.exists():
        raise InputError(f"{option}: {shown(str(path))} is a symbolic link to nothing")
    if target.exists() and not target.is_file():
        raise InputError(f"{option}: {shown(str(path))} is not a regular file")
    folder = target.parent
    if not folder.is_dir():
        raise InputError(f"{option}: the folder {shown(str(folder))} does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(f"{option}: the folder {shown(str(folder))} is not writable")


def _solve(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    # what costs nothing to check comes first: the spec, the limits, the output folder
    spec = parse_spec(args.spec) if args.spec is not None else None
    for name in ("max_rounds", "max_states", "time_limit"):
        value = getattr(args, name)
        if value is not None and not (value > 0 and math.isfinite(value)):
            raise InputError(f"--{name.replace('_', '-')}: expected a positive number, got {value}")
    if args.strategy_out is not None:
        _check_output(args.strategy_out, "--strategy-out")
    game, world = load_any(args.game, _options(args))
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
                observer=observer,
                started=started,
            )
        except RoundLimitError as exc:
            limited = exc
    if limited is not None:
        if args.json:
            print(json.dumps({"spec": spec.text, **limited.stats}))
        print(f"surveillance_synth: {limited}", file=sys.stderr)
        return EXIT_LIMIT
    if args.strategy_out and result.strategy is not None:
        try:
            result.strategy.write(args.strategy_out)
        except OSError as exc:
            raise InputError(
                f"{args.strategy_out}: cannot write strategy: {exc.strerror or exc}"
            ) from None
    elif args.strategy_out:
        print(
            f"surveillance_synth: unrealizable: no strategy written to {args.strategy_out}",
            file=sys.stderr,
        )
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
            print(f"strategy: {len(result.strategy)} nodes -> {args.strategy_out}")
    return EXIT_OK


def _kstar(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    spec_at(args.spec_form, 1)
    if args.time_limit is not None and not (args.time_limit > 0 and math.isfinite(args.time_limit)):
        raise InputError(f"--time-limit: expected a positive number, got {args.time_limit}")
    for option, path in (
        ("--strategy-out", args.strategy_out),
        ("--counterexample-out", args.counterexample_out),
    ):
        if path is not None:
            _check_output(path, option)
    game, world = load_any(args.game, _options(args))
    spec_at(args.spec_form, 1).check_labels(game)
    partition = load_partition(args.partition, game, world) if args.partition else None
    try:
        answer = least_k(
            game,
            args.spec_form,
            time_limit=args.time_limit,
            started=started,
            partition=partition,
        )
    except RoundLimitError as exc:
        if args.json:
            print(json.dumps({"form": args.spec_form, "k_star": None, **exc.stats}))
        _say(str(exc))
        return EXIT_LIMIT
    out = answer.to_json()
    for path, check, key in (
        (args.strategy_out, answer.at, "strategy"),
        (args.counterexample_out, answer.below, "counterexample"),
    ):
        if path is None or check is None:
            continue
        try:
            if key == "strategy":
                assert check.result.strategy is not None
                check.result.strategy.write(path)
            else:
                data = {"spec": check.spec, **check.result.to_json()}
                files.write_atomic(path, json.dumps(data, separators=(",", ":")) + "\n")
        except OSError as exc:
            raise InputError(f"{path}: cannot write: {exc.strerror or exc}") from None
        out[key]["file"] = str(path)
    if args.json:
        print(json.dumps(out))
    elif answer.k_star is None:
        below = answer.below
        assert below is not None
        print(
            f"{args.spec_form}: no K up to {game.n_target} is realizable "
            f"({below.spec} has a counterexample, {_checked(below)})"
        )
    else:
        at = answer.at
        assert at is not None
        print(f"{args.spec_form}: K* = {answer.k_star}")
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
    return EXIT_OK if answer.proved else EXIT_FAILED


def _checked(check: Check) -> str:
    return "verified" if check.verdict is not None and check.verdict.ok else "NOT verified"


def _import_map(args: argparse.Namespace) -> int:
    options = _options(args)
    _check_output(args.output, "--output")
    assert options.overlay is not None
    world, counts = import_map(
        args.map,
        options.overlay,
        options.cell,
        block_fraction=options.block_fraction,
        unknown_free=options.unknown_free,
    )
    text = dump_world(world)
    try:
        files.write_atomic(args.output, text)
    except OSError as exc:
        raise InputError(f"{args.output}: cannot write world: {exc.strerror or exc}") from None
    grid = world.grid
    free = grid.rows * grid.cols - len(grid.obstacles)
    summary = {
        "world": str(args.output),
        "rows": grid.rows,
        "cols": grid.cols,
        "cell_size": world.cell_size,
        "origin": list(world.origin),
        "free_cells": free,
        "blocked_cells": counts["blocked"],
        "unreachable_cells": counts["unreachable"],
        "map_pixels": counts["pixels"],
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"{args.output}: {grid.rows}x{grid.cols} cells of {world.cell_size:g} m from "
            f"{counts['pixels']} pixels, origin ({world.origin[0]:g}, {world.origin[1]:g}); "
            f"{free} free, {counts['blocked']} blocked, {counts['unreachable']} free but "
            "unreachable from the agent's start (made obstacles)"
        )
    return EXIT_OK


def _export(args: argparse.Namespace) -> int:
    world = load_world_or_map(args.world, _options(args))
    sys.stdout.write(json.dumps(world.to_game().to_json(), separators=(",", ":")))
    sys.stdout.flush()
    return EXIT_OK


def _verify(args: argparse.Namespace) -> int:
    game, _ = load_any(args.game, _options(args))
    spec = parse_spec(args.spec)
    spec.check_labels(game)
    data = load_json(args.strategy, "strategy or counterexample file", StrategyError)
    if (
        isinstance(data, dict)
        and data.get("format") != STRATEGY_FORMAT
        and ("counterexample" in data or ("nodes" in data and "next" not in data))
    ):
        try:
            cex = ConcreteCounterexample.from_json(data, game)
        except InputError as exc:
            raise InputError(f"{args.strategy}: {exc}") from None
        verdict = verify_counterexample(game, spec, cex)
    else:
        try:
            strategy = strategy_from_json(data)
        except InputError as exc:
            raise InputError(f"{args.strategy}: {exc}") from None

        if not strategy.game.same_as(game):
            raise InputError(f"{args.strategy}: game: the embedded game is not {args.game}")
        verdict = verify_strategy(game, strategy, spec)
    if args.json:
        print(json.dumps(verdict.to_json()))
    else:
        status = "OK" if verdict.ok else f"FAILED ({verdict.kind})"
        print(f"{status}: {verdict.message}; {verdict.states} product states")
        for step in verdict.play[-10:]:
            print(f"  {step}")
    return EXIT_OK if verdict.ok else EXIT_FAILED


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    for stream in (sys.stdout, sys.stderr):  # a path or label no encoding can print
        with contextlib.suppress(AttributeError, ValueError):
            stream.reconfigure(errors="backslashreplace")  # type: ignore[union-attr]
    if sys.stdout is None:  # started with standard output closed
        _say("error: standard output is closed")
        return EXIT_BAD_INPUT
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    if args.verb is None:
        _say(
            "error: a verb is expected: solve, verify, kstar, export or import-map "
            "(--help says more)"
        )
        return EXIT_BAD_INPUT
    for option, name, value in (
        ("--max-locations", "SURVEILLANCE_MAX_LOCATIONS", args.max_locations),
        ("--max-file-mb", "SURVEILLANCE_MAX_FILE_MB", args.max_file_mb),
    ):
        if value is not None:
            if not (value > 0 and math.isfinite(value) and value <= files.MAX_SETTING):
                _say(f"error: {option}: expected a positive number up to {files.MAX_SETTING}")
                return EXIT_BAD_INPUT
            os.environ[name] = str(value)
    try:
        verb = {
            "solve": _solve,
            "export": _export,
            "verify": _verify,
            "kstar": _kstar,
            "import-map": _import_map,
        }[args.verb]
        status = verb(args)
        sys.stdout.flush()  # a full disk or a closed pipe shows here, not at exit
        return status
    except InputError as exc:
        _say(f"error: {exc}")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _say("interrupted")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader of standard output went away (``| head``): stop as a pipe would
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return exit_status.signalled(signal.SIGPIPE)
    except OSError as exc:
        where = exc.filename if exc.filename is not None else "standard output"
        _say(f"error: {where}: {exc.strerror or exc}")
        return EXIT_BAD_INPUT


def _say(text: str) -> None:
    """One line on standard error, whatever the text holds (control characters escaped)."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        print(f"surveillance_synth: {one_line(text)}", file=sys.stderr, flush=True)
