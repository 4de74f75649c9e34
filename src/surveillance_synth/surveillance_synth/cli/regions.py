"""``surveillance_synth regions WORLD``: regions of a map, each region's K*, the team's bound.

- ``--count N`` or ``--max-cells C`` proposes connected regions with short boundaries
  (METIS, :func:`~surveillance_synth.model.region.propose_regions`); without them the
  world's own ``regions`` are used. ``-o FILE`` writes the world with its regions.
- ``--kstar`` solves every region's game (:mod:`surveillance_synth.check.composition`)
  as tasks on a Dask cluster (a local one of ``--jobs`` processes, or the one of
  ``--scheduler ADDRESS``), each proved by ``verify``'s code, and prints the team's
  composed bound. ``--proof-dir`` keeps each region's game, strategy and counterexample
  (:data:`PROOF_NAMES`; the rule for what may be replaced there is :mod:`.files`').
- ``--count N --kstar`` searches among cuts for the best proved bound of N drones
  (:mod:`surveillance_synth.check.cut_search`): ``--candidates`` cuts a number of drones,
  ``--search-time`` for the whole search; the output names the chosen cut and every
  candidate tried, ``-o`` writes the chosen cut and the proof folder its ``search.json``.

Exit 0 when every region has a proved answer, 3 when a limit left a region without an
upper bound, 1 when a proof failed its check.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import tempfile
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
from surveillance_synth.formats.files.writing import write_atomic
from surveillance_synth.model.team import Team

HELP = "split a world into regions, and each region's least K with the team's bound"
#: what ``--proof-dir`` holds of each region (:mod:`surveillance_synth.check.composition`)
PROOF_NAMES = (
    "region-*.game.json",
    "region-*.strategy.json",
    "region-*.counterexample.json",
    "search.json",
)
FILES = Files(
    reads=(Read("world", "WORLD"), Read("overlay", "--overlay")),
    writes=(
        Written("output", "--output"),
        Written("proof_dir", "--proof-dir", Kind.FOLDER, PROOF_NAMES),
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
        help="write each region's game and proofs here (made if missing; a file under "
        "their names that this command did not write there is refused)",
    )
    verb.add_argument(
        "--candidates",
        type=int,
        default=6,
        help="with --count N --kstar: cuts solved for each number of drones 2..N (default 6; "
        "0: METIS's one cut of N regions, no search)",
    )
    verb.add_argument(
        "--search-time",
        type=float,
        help="with --count N --kstar: seconds for the whole search (no new cut after them)",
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
    from surveillance_synth.cli.options import map_options
    from surveillance_synth.formats.inputs import load_world_or_map

    check_positive(args, "time_limit", "max_states", "jobs", "search_time")
    if args.margin < 0:
        raise InputError(f"--margin: expected cells >= 0, got {args.margin}")
    if not 0 <= args.candidates <= 1000:
        raise InputError(f"--candidates: expected 0 to 1000 cuts, got {args.candidates}")
    memory = max_memory(args)
    world = load_world_or_map(args.world, map_options(args))
    if args.proof_dir is not None:  # made (with its parents) once the input is read
        try:
            args.proof_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"--proof-dir: cannot make {args.proof_dir}: {exc.strerror}") from None
    if args.kstar and args.count is not None and args.candidates > 0:
        return _searched(args, world, memory)
    regions = _regions(args, world)
    world = dataclasses.replace(world, regions=regions, team=_team_in(world.team, regions))
    games = _games(args, world, regions)
    _write_world(args, world)
    out = _rows(world, regions, games)
    status = exit_status.OK
    if args.kstar:
        status = _solve_all(args, games, memory, out)
    _show(args, out)
    return status


def _searched(args: argparse.Namespace, world: Any, memory: int) -> int:
    """``--count N --kstar``: the best proved bound among cuts (:mod:`..check.cut_search`)."""
    from surveillance_synth.check.cluster import connected
    from surveillance_synth.check.composition import composed, default_jobs
    from surveillance_synth.check.cut_search import Settings, publish, search_cuts
    from surveillance_synth.model.region import LETTERS

    most = min(len(world.grid.free), len(LETTERS))
    if not 1 <= args.count <= most:
        raise InputError(f"--count: expected 1 to {most} regions, got {args.count}")
    # each region's drone follows from its cells alone, so a cell set is solved once
    world = dataclasses.replace(world, team=_team_in(world.team, {}))
    settings = Settings(
        args.spec_form,
        args.margin,
        args.time_limit,
        args.max_states,
        memory,
        args.jobs or default_jobs(),
        args.candidates,
        search_time=args.search_time,
        remote=bool(args.scheduler),
    )
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="regions-search-") as tmp:
        staging = None if args.proof_dir is None else Path(tmp)
        try:
            with connected(settings.jobs, args.scheduler) as cluster:
                search = search_cuts(
                    world, args.count, args.seed, settings, staging, cluster=cluster
                )
        except GameError as exc:
            raise InputError(f"{args.world}: {exc}") from None
        assert search.best is not None  # the first candidate is always solved
        regions = {LETTERS[i]: r for i, r in enumerate(search.best.cut.regions)}
        if args.proof_dir is not None:
            answers = publish(search, args.proof_dir, regions)
        else:
            answers = [{**search.solved[r], "region": k} for k, r in regions.items()]
    world = dataclasses.replace(world, regions=regions)
    _write_world(args, world)
    out = _rows(world, regions, _games(args, world, regions, search.sight))
    out["regions"] = [{**row, **a} for row, a in zip(out["regions"], answers, strict=True)]
    out.update(composed(args.spec_form, answers))
    out["seconds"] = round(time.perf_counter() - t0, 3)
    out["search"] = _search_json(args.count, search)
    if args.proof_dir is not None:
        write_atomic(args.proof_dir / "search.json", json.dumps(out["search"], indent=1) + "\n")
    _show(args, out)
    return _status(answers)


def _search_json(count: int, search: Any) -> dict[str, Any]:
    """What the search tried and chose, as a JSON object."""
    best = search.best
    return {
        "drones": count,
        "chosen": best.cut.how,
        "chosen_with_drones": best.drones,
        "spare_drones": count - len(best.cut.regions),
        "bound_by_drones": {str(n): b for n, b in search.by_drones.items()},
        "regions_solved": len(search.solved),
        "candidates": [t.to_json() for t in search.tried],
    }


def _games(
    args: argparse.Namespace,
    world: Any,
    regions: dict[str, frozenset[int]],
    sight: tuple[int, ...] | None = None,
) -> list[Any]:
    """Every region's game (a region the drone cannot start in: one line)."""
    from surveillance_synth.check.composition import region_games

    try:
        return region_games(world, regions, args.margin, sight)
    except GameError as exc:
        raise InputError(f"{args.world}: {exc}") from None


def _write_world(args: argparse.Namespace, world: Any) -> None:
    """``-o``: the world with its regions."""
    from surveillance_synth.cli.options import write_output
    from surveillance_synth.formats.world_file import dump_world

    if args.output is not None:
        write_output(args.output, dump_world(world), "--output", "world")


def _rows(world: Any, regions: dict[str, frozenset[int]], games: list[Any]) -> dict[str, Any]:
    """The output's regions: cells, area, boundary and the drone's start."""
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
    return out


def _solve_all(args: argparse.Namespace, games: list[Any], memory: int, out: dict[str, Any]) -> int:
    """Solve every region of one cut into ``out``; the exit status."""
    from surveillance_synth.check.composition import (
        RegionTask,
        composed,
        default_jobs,
        solve_regions,
    )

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
    return _status(answers)


def _status(answers: list[dict[str, Any]]) -> int:
    """3 when a region has no upper bound, 1 when a proof failed, else 0."""
    if any(a["k_upper"] is None for a in answers):
        return exit_status.LIMIT
    if not all(a["proved"] for a in answers):
        return exit_status.FAILED
    return exit_status.OK


def _show(args: argparse.Namespace, out: dict[str, Any]) -> None:
    """The answer as JSON or as text."""
    if args.json:
        print(json.dumps(out))
    else:
        _print(args, out)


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
    if "search" in out:
        _print_search(out["search"])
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


def _print_search(search: dict[str, Any]) -> None:
    """The search's candidates and its choice, as text."""
    solved = [c for c in search["candidates"] if c["status"] == "solved"]
    print(
        f"search: {len(search['candidates'])} cuts considered, {len(solved)} solved "
        f"({search['regions_solved']} regions); chosen: {search['chosen']} "
        f"(with {search['chosen_with_drones']} drones, {search['spare_drones']} spare)"
    )
    for c in search["candidates"]:
        ks = ", ".join(
            f"{r['cells']} cells K {r['k_upper'] if r.get('k_star') is None else r['k_star']}"
            if "k_upper" in r
            else f"{r['cells']} cells"
            for r in c["regions"]
        )
        bound = "" if c["bound"] is None else f", bound {c['bound']}"
        print(f"  {c['drones']} drones, {c['how']}: {c['status']}{bound} ({ks})")
    bounds = ", ".join(f"{n}: {b}" for n, b in search["bound_by_drones"].items())
    print(f"best proved bound by drones: {bounds}")
