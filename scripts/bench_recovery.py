"""Steps an executor is lost after a restart or a fault, per target policy (issue 12).

In process (the executor's and simulator's logic, no DDS): a run of the simulator with
each target policy; at step 40 the executor either restarts (a new one joins the run
with no memory: the target may be anywhere) or misses three steps. Reported per case:
the steps until it runs a strategy for its spec again (median and worst over the
seeds; "never" within the run), and the steps after that at which a ``G`` guarantee
failed or the exact belief left the abstract one. "before" is the executor without
its recovery (it waited for a strategy node to cover its belief), measured in the same
run. Writes ``bench/recovery.md``.

    .venv/bin/python scripts/bench_recovery.py [--seeds 10] [--steps 300]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

from surveillance_sim.simulator.simulated_game import Simulation, make_policy
from surveillance_synth.formats.world_file import World, load_world
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize
from surveillance_synth.runtime.execution import Executor
from surveillance_synth.solve.strategy import Strategy

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ROOT / "src/surveillance_synth/surveillance_synth/worlds"
INSTANCES = [
    ("paper5x5", "G p5", None),
    ("paper5x5", "GF p2", None),
    ("case1", "GF p1 & GF goal", "p7"),
]
POLICIES = ("random", "evasive", "goal", "replay")
FAULT_AT = 40


def run(
    world: World,
    strategy: Strategy,
    policy: str,
    *,
    seed: int,
    steps: int,
    fault: str,
    recover: bool,
) -> tuple[int | None, int]:
    """Steps lost after the fault (None: never back) and steps with a broken guarantee."""
    game = world.to_game()
    coords = [divmod(c, world.grid.cols) for c in game.grid_cells()]
    cex = None
    if policy == "replay":  # the counterexample of a spec the strategy beats: G p1
        answer = synthesize(game, parse_spec("G p1"))
        cex = answer.counterexample
        if cex is None:
            return None, 0
    goal = [0] if policy == "goal" else ()
    sim = Simulation(game, make_policy(policy, game, seed, coords, goal=goal, counterexample=cex))

    def fresh() -> Executor:
        e = Executor(strategy)
        if not recover:
            e.way_back.states, e.way_back.seconds = 0, 0.0
        return e

    ex = fresh()
    r = sim.reset()
    d = ex.observe(0, r.agent, r.seen)
    assert d is not None
    back: int | None = None
    broken = 0
    for k in range(1, steps):
        r = sim.advance()
        if fault == "missed" and FAULT_AT <= k < FAULT_AT + 3:
            sim.apply(d.waypoint)
            continue
        if fault == "restart" and k == FAULT_AT:
            ex = fresh()
        d = ex.observe(k, r.agent, r.seen)
        assert d is not None
        after = FAULT_AT + (3 if fault == "missed" else 0)
        if k >= after and back is None and d.node is not None and not ex.sighting:
            back = k - after
        if back is not None:
            ok = d.exact_in_abstract and all(ex.holds(a, d) for a in ex.spec.safety)
            broken += not ok
        sim.apply(d.waypoint)
    return back, broken


def main() -> int:
    """Measure and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "recovery.md")
    args = parser.parse_args()
    lines = [
        "# Recovery of a lost executor",
        "",
        f"Measured {time.strftime('%Y-%m-%d')} on {platform.machine()}, Python "
        f"{platform.python_version()}, by `.venv/bin/python scripts/bench_recovery.py "
        f"--seeds {args.seeds} --steps {args.steps}` (in process, no DDS; see its docstring).",
        "",
        "| instance | fault | policy | lost steps, median / worst (now) | broken steps after "
        "(now) | lost steps, median / worst (before) | s (now) |",
        "|---|---|---|---|---|---|---|",
    ]
    for world_name, spec, part in INSTANCES:
        world = load_world(WORLDS / f"{world_name}.yaml")
        game = world.to_game()
        result = synthesize(game, parse_spec(spec), world.partitions.get(part) if part else None)
        assert result.strategy is not None
        for fault in ("restart", "missed"):
            for policy in POLICIES:
                cells = []
                rows_by: dict[bool, list[tuple[int | None, int]]] = {}
                seconds = 0.0
                for recover in (True, False):
                    started = time.perf_counter()
                    rows_by[recover] = [
                        run(
                            world,
                            result.strategy,
                            policy,
                            seed=s,
                            steps=args.steps,
                            fault=fault,
                            recover=recover,
                        )
                        for s in range(args.seeds)
                    ]
                    seconds = seconds or time.perf_counter() - started
                now, then = rows_by[True], rows_by[False]
                for rows in (now, then):
                    lost = [b for b, _ in rows]
                    got = sorted(b for b in lost if b is not None)
                    if not got:
                        cells.append("never")
                        continue
                    worst = "never" if None in lost else str(max(got))
                    cells.append(f"{statistics.median(got):g} / {worst}")
                broken = sum(n for _, n in now)
                lines.append(
                    f"| {world_name} `{spec}` | {fault} | {policy} | {cells[0]} | {broken} | "
                    f"{cells[1]} | {seconds:.1f} |"
                )
                print(lines[-1], flush=True)
    args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
