"""Benchmark of teams and regions (issue 20; not a test): one drone against 2-4 drones.

    .venv/bin/python scripts/bench_team.py [--time-limit 60] [--map MAP.yaml --overlay O.yaml]
        [--cells 1.0,0.5] [--counts 2,3,4] [--out bench/team.md]

1. The team worlds (``worlds/team_*.yaml``): their spec for drone d1 alone and for the
   team, through ``export``, ``solve`` and ``verify`` (subprocesses, as a user runs them).
2. Maps: ``scripts/example_map.py``'s flat, and a Nav2 map when ``--map`` and
   ``--overlay`` are given (the depot of nav2_bringup is not ours to ship). For each cell
   size: one drone's ``kstar`` on the whole map (the path before regions), and
   ``regions --count N --kstar`` for N in ``--counts`` (each region's least K proved, the
   team's composed bound), every run with the same ``--time-limit`` per check/region.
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

from example_map import write_example  # beside this script

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ROOT / "src" / "surveillance_synth" / "surveillance_synth" / "worlds"
TEAM_WORLDS = ("team_ring.yaml", "team_pillars.yaml", "team_rooms.yaml")


def cli(*args: str | Path, timeout: float = 3600) -> tuple[int, str, float]:
    """Run ``python -m surveillance_synth ARGS``: exit status, stdout, wall seconds."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "surveillance_synth", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
        env=os.environ,
    )
    if proc.returncode not in (0, 3):
        sys.stderr.write(proc.stderr)
    return proc.returncode, proc.stdout, time.perf_counter() - t0


def team_rows(tmp: Path) -> list[str]:
    """One row per team world and side: answer, seconds, verify's verdict."""
    rows = [
        "| world | spec | drones | agent locations | answer | solve s | verify |",
        "|---|---|---|---|---|---|---|",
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
            rows.append(
                f"| {name} | `{spec}` | {'d1' if drones else 'd1, d2'} | {n_agent} | "
                f"{'realizable' if answer['realizable'] else 'unrealizable'} | "
                f"{answer['seconds']:.3f} | {checked} |"
            )
    return rows


def map_rows(label: str, world: Path, time_limit: float, counts: list[int]) -> list[str]:
    """One drone's kstar on the whole map, then each count of regions' kstar and the bound."""
    rows = []
    status, out, wall = cli("kstar", world, "--json", "--time-limit", f"{time_limit:g}")
    one = json.loads(out)
    k = one["k_star"] if one["k_star"] is not None else f"[{one['k_lower']}, {one['k_upper']}]"
    rows.append(
        f"| {label} | 1 (whole map) | {k} | {k} | {wall:.1f} | "
        f"{'proved' if one['proved'] else 'NOT proved'}{'' if status == 0 else ', limit'} |"
    )
    for count in counts:
        status, out, wall = cli(
            "regions",
            world,
            "--count",
            str(count),
            "--kstar",
            "--json",
            "--time-limit",
            f"{time_limit:g}",
        )
        if status == 2:  # refused (more regions than the map makes): say so, go on
            rows.append(
                f"| {label} | {count} | refused: fewer connected regions | | {wall:.1f} | |"
            )
            continue
        answer: dict[str, Any] = json.loads(out)
        ks = []
        for r in answer["regions"]:
            k_r = (
                r["k_star"]
                if r["k_star"] is not None
                else f"[{r['k_lower']}, {r['k_upper'] or '?'}]"
            )
            ks.append(f"{r['region']}: {r['cells']} cells, K {k_r}, {r['seconds']:.1f} s")
        bound = answer["team_bound"] if answer["team_bound"] is not None else "none"
        proved = all(r["proved"] for r in answer["regions"])
        rows.append(
            f"| {label} | {count} | {'; '.join(ks)} | {bound} | {wall:.1f} | "
            f"{'proved' if proved else 'NOT proved'}{'' if status == 0 else ', limit'} |"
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
    args = parser.parse_args(argv)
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
    with tempfile.TemporaryDirectory() as tmp:
        lines += team_rows(Path(tmp))
        lines += [
            "",
            "## One drone on the whole map against one drone a region",
            "",
            f"`kstar` of `G p{{K}}` on the whole map, and `regions --count N --kstar` (each "
            f"region's least K proved, regions in parallel processes): {args.time_limit:g} s "
            "for all of kstar's checks, and as much for each region. The team's bound is "
            "the regions' K summed minus N - 1 (README, Teams and regions); s is wall "
            "time with the processes' start.",
            "",
            "| map | drones | each region's K | team bound | s | proofs |",
            "|---|---|---|---|---|---|",
        ]
        flat, overlay = write_example(Path(tmp))
        maps = [("flat 0.5 m", flat, overlay, 0.5), ("flat 1 m", flat, overlay, 1.0)]
        if args.map is not None and args.overlay is not None:
            for cell in args.cells.split(","):
                maps.append((f"{args.map.stem} {cell} m", args.map, args.overlay, float(cell)))
        for label, map_yaml, over, cell in maps:
            world = Path(tmp) / f"{label.replace(' ', '_')}.yaml"
            cli("import-map", map_yaml, "--overlay", over, "--cell", f"{cell:g}", "-o", world)
            lines += map_rows(label, world, args.time_limit, counts)
            print("\n".join(lines[-4:]), flush=True)
    text = "\n".join(lines) + "\n"
    args.out.write_text(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
