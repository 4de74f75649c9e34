"""``surveillance_synth regions WORLD``: regions of a map, each region's K*, the team's bound.

- ``--count N`` or ``--max-cells C`` proposes connected regions with short boundaries
  (METIS, :func:`~surveillance_synth.model.region.propose_regions`); without them the
  world's own ``regions`` are used. ``-o FILE`` writes the world with its regions.
- ``--kstar`` solves every region's game (:mod:`surveillance_synth.check.composition`)
  as tasks on a Dask cluster (a local one of ``--jobs`` processes, or the one of
  ``--scheduler ADDRESS``), each proved by ``verify``'s code, and prints the team's
  composed bound. ``--proof-dir`` keeps each region's game, strategy and counterexample
  (:data:`PROOF_NAMES`; the rule for what may be replaced there is :mod:`.files`').

Exit 0 when every region has a proved answer, 3 when a limit left a region without an
upper bound, 1 when a proof failed its check.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

from surveillance_msgs_py import exit_status
from surveillance_synth.cli.files import Files, Kind, Read, Written
from surveillance_synth.cli.options import (
    add_cluster_options,
    add_map_options,
    add_memory_option,
    check_positive,
    max_memory,
)
from surveillance_synth.formats.errors import GameError, InputError
from surveillance_synth.model.team import Team

HELP = "split a world into regions, and each region's least K with the team's bound"
#: what ``--proof-dir`` holds of each region (:mod:`surveillance_synth.check.composition`)
PROOF_NAMES = ("region-*.game.json", "region-*.strategy.json", "region-*.counterexample.json")
FILES = Files(
    reads=(Read("world", "WORLD"), Read("overlay", "--overlay")),
    writes=(
        Written("output", "--output"),
        Written("proof_dir", "--proof-dir", Kind.FOLDER, PROOF_NAMES, must_exist=True),
    ),
)


def add_arguments(verb: argparse.ArgumentParser) -> None:
    """The arguments of ``regions``."""
    verb.add_argument(
        "world", type=Path, help="surveillance-world/1 file (or a map with --overlay)"
    )
    how = verb.add_mutually_exclusive_group()
    how.add_argument("--count", type=int, help="propose this many regions")
    how.add_argument("--max-cells", type=int, help="propose regions of at most about C cells")
    verb.add_argument("--seed", type=int, default=0, help="the partitioner's seed (default 0)")
    verb.add_argument("-o", "--output", type=Path, help="write the world with its regions here")
    verb.add_argument("--kstar", action="store_true", help="each region's least K, proved")
    verb.add_argument("--spec-form", default="G p{K}", help="the region spec (default 'G p{K}')")
    verb.add_argument(
        "--margin", type=int, default=0, help="cells a drone may fly beyond its region"
    )
    verb.add_argument("--time-limit", type=float, help="seconds for each region")
    verb.add_argument("--max-states", type=int, help="belief states of any one region's game")
    verb.add_argument(
        "--proof-dir",
        type=Path,
        help="write each region's game and proofs here (an existing folder; a file under "
        "their names that this command did not write there is refused)",
    )
    verb.add_argument("--json", action="store_true", help="print one JSON object")
    add_cluster_options(verb, "regions solved at once (default: the CPUs)")
    add_memory_option(verb)
    add_map_options(verb)


def _regions(args: argparse.Namespace, world: Any) -> dict[str, frozenset[int]]:
    """The regions asked for: proposed, or the world's own."""
    from surveillance_synth.model.region import propose_regions

    free = len(world.grid.free)
    if args.max_cells is not None:
        if args.max_cells < 1:
            raise InputError(f"--max-cells: expected a positive integer, got {args.max_cells}")
        args.count = max(1, math.ceil(free / args.max_cells))
    if args.count is not None:
        regions: dict[str, frozenset[int]] = propose_regions(world.grid, args.count, args.seed)
        return regions
    if not world.regions:
        raise InputError(
            f"{args.world}: the world names no regions; give --count N or --max-cells C"
        )
    return dict(world.regions)


def run(args: argparse.Namespace) -> int:
    """Propose or read the regions, write them, and solve each region when asked."""
    from surveillance_synth.check.composition import (
        RegionTask,
        composed,
        default_jobs,
        region_games,
        solve_regions,
    )
    from surveillance_synth.cli.options import map_options, write_output
    from surveillance_synth.formats.inputs import load_world_or_map
    from surveillance_synth.formats.world_file import dump_world

    check_positive(args, "time_limit", "max_states", "jobs")
    if args.margin < 0:
        raise InputError(f"--margin: expected cells >= 0, got {args.margin}")
    memory = max_memory(args)
    world = load_world_or_map(args.world, map_options(args))
    regions = _regions(args, world)
    world = dataclasses.replace(world, regions=regions, team=_team_in(world.team, regions))
    try:
        games = region_games(world, regions, args.margin)
    except GameError as exc:
        raise InputError(f"{args.world}: {exc}") from None
    if args.output is not None:
        write_output(args.output, dump_world(world), "--output", "world")
    out: dict[str, Any] = {"world": world.grid.name, "regions": []}
    for rg in games:
        out["regions"].append(
            {
                "region": rg.name,
                "cells": len(rg.cells),
                "area": len(rg.area),
                "boundary": _boundary(world.grid, regions[rg.name]),
                "drone_start": rg.area[rg.game.agent_initial],
            }
        )
    status = exit_status.OK
    if args.kstar:
        jobs = args.jobs or default_jobs()
        # the regions solved at once on this machine share its bound; on a cluster,
        # every region's task has the whole bound on its worker
        share = memory if args.scheduler else memory // max(1, min(jobs, len(games)))
        tasks = [
            RegionTask(rg, args.spec_form, args.time_limit, args.max_states, share, args.proof_dir)
            for rg in games
        ]
        t0 = time.perf_counter()
        answers = solve_regions(tasks, jobs, scheduler=args.scheduler)
        out["regions"] = [{**row, **a} for row, a in zip(out["regions"], answers, strict=True)]
        out.update(composed(args.spec_form, answers))
        out["seconds"] = round(time.perf_counter() - t0, 3)
        if any(a["k_upper"] is None for a in answers):
            status = exit_status.LIMIT
        elif not all(a["proved"] for a in answers):
            status = exit_status.FAILED
    if args.json:
        print(json.dumps(out))
    else:
        _print(args, out)
    return status


def _team_in(team: Team | None, regions: dict[str, frozenset[int]]) -> Team | None:
    """A team world's drones, each keeping its region only if the new regions have it."""
    if team is None:
        return None
    drones = tuple(
        d if d.region in regions else dataclasses.replace(d, region=None) for d in team.drones
    )
    return dataclasses.replace(team, drones=drones)


def _boundary(grid: Any, cells: frozenset[int]) -> int:
    """Free cell pairs (4-neighbours) with one cell in the region and one outside."""
    return sum(1 for c in cells for n in grid.neighbours(c) if n not in cells)


def _print(args: argparse.Namespace, out: dict[str, Any]) -> None:
    """The regions, each one's K (or bracket), and the team's bound, as text."""
    print(f"{out['world']}: {len(out['regions'])} regions")
    for r in out["regions"]:
        line = f"  {r['region']}: {r['cells']} cells, boundary {r['boundary']}"
        if "k_upper" in r:
            if r["k_star"] is not None:
                k = f"K* = {r['k_star']}"
            else:
                k = f"K* in [{r['k_lower']}, {'?' if r['k_upper'] is None else r['k_upper']}]"
            proved = "proved" if r["proved"] else "NOT proved"
            line += f"; {args.spec_form}: {k} ({proved}, {r['seconds']:.2f} s)"
        print(line)
    if "team_bound" not in out:
        return
    if out["team_bound"] is None:
        print(f"team: no bound ({args.spec_form!r} has no 'G p{{K}}', or a region has no proof)")
        return
    n = len(out["regions"])
    exact = "" if out["bound_exact"] else ", from the brackets' upper ends"
    print(
        f"team: one drone a region keeps at most {out['team_bound']} unseen cells in the "
        f"team's belief (the regions' K summed, minus {n - 1}{exact}: the target is in one "
        "region, and every other region's belief holds 'out')"
    )
