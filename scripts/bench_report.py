"""Time ``report`` (frames, GIF, plot, summary) on a recorded-like run of many steps.

Run through ``scripts/with_ros_env`` (the messages are serialized with rclpy; no node
is started, nothing goes over DDS). ``--make`` writes the input once: the strategy for
a world is synthesized with the library, the ROS-free simulator
(:class:`~surveillance_sim.simulator.simulated_game.Simulation`, evasive target) and executor
(:class:`~surveillance_synth.runtime.strategy_run.StrategyRun`) run ``--steps`` steps in this
process, and every step's messages go into an MCAP bag as ``sim_node`` and
``executor_node`` publish them (map, agent pose, target truth, detection, waypoint,
both beliefs, both statuses). Then :func:`~surveillance_sim.report.cli.write_report` is
timed ``--repeat`` times on that bag.

``--cli`` times the whole command instead (a new Python process per run: interpreter,
imports, report), as a user runs it. ``--code DIR`` times the report of another
checkout of the workspace (its ``src/surveillance_sim`` goes first on ``sys.path``), so
an old and a new report are measured on the same bag in one session::

    scripts/with_ros_env .venv/bin/python scripts/bench_report.py --bag /tmp/b --make
    git worktree add /tmp/old <commit>
    scripts/with_ros_env .venv/bin/python scripts/bench_report.py --bag /tmp/b --code /tmp/old
    scripts/with_ros_env .venv/bin/python scripts/bench_report.py --bag /tmp/b
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rclpy.serialization import serialize_message

from surveillance_msgs_py import topics
from surveillance_msgs_py.convert import belief_msg, detection_msg, map_msg, pose_msg
from surveillance_msgs_py.grid import GridGeometry
from surveillance_msgs_py.status import to_status
from surveillance_synth.formats.world_file import load_world
from surveillance_synth.model import bitset
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize
from surveillance_synth.runtime.strategy_run import RunConfig, StrategyRun

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ROOT / "src/surveillance_synth/surveillance_synth/worlds"
INSTANCES = {"case1": ("GF p1 & GF goal", "p7"), "paper5x5": ("G p5", None)}


def make_bag(bag: Path, world_name: str, steps: int, seed: int) -> None:
    """Write a bag of one run of ``steps`` steps on ``world_name``."""
    # imported here: --code decides which surveillance_sim is imported
    bag_module = importlib.import_module("surveillance_sim.recording.bag")
    simulation = importlib.import_module("surveillance_sim.simulator.simulated_game")
    spec, partition = INSTANCES[world_name]
    world = load_world(WORLDS / f"{world_name}.yaml")
    game = world.to_game()
    result = synthesize(game, parse_spec(spec), world.partitions[partition] if partition else None)
    assert result.strategy is not None, "the instance is realizable"
    grid = world.grid
    cells = game.grid_cells()
    geometry = GridGeometry(grid.rows, grid.cols)
    coords = [divmod(c, grid.cols) for c in cells]
    sim = simulation.Simulation(game, simulation.make_policy("evasive", game, seed, coords))
    # the node's own status record, from the node's run (its executor decides in line)
    run = StrategyRun(result.strategy, RunConfig(), None)
    executor = run.executor
    executor.deferred = False
    writer = bag_module.BagWriter(bag, "mcap")
    qos = [bag_module.make_qos(reliable=True, transient_local=False, depth=10)]

    def put(topic: str, msg: object, step: int) -> None:
        name = "/" + topic
        if not writer.has_topic(name):
            writer.add_topic(name, topics.TYPES[topic], qos)
        writer.write(name, serialize_message(msg), step * 1_000_000_000)

    put(topics.MAP, map_msg(geometry, grid.obstacles), 0)
    summary = {"spec": spec, "answer": "realizable", "partition_size": len(result.partition)}
    put(topics.SYNTHESIS_SUMMARY, to_status("synthesis_node", summary), 0)
    record = sim.reset()
    for k in range(steps + 1):
        if k:
            record = sim.advance()
        seen = None if record.seen is None else cells[record.seen]
        put(topics.AGENT_POSE, pose_msg(geometry, cells[record.agent], k), k)
        put(topics.TARGET_TRUTH, pose_msg(geometry, cells[record.target], k), k)
        put(topics.DETECTION, detection_msg(geometry, k, seen), k)
        sim_values = {"step": k, "agent": cells[record.agent], "target": cells[record.target]}
        sim_values |= {"seen": "" if seen is None else seen, "done": k == steps}
        put(topics.SIM_STATUS, to_status("sim_node", sim_values), k)
        d = executor.observe(k, record.agent, record.seen)
        assert d is not None
        exact = [cells[t] for t in bitset.members(d.exact)]
        abstract = [] if d.abstract is None else [cells[t] for t in bitset.members(d.abstract)]
        put(topics.WAYPOINT, pose_msg(geometry, cells[d.waypoint], k), k)
        put(topics.BELIEF_EXACT, belief_msg(geometry, grid.obstacles, exact, k), k)
        put(topics.BELIEF_ABSTRACT, belief_msg(geometry, grid.obstacles, abstract, k), k)
        status = run.status(
            d,
            again=False,
            decide_s=0.0,
            evidence_s=0.0,
            strangers=(),
            timed=None,
            refusing="",
            counts=None,
        )
        values = status.values()
        level, message = int(status.level), status.message
        put(
            topics.EXECUTOR_STATUS,
            to_status("executor_node", values, level=level, message=message),
            k,
        )
        sim.apply(d.waypoint)
    writer.close()


def time_cli(bag: Path, code: Path | None, repeat: int) -> int:
    """Time ``report BAG --out DIR`` run ``repeat`` times as a new Python process each."""
    path = "" if code is None else str(code.resolve() / "src" / "surveillance_sim")
    run = (
        f"import sys; sys.path.insert(0, {path!r}) if {path!r} else None; "
        "from surveillance_sim.report.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeat):
            start = time.perf_counter()
            cmd = [sys.executable, "-c", run, str(bag), "--out", f"{tmp}/r{i}"]
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            times.append(time.perf_counter() - start)
    print(
        f"report CLI of {code or 'this workspace'}: wall s: "
        + " ".join(f"{t:.2f}" for t in times)
        + f" (min {min(times):.2f}, median {statistics.median(times):.2f})"
    )
    return 0


def main() -> int:
    """Make the bag if asked, then time the report on it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bag", type=Path, required=True, help="the bag (made by --make)")
    parser.add_argument("--make", action="store_true", help="write the bag first")
    parser.add_argument("--world", choices=sorted(INSTANCES), default="case1")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--code", type=Path, help="a checkout whose report to time")
    parser.add_argument(
        "--cli", action="store_true", help="time `report BAG` as a new process each time"
    )
    args = parser.parse_args()
    if args.cli:
        return time_cli(args.bag, args.code, args.repeat)
    if args.code is not None:
        sys.path.insert(0, str(args.code.resolve() / "src" / "surveillance_sim"))
    if args.make:
        start = time.perf_counter()
        make_bag(args.bag, args.world, args.steps, args.seed)
        print(
            f"bag {args.bag}: {args.steps} steps of {args.world} in "
            f"{time.perf_counter() - start:.1f} s"
        )
    start = time.perf_counter()
    report = importlib.import_module("surveillance_sim.report.cli")

    imported = time.perf_counter() - start
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            start = time.perf_counter()
            # the sizes bench/report.md was measured at (before the defaults grew with
            # the map and drew the truth): 16-pixel cells, no truth
            files = report.write_report(args.bag, Path(tmp) / f"r{i}", cell_px=16, truth=False)
            times.append(time.perf_counter() - start)
    print(
        f"report {Path(report.__file__).resolve()}: import {imported:.2f} s, "
        f"{len(files.frames)} frames, write_report s: "
        + " ".join(f"{t:.2f}" for t in times)
        + f" (min {min(times):.2f}, median {statistics.median(times):.2f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
