"""``make bench-nodes``: lockstep steps per second over DDS and the executor's latency.

Run through ``scripts/with_ros_env``. For each instance it synthesizes the strategy
with the library, starts ``executor_node`` and ``sim_node`` as processes (lockstep,
evasive target) and watches their status topics from this process. Reported: steps per
second (simulator status arrivals, first to last step), the executor's own decision
time per step (``decide_us`` in its status: evidence paired -> decision made), its time
from the message that completed the pair to the decision (``evidence_us``: the pairing
with its checks for conflicts and strangers, and the decision) and the
round trip seen from outside (simulator status of step k -> executor status of step k,
both received here), as median and p99. Each instance runs twice: alone, and with
``recorder_node`` writing an MCAP bag of every topic; for the recorded run the table
gives the steps missing from the bag on any per-step topic and the time the report
takes on the bag. Writes ``bench/nodes.md``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor

from surveillance_msgs_py import topics
from surveillance_sim.harness.observer import EXECUTOR_TOPICS, RecorderWatch, RunObserver
from surveillance_sim.harness.processes import NodeProcess
from surveillance_sim.recording.bag import read_bag
from surveillance_sim.report.cli import write_report
from surveillance_sim.report.run import load_run
from surveillance_synth.formats.world_file import load_world
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ROOT / "src/surveillance_synth/surveillance_synth/worlds"
#: Per-step topics, each with one message a step at least.
STEP_TOPICS = [t for t in topics.ALL_TOPICS if t not in topics.LATCHED_TOPICS]
#: Seconds a recorder may take to catch up with a finished run.
CATCH_UP = 30.0
INSTANCES = [("paper5x5", "G p5", None), ("case1", "GF p1 & GF goal", "p7")]


def percentile(values: list[float], q: float) -> float:
    """The ``q`` quantile (nearest rank) of ``values``."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def caught_up(watch: RecorderWatch, n: int) -> bool:
    """Whether the recorder's status counts ``n`` messages of every per-step topic."""
    status = watch.latest.get("recorder_node", {})
    return all(int(status.get(f"messages:/{t}", "0")) >= n for t in STEP_TOPICS)


def run(
    world: str, spec: str, partition: str | None, steps: int, run_dir: Path, *, record: bool
) -> dict:
    """One measured run; the row of the table."""
    w = load_world(WORLDS / f"{world}.yaml")
    result = synthesize(
        w.to_game(), parse_spec(spec), w.partitions[partition] if partition else None
    )
    assert result.strategy is not None
    strategy = run_dir / f"{world}-strategy.json"
    result.strategy.write(strategy)
    env = dict(os.environ)
    node = rclpy.create_node(f"bench_{world}")
    spin = SingleThreadedExecutor()
    spin.add_node(node)
    obs = RunObserver(node)
    watch = RecorderWatch(node)
    bag = run_dir / f"{world}-bag"
    procs: list[NodeProcess] = []
    recorder: NodeProcess | None = None
    try:
        if record:
            recorder = NodeProcess(
                "surveillance_sim",
                "recorder_node",
                env=env,
                log_dir=run_dir,
                ros_args=["-p", f"bag:={bag}"],
            )
            procs.append(recorder)
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and not watch.started(["recorder_node"]):
                spin.spin_once(timeout_sec=0.05)
        procs.append(
            NodeProcess(
                "surveillance_synth",
                "executor_node",
                env=env,
                log_dir=run_dir,
                ros_args=["-p", f"strategy:={strategy}"],
            )
        )
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not (
            node.count_publishers(topics.EXECUTOR_STATUS) > 0
            and (not record or watch.hears(["recorder_node"], EXECUTOR_TOPICS))
        ):
            spin.spin_once(timeout_sec=0.05)
        procs.append(
            NodeProcess(
                "surveillance_sim",
                "sim_node",
                env=env,
                log_dir=run_dir,
                ros_args=[
                    "-p",
                    f"world:={WORLDS / f'{world}.yaml'}",
                    "-p",
                    f"max_steps:={steps}",
                    "-p",  # at the end it stays up as long as a recorder may catch up
                    f"linger:={CATCH_UP:g}",
                    "-p",
                    "policy:=evasive",
                    "-p",
                    f"wait_subscribers:={2 if record else 1}",
                    *(["-p", "wait_nodes:=[recorder_node]"] if record else []),
                ],
            )
        )
        deadline = time.monotonic() + 300
        while not (obs.done and steps in obs.executor) and time.monotonic() < deadline:
            spin.spin_once(timeout_sec=0.05)
        ended = time.monotonic()
        if record:
            # a recorder behind the run is given time to catch up: what it still lacks
            # after that is lost, not late
            deadline = ended + CATCH_UP
            while time.monotonic() < deadline and not caught_up(watch, steps + 1):
                spin.spin_once(timeout_sec=0.05)
        behind = time.monotonic() - ended
    finally:
        for p in procs:
            if p.alive:
                p.stop()
        spin.shutdown()
        node.destroy_node()
    decided = [k for k in range(1, steps + 1) if k in obs.executor]
    decide = [int(obs.executor[k]["decide_us"]) / 1000 for k in decided]
    evidence = [int(obs.executor[k].get("evidence_us", 0)) / 1000 for k in decided]
    trip = [
        (obs.executor_arrival[k] - obs.sim_arrival[k]) * 1000
        for k in decided
        if k in obs.sim_arrival
    ]
    span = obs.sim_arrival[steps] - obs.sim_arrival[1]
    missing, report_s, late = "", "", ""
    if record:
        recorded = load_run(read_bag(bag))
        per_topic = [recorded.sim, recorded.executor, recorded.agent, recorded.seen]
        per_topic += [recorded.exact, recorded.abstract, recorded.truth, recorded.waypoint]
        missing = str(max(steps + 1 - len(set(d)) for d in per_topic))
        late = f"{behind:.1f}"
        start = time.monotonic()
        write_report(bag, run_dir / f"{world}-report")
        report_s = f"{time.monotonic() - start:.1f}"
    return {
        "instance": f"{world} `{spec}`",
        "recorder": "MCAP" if record else "none",
        "recorder behind s": late,
        "steps missing from the bag": missing,
        "report s": report_s,
        "strategy nodes": len(result.strategy),
        "steps": steps,
        "steps/s": f"{(steps - 1) / span:.0f}",
        "decide median ms": f"{statistics.median(decide):.2f}",
        "decide p99 ms": f"{percentile(decide, 0.99):.2f}",
        "evidence median ms": f"{statistics.median(evidence):.2f}",
        "evidence p99 ms": f"{percentile(evidence, 0.99):.2f}",
        "round trip median ms": f"{statistics.median(trip):.2f}",
        "round trip p99 ms": f"{percentile(trip, 0.99):.2f}",
    }


def main() -> int:
    """Measure every instance and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "nodes.md")
    args = parser.parse_args()
    run_dir = Path(os.environ.get("SURVEILLANCE_RUN_DIR", ".")).resolve()
    rclpy.init()
    try:
        rows = [
            run(w, s, q, args.steps, run_dir, record=record)
            for w, s, q in INSTANCES
            for record in (False, True)
        ]
    finally:
        rclpy.try_shutdown()
    keys = list(rows[0])
    lines = [
        "# Node benchmark",
        "",
        f"Command: `make bench-nodes` (`scripts/bench_nodes.py --steps {args.steps}`); "
        f"{platform.machine()}, Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}.",
        "",
        "Lockstep over Fast DDS on loopback, evasive target; `decide` is the executor's",
        "own time per step (a complete pair to the decision), `evidence` the same from",
        "the message that completed the pair (the pairing included; not measured before",
        "`evidence_us` existed), `round trip` the simulator's status of step k to the",
        "executor's status of step k as both arrive at the watching process. With the",
        "recorder: how long after the run's last step it had written every per-step",
        "topic's messages (at most 30 s), the largest number of steps any per-step topic",
        "then lacks in the bag, and the time `report` takes on the bag (frames, GIF,",
        "plot, summary).",
        "",
        "| " + " | ".join(keys) + " |",
        "|" + "---|" * len(keys),
        *("| " + " | ".join(str(r[k]) for k in keys) + " |" for r in rows),
        "",
    ]
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
