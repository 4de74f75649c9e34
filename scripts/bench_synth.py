"""Benchmark of the synthesis core (not a test): sizes, rounds and seconds per phase.

    .venv/bin/python scripts/bench_synth.py [--max-side N] [--out bench/synth.md]

Rows: the paper's 5x5 specs from the default and the two-column partition (with the
paper's rounds and blocks beside), then seeded random square grids of growing side
(15 % obstacles, agent speed 2, target speed 1, both may stay, sensor range 4,
``G p5`` and ``GF p1 & GF goal``) by CEGAR from the default partition.
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import resource
import sys
import time
from pathlib import Path

from surveillance_synth.abstraction import Partition
from surveillance_synth.cegar import synthesize
from surveillance_synth.game import SurveillanceGame, load_game
from surveillance_synth.gridworld import GridWorld
from surveillance_synth.spec import parse_spec

ROOT = Path(__file__).resolve().parents[1]
PAPER5X5 = ROOT.parent / "shared" / "examples" / "paper5x5.json"
PAPER = {"G p5": "6 rounds, 11 blocks", "G p2": "1 round, 4 blocks", "GF p2": "10 blocks"}


def columns(game: SurveillanceGame) -> Partition:
    names = game.target_names or ()
    left = [i for i, n in enumerate(names) if int(n) % 5 < 2]
    right = [i for i, n in enumerate(names) if int(n) % 5 >= 2]
    return Partition.from_lists([left, right], game.n_target)


def random_grid(side: int, seed: int) -> GridWorld:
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
        agent_speed=2,
        target_speed=1,
        agent_may_stay=True,
        target_may_stay=True,
        sensor_range=4.0,
        agent_labels={"goal": frozenset({goal})},
        name=f"random-{side}x{side}-{seed}",
    )


def row(name: str, q: int, spec: str, start: str, result_json: dict, paper: str = "") -> str:
    t = result_json["time"]
    g = result_json["abstract_game"]
    return (
        f"| {name} | {q} | `{spec}` | {start} | {result_json['realizable']} | "
        f"{result_json['iterations']} | {result_json['partition_size']} | {g['belief_states']} | "
        f"{g['edges']} | {t['build']:.3f} | {t['solve']:.3f} | {t['analyse']:.3f} | "
        f"{t['refine']:.3f} | {result_json['seconds']:.3f} | {paper} |"
    )


def main() -> int:
    """Run the benchmark and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-side", type=int, default=12)
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "synth.md")
    args = parser.parse_args()
    lines = [
        "# Synthesis core benchmark",
        "",
        f"Command: `.venv/bin/python scripts/bench_synth.py --max-side {args.max_side}`; "
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}.",
        "Seconds are wall-clock per phase summed over rounds; states are belief states of the",
        "final abstract game (target to move), edges both players' moves.",
        "",
        "| instance | \\|Q\\| | spec | start | realizable | rounds | blocks | abstract states | "
        "edges | build s | solve s | analyse s | refine s | total s | paper |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    paper = load_game(PAPER5X5)
    for spec in PAPER:
        for start, part in (("default", None), ("2 columns", columns(paper))):
            result = synthesize(paper, parse_spec(spec), part)
            lines.append(row("paper 5x5", paper.n_target, spec, start, result.to_json(), PAPER[spec]))
            print(lines[-1], flush=True)
    for side in range(6, args.max_side + 1, 2):
        world = random_grid(side, seed=side)
        game = world.to_game()
        for spec in ("G p5", "GF p1 & GF goal"):
            result = synthesize(game, parse_spec(spec), time_limit=300)
            lines.append(row(world.name, game.n_target, spec, "default", result.to_json()))
            print(lines[-1], flush=True)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    lines += ["", f"Peak resident memory of the whole run: {peak:.0f} MB.", ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines))
    json.dumps({})
    return 0


if __name__ == "__main__":
    sys.exit(main())
