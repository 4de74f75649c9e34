"""Benchmark of the synthesis core (``make bench``; not a test).

    .venv/bin/python scripts/bench_synth.py [--max-side 40] [--time-limit 120]

Each instance runs in its own process (so peak memory is its own) and reports: grid,
|Q| (target locations), the final abstract game's size, refinement rounds, blocks,
seconds per phase and peak resident memory; the paper's figure where there is one.
Instances: the paper's 5x5 specs from the default and the two-column partition; the
case studies (world files in surveillance_synth/worlds) from their partitions and
from the default one; a scaling series of seeded square grids with 15 % obstacles,
agent speed 3, target speed 1, both may stay, sensor range 5, with k x k district
partitions of growing size and with CEGAR from the default partition.
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from surveillance_synth.abstraction import Partition
from surveillance_synth.cegar import RoundLimitError, synthesize
from surveillance_synth.game import SurveillanceGame
from surveillance_synth.gridworld import GridWorld
from surveillance_synth.spec import parse_spec
from surveillance_synth.world import load_world

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ROOT / "src" / "surveillance_synth" / "surveillance_synth" / "worlds"


def random_grid(side: int, seed: int) -> GridWorld:
    """A seeded square grid world of the scaling series."""
    rng = random.Random(seed)
    cells = side * side
    obstacles = {c for c in range(cells) if rng.random() < 0.15}
    free = [c for c in range(cells) if c not in obstacles]
    agent, target, goal = rng.sample(free, 3)
    return GridWorld(
        rows=side,
        cols=side,
        obstacles=frozenset(obstacles),
        agent_start=agent,
        target_start=target,
        agent_speed=3,
        target_speed=1,
        agent_may_stay=True,
        target_may_stay=True,
        sensor_range=5.0,
        agent_labels={"goal": frozenset({goal})},
        name=f"random {side}x{side}",
    )


def districts(world: GridWorld, game: SurveillanceGame, k: int) -> Partition:
    """K x k rectangular districts of the grid (empty ones dropped)."""
    cells = [int(n) for n in game.target_names or ()]
    groups: dict[tuple[int, int], int] = {}
    for i, c in enumerate(cells):
        r, col = divmod(c, world.cols)
        key = (r * k // world.rows, col * k // world.cols)
        groups[key] = groups.get(key, 0) | 1 << i
    return Partition(groups.values(), game.n_target)


def instance(desc: dict[str, Any]) -> tuple[str, SurveillanceGame, Partition | None, str]:
    """Build the game, start partition and spec an instance descriptor names."""
    if desc["kind"] == "world":
        world = load_world(WORLDS / desc["world"])
        game = world.to_game()
        part = world.partitions.get(desc["partition"]) if desc["partition"] else None
        return world.grid.name, game, part, desc["spec"] or world.spec or ""
    grid = random_grid(desc["side"], desc["side"])
    game = grid.to_game()
    part = districts(grid, game, desc["k"]) if desc["k"] else None
    return grid.name, game, part, desc["spec"]


def run_one(desc: dict[str, Any], time_limit: float) -> dict[str, Any]:
    """Run one instance in this process; the result row as a dict."""
    t0 = time.perf_counter()
    name, game, part, spec = instance(desc)
    setup = time.perf_counter() - t0
    out: dict[str, Any] = {"name": name, "q": game.n_target, "spec": spec, "setup": setup}
    try:
        result = synthesize(game, parse_spec(spec), part, time_limit=time_limit)
        out.update(result.to_json())
        out.pop("rounds"), out.pop("partition"), out.pop("counterexample", None)
        out["start_blocks"] = result.rounds[0].to_json()["blocks"]
    except RoundLimitError as exc:
        out["limit"] = str(exc)
    out["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def row(desc: dict[str, Any], r: dict[str, Any]) -> str:
    """One markdown row."""
    start = desc.get("partition") or (
        f"{desc['k']}x{desc['k']} districts" if desc.get("k") else "default"
    )
    head = f"| {r['name']} | {r['q']} | `{r['spec']}` | {start} |"
    if "limit" in r or "error" in r:
        note = r.get("limit") or r.get("error")
        return (
            head
            + f" {note} |"
            + " |" * 9
            + f" {r.get('peak_mb', 0):.0f} | {desc.get('paper', '')} |"
        )
    t, g = r["time"], r["abstract_game"]
    return (
        head
        + f" {r['realizable']} | {r['iterations']} | {r['start_blocks']}->{r['partition_size']} | "
        f"{g['belief_states']} | {g['edges']} | {t['build']:.3f} | {t['solve']:.3f} | "
        f"{t['analyse']:.3f} | {t['refine']:.3f} | {r['seconds']:.3f} | {r['peak_mb']:.0f} | "
        f"{desc.get('paper', '')} |"
    )


def instances(max_side: int) -> list[dict[str, Any]]:
    """The benchmark's instance descriptors."""
    out: list[dict[str, Any]] = []
    paper = {"G p5": "6 rounds, 11 blocks", "G p2": "1 round, 4 blocks", "GF p2": "10 blocks"}
    for spec, figure in paper.items():
        for part in (None, "columns"):
            out.append(
                {
                    "kind": "world",
                    "world": "paper5x5.yaml",
                    "partition": part,
                    "spec": spec,
                    "paper": figure,
                }
            )
    out += [
        {
            "kind": "world",
            "world": "case1.yaml",
            "partition": "p7",
            "spec": None,
            "paper": "278 states, 237 s (their pipeline here: 273 s)",
        },
        {
            "kind": "world",
            "world": "case1.yaml",
            "partition": "p12",
            "spec": None,
            "paper": "4346 states, 810 s (here: stopped after 62 min)",
        },
        {"kind": "world", "world": "case1.yaml", "partition": None, "spec": None, "paper": ""},
        {
            "kind": "world",
            "world": "case2.yaml",
            "partition": "p6",
            "spec": None,
            "paper": "6 blocks, 210 s",
        },
    ]
    for side in range(10, max_side + 1, 10):
        for k in (1, 2, 3):
            out.append({"kind": "grid", "side": side, "k": k, "spec": "G p10"})
        out.append({"kind": "grid", "side": side, "k": 0, "spec": "G p10"})
        out.append({"kind": "grid", "side": side, "k": 2, "spec": "GF p1 & GF goal"})
    return out


def main() -> int:
    """Run the benchmark (or, with --one, one instance) and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-side", type=int, default=40)
    parser.add_argument("--time-limit", type=float, default=120.0, help="seconds per instance")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "synth.md")
    parser.add_argument("--one", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(run_one(json.loads(args.one), args.time_limit)))
        return 0
    lines = [
        "# Synthesis benchmark",
        "",
        f"Command: `make bench` (`.venv/bin/python scripts/bench_synth.py --max-side "
        f"{args.max_side} --time-limit {args.time_limit:g}`); {platform.machine()}, "
        f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}.",
        "",
        "States are belief states (target to move) of the final abstract game; edges count",
        "both players' moves; seconds per phase are summed over rounds; peak memory is the",
        "instance process's. A time limit is checked between rounds, so a round can overrun.",
        "",
        "| instance | \\|Q\\| | spec | start | realizable | rounds | blocks | states | edges | "
        "build s | solve s | analyse s | refine s | total s | peak MB | paper |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for desc in instances(args.max_side):
        proc = subprocess.run(
            [
                sys.executable,
                __file__,
                "--one",
                json.dumps(desc),
                "--time-limit",
                str(args.time_limit),
            ],
            capture_output=True,
            text=True,
            timeout=args.time_limit * 4 + 60,
            check=False,
        )
        try:
            result = json.loads(proc.stdout.strip().splitlines()[-1])
        except (IndexError, json.JSONDecodeError):
            result = {
                "name": desc.get("world") or desc.get("side"),
                "q": "?",
                "spec": desc["spec"],
                "error": f"failed: {proc.stderr.strip().splitlines()[-1:]}",
            }
        lines.append(row(desc, result))
        print(lines[-1], flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
