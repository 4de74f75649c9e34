"""Benchmark of teams and regions (issue 20; not a test): one drone against 2-4 drones.

    .venv/bin/python scripts/bench_team.py [--time-limit 60] [--map MAP.yaml --overlay O.yaml]
        [--cells 1.0,0.5] [--counts 2,3,4] [--out bench/team.md] [--baseline REV]
        [--max-memory MB]

1. The team worlds (``worlds/team_*.yaml``): their spec for drone d1 alone and for the
   team, through ``export``, ``solve`` and ``verify`` (subprocesses, as a user runs them).
2. Maps: ``scripts/example_map.py``'s flat, and a Nav2 map when ``--map`` and
   ``--overlay`` are given (the depot of nav2_bringup is not ours to ship). For each cell
   size: one drone's ``kstar`` on the whole map (the path before regions), and
   ``regions --count N --kstar`` for N in ``--counts`` (each region's least K proved, the
   team's composed bound), every run with the same ``--time-limit`` per check/region.

With ``--baseline REV`` every command also runs on revision REV (its command line from a
git worktree, on the same world and game files, in the same run): the "previous" columns.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_worktree import baseline_tree  # beside this script
from example_map import write_example

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ROOT / "src" / "surveillance_synth" / "surveillance_synth" / "worlds"
TEAM_WORLDS = ("team_ring.yaml", "team_pillars.yaml", "team_rooms.yaml")
#: ``--max-memory MB`` of every kstar run, and of every region process of a regions run
#: (the machine is shared): kstar's and the regions' options, set by ``--max-memory``
MEMORY: list[str] = []
REGION_MEMORY: list[str] = []


def cli(
    *args: str | Path, timeout: float = 3600, tree: Path | None = None
) -> tuple[int, str, float]:
    """Run ``python -m surveillance_synth ARGS`` (of the worktree ``tree`` if given).

    Returns the exit status, stdout and wall seconds.
    """
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree / "src" / "surveillance_synth")
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "surveillance_synth", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
        env=env,
    )
    if proc.returncode not in (0, 3):
        sys.stderr.write(proc.stderr)
    return proc.returncode, proc.stdout, time.perf_counter() - t0


def _ratio(previous: float | None, ours: float) -> str:
    """Previous seconds over ours (blank without a previous run)."""
    return f"{previous / ours:.1f}x" if previous is not None and ours > 0 else ""


def team_rows(tmp: Path, base: Path | None) -> list[str]:
    """One row per team world and side: answer, seconds, verify's verdict (and previous)."""
    rows = [
        "| world | spec | drones | agent locations | answer | solve s | verify "
        "| previous answer | previous s | ratio |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in TEAM_WORLDS:
        world = WORLDS / name
        spec = next(
            line.split('"')[1] for line in world.read_text().splitlines() if line.startswith("spec")
        )
        for drones in ("d1", None):
            args: list[str | Path] = ["export", world] + (
                [] if drones is None else ["--drones", drones]
            )
            _, text, _ = cli(*args)
            game = tmp / "game.json"
            game.write_text(text)
            n_agent = len(json.loads(text)["agent"]["moves"])
            strategy = tmp / "strategy.json"
            _, out, _ = cli("solve", game, "--spec", spec, "--json", "--strategy-out", strategy)
            answer = json.loads(out)
            proof = strategy
            if not answer["realizable"]:
                proof = tmp / "counterexample.json"
                proof.write_text(out)
            status, _, _ = cli("verify", game, proof, "--spec", spec)
            what = "strategy" if answer["realizable"] else "counterexample"
            checked = f"{what} {'verified' if status == 0 else 'NOT verified'}"
            before, before_s = "", None
            if base is not None:
                _, out, _ = cli("solve", game, "--spec", spec, "--json", tree=base)
                old = json.loads(out)
                before = "realizable" if old["realizable"] else "unrealizable"
                before_s = float(old["seconds"])
            rows.append(
                f"| {name} | `{spec}` | {'d1' if drones else 'd1, d2'} | {n_agent} | "
                f"{'realizable' if answer['realizable'] else 'unrealizable'} | "
                f"{answer['seconds']:.3f} | {checked} | {before} | "
                f"{'' if before_s is None else f'{before_s:.3f}'} | "
                f"{_ratio(before_s, answer['seconds'])} |"
            )
    return rows


def _kstar(world: Path, time_limit: float, tree: Path | None) -> tuple[str, str, float]:
    """One drone's ``kstar`` on the whole map: K* (or its bracket), proofs, wall seconds."""
    status, out, wall = cli(
        "kstar", world, "--json", "--time-limit", f"{time_limit:g}", *MEMORY, tree=tree
    )
    one = json.loads(out)
    k = one["k_star"] if one["k_star"] is not None else f"[{one['k_lower']}, {one['k_upper']}]"
    proofs = f"{'proved' if one['proved'] else 'NOT proved'}{'' if status == 0 else ', limit'}"
    return str(k), proofs, wall


def _regions(
    world: Path, count: int, time_limit: float, tree: Path | None
) -> tuple[str, str, str, float, str] | None:
    """``regions --count N --kstar``: each region's K, the bound, proofs, wall seconds, cut.

    The cut is the search's chosen one (how it was made, spare drones, candidates solved),
    or "METIS" for a revision without the search.

    None when the command refuses the count (more regions than the map makes).
    """
    status, out, wall = cli(
        "regions",
        world,
        "--count",
        str(count),
        "--kstar",
        "--json",
        "--time-limit",
        f"{time_limit:g}",
        *REGION_MEMORY,
        tree=tree,
    )
    if status == 2:
        return None
    answer: dict[str, Any] = json.loads(out)
    ks = []
    for r in answer["regions"]:
        k_r = r["k_star"] if r["k_star"] is not None else f"[{r['k_lower']}, {r['k_upper'] or '?'}]"
        ks.append(f"{r['region']}: {r['cells']} cells, K {k_r}, {r['seconds']:.1f} s")
    bound = answer["team_bound"] if answer["team_bound"] is not None else "none"
    proved = all(r["proved"] for r in answer["regions"])
    proofs = f"{'proved' if proved else 'NOT proved'}{'' if status == 0 else ', limit'}"
    cut = "METIS"
    if "search" in answer:
        found = answer["search"]
        solved = sum(1 for c in found["candidates"] if c["status"] == "solved")
        cut = (
            f"{found['chosen']} (found with {found['chosen_with_drones']} drones, "
            f"{found['spare_drones']} spare; {solved} of {len(found['candidates'])} cuts solved)"
        )
    return "; ".join(ks), str(bound), proofs, wall, cut


def map_rows(
    label: str, world: Path, time_limit: float, counts: list[int], base: Path | None
) -> list[str]:
    """One drone's kstar on the whole map, then each count of regions' kstar and the bound."""
    k, proofs, wall = _kstar(world, time_limit, None)
    previous = ""
    if base is not None:
        k0, _, wall0 = _kstar(world, time_limit, base)
        previous = f"{k0} | {wall0:.1f} | {_ratio(wall0, wall)}"
    rows = [
        f"| {label} | 1 (whole map) | the whole map | {k} | {k} | {wall:.1f} | {proofs} "
        f"| {previous or '| |'} |"
    ]
    for count in counts:
        ours = _regions(world, count, time_limit, None)
        previous = "| |"
        if base is not None:
            old = _regions(world, count, time_limit, base)
            previous = "refused | |" if old is None else f"{old[1]} | {old[3]:.1f} | "
            if old is not None and ours is not None:
                previous += _ratio(old[3], ours[3])
        if ours is None:
            rows.append(
                f"| {label} | {count} | refused: fewer connected regions | | | | | {previous} |"
            )
            continue
        ks, bound, proofs, wall, cut = ours
        rows.append(
            f"| {label} | {count} | {cut} | {ks} | {bound} | {wall:.1f} | {proofs} | {previous} |"
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and write its table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--map", type=Path, help="a Nav2 map YAML (with --overlay)")
    parser.add_argument("--overlay", type=Path)
    parser.add_argument("--cells", default="1.0,0.5", help="cell sizes for --map, in metres")
    parser.add_argument("--counts", default="2,3,4", help="numbers of regions, comma-separated")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "team.md")
    parser.add_argument("--baseline", help="revision of the 'previous' columns (a worktree)")
    parser.add_argument(
        "--max-memory", type=int, help="MB for each process: kstar's, each region's (both trees)"
    )
    args = parser.parse_args(argv)
    if args.max_memory:
        jobs = len(os.sched_getaffinity(0))  # regions' default --jobs: one process a CPU
        MEMORY[:] = ["--max-memory", str(args.max_memory)]
        REGION_MEMORY[:] = ["--max-memory", str(args.max_memory * jobs), "--jobs", str(jobs)]
    counts = [int(c) for c in args.counts.split(",")]
    lines = [
        "# Teams and regions",
        "",
        f"Measured {time.strftime('%Y-%m-%d')} on {platform.machine()}, Python "
        f"{platform.python_version()}, {len(os.sched_getaffinity(0))} CPUs, one run each: "
        f"`.venv/bin/python scripts/bench_team.py {' '.join(sys.argv[1:])}`.",
        "",
        "## One drone against two on the team worlds",
        "",
    ]
    with tempfile.TemporaryDirectory() as tmp, baseline_tree(args.baseline, Path(tmp)) as base:
        if base is not None:  # its numba loops compile at its first large game: not measured
            _, game, _ = cli("export", WORLDS / "team_rooms.yaml")
            (Path(tmp) / "warm.json").write_text(game)
            cli("solve", Path(tmp) / "warm.json", "--spec", "G p4", "--json", tree=base)
        lines += _tables(Path(tmp), args, counts, base)
    text = "\n".join(lines) + "\n"
    args.out.write_text(text)
    sys.stdout.write(text)
    return 0


def _tables(tmp: Path, args: argparse.Namespace, counts: list[int], base: Path | None) -> list[str]:
    """Both sections' tables, every command run as ours and (with ``base``) as before."""
    lines = team_rows(tmp, base)
    lines += [
        "",
        "## One drone on the whole map against one drone a region",
        "",
        f"`kstar` of `G p{{K}}` on the whole map, and `regions --count N --kstar` (each "
        f"region's least K proved, regions in parallel processes): {args.time_limit:g} s "
        "for all of kstar's checks, and as much for each region. Ours searches among "
        'cuts (docs/teams-and-regions.md, "Searching among cuts"; its default 6 '
        "candidates for each number of drones from 2 to N) and names the chosen cut; "
        "the baseline takes METIS's one cut. The team's bound is "
        "the regions' K summed minus N - 1 (docs/teams-and-regions.md); s is wall "
        'time with the processes\' start; "previous" is the same command of the '
        "baseline revision (its bound and wall time; ratio: its time over ours).",
        "",
        "| map | drones | cut | each region's K | team bound | s | proofs "
        "| previous bound | previous s | ratio |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    flat, overlay = write_example(tmp)
    maps = [("flat 0.5 m", flat, overlay, 0.5), ("flat 1 m", flat, overlay, 1.0)]
    if args.map is not None and args.overlay is not None:
        for cell in args.cells.split(","):
            maps.append((f"{args.map.stem} {cell} m", args.map, args.overlay, float(cell)))
    for label, map_yaml, over, cell in maps:
        world = tmp / f"{label.replace(' ', '_')}.yaml"
        cli("import-map", map_yaml, "--overlay", over, "--cell", f"{cell:g}", "-o", world)
        lines += map_rows(label, world, args.time_limit, counts, base)
        print("\n".join(lines[-4:]), flush=True)
    return lines


if __name__ == "__main__":
    sys.exit(main())
