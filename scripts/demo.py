"""``make demo``: synthesize the paper's case 1 and run it over DDS, headless.

Run through ``scripts/with_ros_env`` (loopback DDS, own domain, logs in the run folder).
0. ``recorder_node`` (a process) records every topic of the suite into an MCAP bag.
1. ``synthesis_node`` (a process) solves case 1 (Section VI-A: 10x15, agent speed 3,
   range 5) for ``GF p1 & GF goal`` from the 7-block partition and writes the strategy.
2. ``sim_node`` and ``executor_node`` (two processes) run it in lockstep for 300 steps
   against the evasive target; this script watches their topics.
3. It prints a summary: steps, largest exact and abstract belief, goal visits, faults,
   and whether the spec held, stops the recorder and turns the bag into a report
   (frames, GIF, belief plot, summary). Exit status 0 when the spec held.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.status import from_status
from surveillance_sim.harness.observer import EXECUTOR_TOPICS, RecorderWatch, RunObserver
from surveillance_sim.harness.processes import NodeProcess
from surveillance_sim.report.cli import write_report

WORLD = Path(__file__).resolve().parents[1] / "src/surveillance_synth/surveillance_synth/worlds"


def spin_until(executor: SingleThreadedExecutor, done: object, timeout: float, procs: list) -> bool:
    """Spin until ``done()`` or ``timeout``; False if it timed out or a node failed."""
    deadline = time.monotonic() + timeout
    while not done():  # type: ignore[operator]
        if time.monotonic() > deadline or any(p.failed for p in procs):
            return False
        executor.spin_once(timeout_sec=0.05)
    return True


def main() -> int:
    """Run the demonstration; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="simulator steps")
    parser.add_argument("--policy", default="evasive", help="target policy")
    parser.add_argument("--seed", type=int, default=1, help="target policy seed")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds before giving up")
    args = parser.parse_args()
    run_dir = Path(os.environ.get("SURVEILLANCE_RUN_DIR", ".")).resolve()
    env = dict(os.environ)
    world = WORLD / "case1.yaml"
    strategy = run_dir / "case1-strategy.json"
    print(f"run folder {run_dir}, ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID')}, loopback only")

    rclpy.init()
    node = rclpy.create_node("demo_observer")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    summaries: list[dict[str, str]] = []
    node.create_subscription(
        DiagnosticStatus,
        topics.SYNTHESIS_SUMMARY,
        lambda m: summaries.append(from_status(m)),
        qos.LATCHED,
    )
    procs: list[NodeProcess] = []

    def launch(package: str, name: str, ros_args: list[str]) -> NodeProcess:
        proc = NodeProcess(package, name, env=env, log_dir=run_dir, ros_args=ros_args)
        procs.append(proc)
        return proc

    bag = run_dir / "demo-bag"
    watch = RecorderWatch(node)
    try:
        recorder = launch("surveillance_sim", "recorder_node", ["-p", f"bag:={bag}"])
        spin_until(executor, lambda: watch.started(["recorder_node"]), 30.0, [recorder])
        synth = launch(
            "surveillance_synth",
            "synthesis_node",
            [
                "-p", f"game:={world}",
                "-p", "spec:=GF p1 & GF goal",
                "-p", "partition:=p7",
                "-p", f"strategy_out:={strategy}",
                "-p", "linger:=10.0",
                "-p", "wait_subscribers:=2",  # this script and the recorder
            ],
        )  # fmt: skip
        spin_until(executor, lambda: bool(summaries) or not synth.alive, 120.0, [])
        status = synth.popen.wait(60)
        if status != 0 or not summaries:
            print(f"synthesis FAILED (exit {status}):\n{synth.output()[-2000:]}", file=sys.stderr)
            return 1
        s = summaries[-1]
        print(
            f"synthesis: {s['spec']} {s['answer']} on case 1 from p7 in {s['seconds']} s, "
            f"{s['partition_size']} blocks, {s['abstract_states']} abstract states, "
            f"{s['strategy_nodes']} strategy nodes -> {strategy}"
        )
        observer = RunObserver(node)
        ex_node = launch("surveillance_synth", "executor_node", ["-p", f"strategy:={strategy}"])
        spin_until(
            executor, lambda: node.count_publishers(topics.EXECUTOR_STATUS) > 0, 30.0, [ex_node]
        )
        # the recorder must have discovered the executor, or it misses the first steps
        spin_until(executor, lambda: watch.hears(["recorder_node"], EXECUTOR_TOPICS), 60.0, procs)
        sim = launch(
            "surveillance_sim",
            "sim_node",
            [
                "-p", f"world:={world}",
                "-p", f"policy:={args.policy}",
                "-p", f"seed:={args.seed}",
                "-p", f"max_steps:={args.steps}",
                "-p", "wait_subscribers:=2",
                "-p", "wait_nodes:=[recorder_node]",
            ],
        )  # fmt: skip
        start = time.monotonic()
        finished = spin_until(
            executor,
            lambda: observer.done and args.steps in observer.executor,
            args.timeout,
            [ex_node, sim],
        )
        seconds = time.monotonic() - start
        if not finished:
            print("demo FAILED: the run did not finish", file=sys.stderr)
            for p in procs:
                print(f"--- {p.name}\n{p.output()[-2000:]}", file=sys.stderr)
            return 1
        summary = observer.summary()
        print(
            f"run: {summary['steps']} lockstep steps against the {args.policy} target "
            f"(seed {args.seed}) in {seconds:.1f} s over DDS"
        )
        for key, value in summary.items():
            print(f"  {key}: {value}")
        spin_until(executor, lambda: False, 0.3, [])
        if recorder.stop() != 0:
            print(f"recorder FAILED:\n{recorder.output()[-2000:]}", file=sys.stderr)
            return 1
        start = time.monotonic()
        files = write_report(bag, run_dir / "demo-report")
        print(
            f"bag: {bag} ({sum(files.summary['messages'].values())} messages); report in "
            f"{time.monotonic() - start:.1f} s: {len(files.frames)} frames in "
            f"{files.frames[0].parent}, {files.gif}, {files.plot}, {files.summary_text}"
        )
        return 0 if summary["spec_held"] and summary["faults"] == 0 else 1
    finally:
        for p in procs:
            if p.alive:
                p.stop()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
