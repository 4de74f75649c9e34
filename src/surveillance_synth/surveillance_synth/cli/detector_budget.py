"""``surveillance_synth detector-budget``: how many misses to plan for, and what K* they cost.

A detector that misses each look independently with probability ``q`` misses ``m + 1``
times in a row, somewhere in ``N`` steps, with probability at most ``N * q**(m + 1)``
(a union bound over the steps where such a run could end). The least ``m`` with that
bound within the risk ``e`` is the number of consecutive misses a strategy must
tolerate: a world's ``sensor: {misses: m}`` (:mod:`surveillance_synth.model.misses`).
Given a world, the least K of the spec form (:mod:`surveillance_synth.check.kstar`,
Section II-C's ``p_K`` counting cells) is found for that ``m`` and for ``m = 0``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from fractions import Fraction
from pathlib import Path
from typing import Any

from surveillance_msgs_py import exit_status
from surveillance_synth.cli.files import Files, Read
from surveillance_synth.cli.options import add_map_options, check_positive
from surveillance_synth.formats.errors import InputError

HELP = "the consecutive misses a detector must be planned for, and the K* they cost"
FILES = Files(reads=(Read("world", "WORLD"), Read("overlay", "--overlay")))


def add_arguments(verb: argparse.ArgumentParser) -> None:
    """The arguments of ``detector-budget``."""
    verb.add_argument(
        "--miss-rate", type=float, required=True, help="probability q that one look misses"
    )
    verb.add_argument("--steps", type=int, required=True, help="steps N of the mission")
    verb.add_argument(
        "--risk", type=float, required=True, help="accepted probability e of a longer run"
    )
    verb.add_argument("world", type=Path, nargs="?", help="a grid world: its K* for that m")
    verb.add_argument(
        "--spec-form",
        "--spec-kind",
        default="G p{K}",
        help="with a world: the spec with {K} for the bound (default 'G p{K}')",
    )
    verb.add_argument("--time-limit", type=float, help="with a world: seconds for each K*")
    verb.add_argument("--json", action="store_true", help="print one JSON object")
    add_map_options(verb)


def least_misses(q: float, steps: int, risk: float) -> int:
    """The least ``m >= 0`` with ``steps * q**(m + 1) <= risk`` (module docstring)."""
    if not 0.0 < q < 1.0:
        raise InputError(f"--miss-rate: expected a probability strictly between 0 and 1, got {q}")
    if steps < 1:
        raise InputError(f"--steps: expected an integer >= 1, got {steps}")
    if not 0.0 < risk < 1.0:
        raise InputError(f"--risk: expected a probability strictly between 0 and 1, got {risk}")
    # exact in the decimals given (0.1 is 1/10, not the nearest double): 1000 * 0.1**3 is 1
    rate, most = Fraction(repr(q)), Fraction(repr(risk))
    guess = max(0, math.ceil(math.log(risk / steps) / math.log(q)) - 1)
    m = max(0, guess - 2)  # the logarithms may be off by one either way: count from below
    while steps * rate ** (m + 1) > most:
        m += 1
    return m


def run(args: argparse.Namespace) -> int:
    """Print the least m, and with a world the K* at m and at 0."""
    m = least_misses(args.miss_rate, args.steps, args.risk)
    bound = args.steps * args.miss_rate ** (m + 1)
    out: dict[str, Any] = {
        "miss_rate": args.miss_rate,
        "steps": args.steps,
        "risk": args.risk,
        "misses": m,
        "bound": bound,
    }
    if args.world is not None:
        out["spec_form"] = args.spec_form
        out["k_star"] = _k_stars(args, m)
    if args.json:
        print(json.dumps(out))
        return exit_status.OK
    print(
        f"misses m = {m}: {args.steps} * {args.miss_rate:g}^{m + 1} = {bound:.3g} "
        f"<= risk {args.risk:g}"
    )
    for entry in out.get("k_star", []):
        k = entry["k_star"]
        shown = k if k is not None else f"in [{entry['k_lower']}, {entry['k_upper'] or '?'}]"
        print(
            f"  {args.spec_form} with m = {entry['misses']}: K* = {shown}, {entry['seconds']:.2f} s"
        )
    return exit_status.OK


def _k_stars(args: argparse.Namespace, m: int) -> list[dict[str, Any]]:
    """K* of the world's spec form with a detector missing up to 0 and up to ``m`` times."""
    from surveillance_synth.check.kstar import least_k, spec_at
    from surveillance_synth.cli.options import map_options
    from surveillance_synth.formats.inputs import load_world_or_map
    from surveillance_synth.model.misses import MAX_MISSES

    check_positive(args, "time_limit")
    spec_at(args.spec_form, 1)
    if m > MAX_MISSES:
        raise InputError(
            f"--risk: {m} consecutive misses are needed, a world gives at most {MAX_MISSES}"
        )
    world = load_world_or_map(args.world, map_options(args))
    answers = []
    for misses in sorted({0, m}):
        grid = dataclasses.replace(world.grid, sensor_misses=misses)
        game = dataclasses.replace(world, grid=grid).to_game()
        spec_at(args.spec_form, 1).check_labels(game)
        started = time.perf_counter()
        answer = least_k(game, args.spec_form, time_limit=args.time_limit, started=started)
        answers.append(
            {
                "misses": misses,
                "k_star": answer.k_star,
                "k_lower": answer.k_lower,
                "k_upper": answer.k_upper,
                "proved": answer.proved,
                "limit": answer.limit,
                "seconds": time.perf_counter() - started,
            }
        )
    return answers
