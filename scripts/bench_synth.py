"""Benchmark of the synthesis core (not a test): sizes, rounds and seconds per phase.

    .venv/bin/python scripts/bench_synth.py [--max-side N] [--out bench/synth.md]

Rows: the paper's 5x5 specs from the default and the two-column partition (with the
paper's rounds and blocks beside), then seeded random square grids of growing side
(15 % obstacles, agent speed 2, target speed 1, both may stay, sensor range 4,
``G p5`` and ``GF p2 & GF goal``) by CEGAR from the default partition; the paper's case 1
(Section VI-A, from ``shared/examples/case1_10x15.json``) with its 7- and 12-block
partitions and from the default partition. Instances past the time limit say so.
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import resource
import sys
from pathlib import Path

from surveillance_synth.abstraction import Partition
from surveillance_synth.cegar import RoundLimitError, synthesize
from surveillance_synth.game import SurveillanceGame, load_game
from surveillance_synth.gridworld import GridWorld
from surveillance_synth.spec import parse_spec

ROOT = Path(__file__).resolve().parents[1]
_SHARED = ROOT.parent / "shared" / "examples"
EXAMPLES = _SHARED if _SHARED.is_dir() else ROOT / "test" / "data"
PAPER5X5 = EXAMPLES / "paper5x5.json"
PAPER = {"G p5": "6 rounds, 11 blocks", "G p2": "1 round, 4 blocks", "GF p2": "10 blocks"}


def columns(game: SurveillanceGame) -> Partition:
    """Example 7's partition: the first two columns, and the other three."""
    names = game.target_names or ()
    left = [i for i, n in enumerate(names) if int(n) % 5 < 2]
    right = [i for i, n in enumerate(names) if int(n) % 5 >= 2]
    return Partition.from_lists([left, right], game.n_target)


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
        agent_speed=2,
        target_speed=1,
        agent_may_stay=True,
        target_may_stay=True,
        sensor_range=4.0,
        agent_labels={"goal": frozenset({goal})},
        name=f"random-{side}x{side}-{seed}",
    )


def case1() -> tuple[SurveillanceGame, dict[str, Partition]]:
    """The paper's case 1 (Section VI-A) from the shared description, as a grid world."""
    data = json.loads((EXAMPLES / "case1_10x15.json").read_text())
    rows, cols = data["rows"], data["cols"]
    obstacles = frozenset(
        r * cols + c for r, line in enumerate(data["map"]) for c, ch in enumerate(line) if ch == "#"
    )
    target_start = next(
        r * cols + c for r, line in enumerate(data["map"]) for c, ch in enumerate(line) if ch == "T"
    )
    world = GridWorld(
        rows=rows,
        cols=cols,
        obstacles=obstacles,
        agent_start=data["agent"]["start_cell"],
        target_start=target_start,
        agent_speed=data["agent"]["speed"],
        target_speed=data["target"]["speed"],
        agent_may_stay=data["agent"]["may_stay"],
        target_may_stay=data["target"]["may_stay"],
        target_forbidden=frozenset(data["target"]["may_not_enter"]),
        sensor_range=data["sensor"]["range"],
        agent_labels={"goal": frozenset({0})},
        name="case1-10x15",
    )
    game = world.to_game()
    cells = [int(n) for n in game.target_names or ()]
    partitions = {}
    for key, art in data["partitions"].items():
        groups: dict[str, list[int]] = {}
        for i, c in enumerate(cells):
            groups.setdefault(art[c // cols][c % cols], []).append(i)
        partitions[key] = Partition.from_lists(list(groups.values()), game.n_target)
    return game, partitions


def row(name: str, q: int, spec: str, start: str, result_json: dict, *, paper: str = "") -> str:
    """One table row from a ``solve --json`` object."""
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
    parser.add_argument("--time-limit", type=float, default=120.0, help="seconds per instance")
    args = parser.parse_args()
    lines = [
        "# Synthesis core benchmark",
        "",
        f"Command: `.venv/bin/python scripts/bench_synth.py --max-side {args.max_side} "
        f"--time-limit {args.time_limit:g}`; "
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}.",
        "Seconds are wall-clock per phase summed over rounds; states are belief states of the",
        "final abstract game (target to move), edges both players' moves.",
        "",
        "| instance | \\|Q\\| | spec | start | realizable | rounds | blocks | abstract states | "
        "edges | build s | solve s | analyse s | refine s | total s | paper |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    paper = load_game(PAPER5X5)
    for spec, figures in PAPER.items():
        for start, part in (("default", None), ("2 columns", columns(paper))):
            result = synthesize(paper, parse_spec(spec), part)
            lines.append(
                row("paper 5x5", paper.n_target, spec, start, result.to_json(), paper=figures)
            )
            print(lines[-1], flush=True)
    game, partitions = case1()
    paper_case1 = {"p7": "278 states, 237 s", "p12": "4346 states, 810 s", "default": ""}
    for key in ("p7", "p12", "default"):
        part = partitions.get(key)
        try:
            result = synthesize(
                game, parse_spec("GF p1 & GF goal"), part, time_limit=args.time_limit
            )
            lines.append(
                row(
                    game.name,
                    game.n_target,
                    "GF p1 & GF goal",
                    key,
                    result.to_json(),
                    paper=paper_case1[key],
                )
            )
        except RoundLimitError as exc:
            lines.append(
                f"| {game.name} | {game.n_target} | `GF p1 & GF goal` | {key} | {exc} |" + " |" * 10
            )
        print(lines[-1], flush=True)
    for side in range(6, args.max_side + 1, 2):
        world = random_grid(side, seed=side)
        game = world.to_game()
        for spec in ("G p5", "GF p2 & GF goal"):
            try:
                result = synthesize(game, parse_spec(spec), time_limit=args.time_limit)
                lines.append(row(world.name, game.n_target, spec, "default", result.to_json()))
            except RoundLimitError as exc:
                lines.append(
                    f"| {world.name} | {game.n_target} | `{spec}` | default | {exc} |" + " |" * 10
                )
            print(lines[-1], flush=True)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    lines += ["", f"Peak resident memory of the whole run: {peak:.0f} MB.", ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
