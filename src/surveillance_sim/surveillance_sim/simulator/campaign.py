"""``simulate WORLD STRATEGY``: many seeded closed-loop runs in process, no DDS.

Each run is the simulator's game (:class:`~surveillance_sim.simulator.simulated_game.Simulation`,
with a target policy) against an agent, with the exact belief of the belief-set game
(Section II-B) tracked as the executor tracks it. Agents: the strategy (run by the
executor's own :class:`~surveillance_synth.runtime.execution.Executor`) and, beside it, the
baselines a user would otherwise write, on the same seeds:

- ``greedy``: heads for the target while it is seen, else for the nearest cell of
  the exact belief that is out of sight (shortest path over the agent's moves);
- ``random``: a seeded random legal move each step.

Per policy and agent the table gives the largest exact unknown ``|B \\ vis(a)|`` over
all runs, for each ``G pK`` of the strategy's spec the runs in which it broke, and for
each ``GF`` atom the visits per run and the longest gap between two visits. ``--json``
prints the same as one object, and the steps per second. With ``--jobs N`` or
``--scheduler ADDRESS`` every (policy, agent) campaign is a task on a Dask cluster.
"""

from __future__ import annotations

import argparse
import json
import logging
import random
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from surveillance_msgs_py import exit_status
from surveillance_sim.simulator.simulated_game import POLICIES, Simulation, make_policy
from surveillance_sim.simulator.simulated_game import target_coords as target_coords_of
from surveillance_synth.cli.files import Files, Read
from surveillance_synth.cli.options import add_cluster_options, check_positive
from surveillance_synth.cli.program import Program, say
from surveillance_synth.cli.program import run as run_program
from surveillance_synth.formats.errors import InputError, one_line
from surveillance_synth.formats.inputs import load_counterexample, load_strategy, load_world
from surveillance_synth.model import bitset
from surveillance_synth.model.belief import BeliefModel
from surveillance_synth.model.game import SurveillanceGame, distances_to
from surveillance_synth.model.spec import Spec, parse_spec
from surveillance_synth.runtime.execution import Executor
from surveillance_synth.solve.strategy import Strategy

AGENTS = ("strategy", "greedy", "random")
FILES = Files(
    reads=(
        Read("world", "WORLD"),
        Read("strategy", "STRATEGY"),
        Read("counterexample", "--counterexample"),
    )
)


@dataclass
class Tally:
    """What one agent did against one policy over the runs."""

    runs: int = 0
    steps: int = 0
    largest_unknown: int = 0
    broke: dict[str, int] = field(default_factory=dict)  # G atom -> runs in which it broke
    visits: dict[str, int] = field(default_factory=dict)  # GF atom -> visits over all runs
    longest_gap: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """The tally as a JSON object."""
        return {
            "runs": self.runs,
            "steps": self.steps,
            "largest_exact_unknown": self.largest_unknown,
            "G_broke_in_runs": self.broke,
            "GF_visits_per_run": {k: v / max(self.runs, 1) for k, v in self.visits.items()},
            "GF_longest_gap": self.longest_gap,
            "steps_per_second": round(self.steps / self.seconds) if self.seconds else None,
        }


def greedy_agent(game: SurveillanceGame) -> Callable[[int, int, int | None], int]:
    """The baseline that chases the sighting or the nearest hidden cell of the belief.

    Target locations are turned into the agent locations of their cells (a game with
    misses has several target locations a cell).
    """
    model = BeliefModel(game)
    cache: dict[int, list[float]] = {}
    if game.target_cells is None:
        place: list[int] | None = None
    else:
        index = {c: i for i, c in enumerate(game.grid_cells())}
        place = [index[c] for c in game.target_cells]

    def distances(targets: int) -> list[float]:
        d = cache.get(targets)
        if d is None:
            members = list(bitset.members(targets))
            if place is not None:
                members = sorted({place[t] for t in members})
            d = distances_to(game.agent_moves, members)
            if len(cache) < 4096:
                cache[targets] = d
        return d

    def move(agent: int, exact: int, seen: int | None) -> int:
        goal = exact if seen is not None else (exact & model.hidden[agent] or exact)
        d = distances(goal)
        return min(game.agent_moves[agent], key=lambda m: (d[m], m))

    return move


def run_campaign(
    strategy: Strategy,
    policy: str,
    agent: str,
    *,
    runs: int,
    steps: int,
    seed: int,
    coords: Sequence[tuple[int, int]],
    goal: Sequence[int] = (),
    counterexample: Any = None,
    target_coords: Sequence[tuple[int, int]] | None = None,
) -> Tally:
    """``runs`` seeded runs of ``steps`` steps of ``agent`` against ``policy``.

    ``coords``/``target_coords``: (row, col) of each agent/target location
    (:func:`~surveillance_sim.simulator.simulated_game.make_policy`); ``goal``: target
    locations.
    """
    game = strategy.game
    spec: Spec = parse_spec(strategy.spec)
    model = BeliefModel(game)
    tally = Tally(
        broke={str(a): 0 for a in spec.safety},
        visits={str(a): 0 for a in spec.buchi},
        longest_gap={str(a): 0 for a in spec.buchi},
    )
    greedy = greedy_agent(game) if agent == "greedy" else None
    started = time.perf_counter()
    for r in range(runs):
        target_policy = make_policy(
            policy,
            game,
            seed + r,
            coords,
            goal=goal,
            counterexample=counterexample,
            target_coords=target_coords,
        )
        sim = Simulation(game, target_policy)
        rng = random.Random(f"agent-{seed + r}")
        executor = Executor(strategy) if agent == "strategy" else None
        exact = 1 << game.target_initial  # the baselines' exact belief (Section II-B)
        record = sim.reset()
        broke: set[str] = set()
        last_visit = dict.fromkeys(tally.visits, 0)
        for k in range(steps + 1):
            if k:
                record = sim.advance()
            if executor is not None:
                decision = executor.observe(k, record.agent, record.seen)
                assert decision is not None
                waypoint, exact = decision.waypoint, decision.exact
            else:
                if k:  # the simulator's evidence is always possible: never 0
                    exact = model.successor(exact, record.agent, record.seen)
                moves = game.agent_moves[record.agent]
                waypoint = greedy(record.agent, exact, record.seen) if greedy else rng.choice(moves)
            tally.largest_unknown = max(tally.largest_unknown, model.unknown(waypoint, exact))
            for atom in spec.safety:
                if not model.holds(atom, waypoint, exact):
                    broke.add(str(atom))
            for atom in spec.buchi:
                if model.holds(atom, waypoint, exact):
                    name = str(atom)
                    tally.visits[name] += 1
                    tally.longest_gap[name] = max(tally.longest_gap[name], k - last_visit[name])
                    last_visit[name] = k
            sim.apply(waypoint)
        for name in tally.visits:
            tally.longest_gap[name] = max(tally.longest_gap[name], steps - last_visit[name])
        for name in broke:
            tally.broke[name] += 1
        tally.runs += 1
        tally.steps += steps
    tally.seconds = time.perf_counter() - started
    return tally


def run_campaigns(
    strategy: Strategy,
    campaigns: list[tuple[str, str]],
    options: dict[str, Any],
    jobs: int,
    scheduler: str | None,
) -> list[Tally]:
    """Each (policy, agent) campaign's tally (:func:`run_campaign` with ``options``).

    In this process with one job and no ``scheduler``; else each campaign is a task on a
    Dask cluster (:mod:`surveillance_synth.check.cluster`: a local one of ``jobs``
    processes, or the one at ``scheduler``). The runs are seeded: the same tallies.
    """
    if jobs <= 1 and not scheduler:
        return [run_campaign(strategy, p, a, **options) for p, a in campaigns]
    from surveillance_synth.check.cluster import connected, results  # noqa: PLC0415

    tallies: list[Tally | None] = [None] * len(campaigns)
    with connected(min(jobs, len(campaigns)), scheduler) as cluster:
        futures = {
            cluster.submit(run_campaign, strategy, p, a, **options): i
            for i, (p, a) in enumerate(campaigns)
        }
        for future, tally in results(cluster, futures):
            tallies[futures[future]] = tally
    return [t for t in tallies if t is not None]


def _grid_cell(text: str) -> tuple[int, int]:
    """``ROW,COL`` of a map cell (argparse type)."""
    try:
        row, col = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected ROW,COL, got {text!r}") from None
    if row < 0 or col < 0:
        raise argparse.ArgumentTypeError(f"expected ROW,COL of the map, got {text!r}")
    return row, col


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``simulate``."""
    parser.add_argument("world", type=Path, help="surveillance-world/1 file")
    parser.add_argument("strategy", type=Path, help="surveillance-strategy/1 file for it")
    parser.add_argument(
        "--policy", action="append", choices=POLICIES, help="target policy (repeat; default all)"
    )
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--counterexample", type=Path, help="for --policy replay")
    parser.add_argument(
        "--goal-cells",
        type=_grid_cell,
        nargs="*",
        help="for --policy goal: cells as ROW,COL of the map (default: the top-left cell)",
    )
    parser.add_argument("--no-baselines", action="store_true", help="the strategy alone")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_cluster_options(parser, "campaigns (policy and agent) run at once (default 1: here)")
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="log the policies' notes (-vv more)"
    )


def run(args: argparse.Namespace) -> int:
    """Run the campaign and print its table (or JSON)."""
    if not (0 < args.runs <= 100_000 and 0 < args.steps <= 10_000_000):
        raise InputError("--runs and --steps: expected positive numbers")
    check_positive(args, "jobs")
    world = load_world(args.world)
    game = world.to_game()
    strategy = load_strategy(args.strategy)
    if not strategy.game.same_as(game):
        raise InputError(f"{args.strategy}: game: the embedded game is not {args.world}'s")
    policies = args.policy or [p for p in POLICIES if p != "replay" or args.counterexample]
    cex = load_counterexample(args.counterexample, game) if args.counterexample else None
    cells = game.grid_cells()
    index = {c: i for i, c in enumerate(cells)}
    target_cells = game.target_grid_cells()
    cols = world.grid.cols
    wanted = args.goal_cells if args.goal_cells is not None else [(0, 0)]
    goal: list[int] = []
    for row, col in wanted:
        cell = row * cols + col
        if cell in index and 0 <= col < cols:
            goal.extend(t for t, c in enumerate(target_cells) if c == cell)
        elif args.goal_cells is not None:
            raise InputError(f"--goal-cells: {row},{col} is not a free cell of {args.world}")
    if not goal and "goal" in policies:
        if args.policy:
            raise InputError("--goal-cells: the goal policy needs a free cell to go to")
        policies.remove("goal")
        say("simulate", "goal policy skipped: the top-left cell is not free (--goal-cells ROW,COL)")
    coords = [divmod(c, world.grid.cols) for c in cells]
    target_coords = target_coords_of(game, world.grid.cols)
    agents = ("strategy",) if args.no_baselines else AGENTS
    campaigns = [(policy, agent) for policy in policies for agent in agents]
    options = {
        "runs": args.runs,
        "steps": args.steps,
        "seed": args.seed,
        "coords": coords,
        "goal": goal,
        "counterexample": cex,
        "target_coords": target_coords,
    }
    tallies = run_campaigns(strategy, campaigns, options, args.jobs or 1, args.scheduler)
    results: dict[str, dict[str, Tally]] = {policy: {} for policy in policies}
    for (policy, agent), tally in zip(campaigns, tallies, strict=True):
        results[policy][agent] = tally
    if args.json:
        out = {
            "spec": strategy.spec,
            "runs": args.runs,
            "steps": args.steps,
            "seed": args.seed,
            "results": {p: {a: t.to_json() for a, t in by.items()} for p, by in results.items()},
        }
        print(json.dumps(out))
    else:
        print(
            f"{one_line(str(args.world))}: {strategy.spec}, {args.runs} runs of {args.steps} "
            f"steps, seed {args.seed}"
        )
        print_table(results)
    return exit_status.OK


def print_table(results: dict[str, dict[str, Tally]]) -> None:
    """The campaign as a Markdown table: per policy and agent, what held and how often."""
    print(
        "| policy | agent | largest unknown | G broke (runs) "
        "| GF visits/run, longest gap | steps/s |"
    )
    print("|---|---|---|---|---|---|")
    for policy, by in results.items():
        for agent, t in by.items():
            j = t.to_json()
            broke = ", ".join(f"{k}: {v}" for k, v in t.broke.items()) or "-"
            gf = (
                ", ".join(
                    f"{k}: {j['GF_visits_per_run'][k]:.1f}, {t.longest_gap[k]}" for k in t.visits
                )
                or "-"
            )
            print(
                f"| {policy} | {agent} | {t.largest_unknown} | {broke} | {gf} | "
                f"{j['steps_per_second']} |"
            )


# the executor's fault warnings are the campaign's counts: -v shows the policies' notes
PROGRAM = Program(
    "simulate",
    __doc__.splitlines()[0],
    add_arguments,
    run,
    log_level=logging.ERROR,
    files=FILES,
)


def main(argv: Sequence[str] | None = None) -> int:
    """``simulate WORLD STRATEGY [--policy P ...] [--runs N] [--steps M] [--seed S] [--json]``."""
    return run_program(PROGRAM, argv)


if __name__ == "__main__":
    sys.exit(main())
