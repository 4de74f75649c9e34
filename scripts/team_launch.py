"""Start a team from one world: every region's strategy, the team simulator, N executors.

Run through ``scripts/with_ros_env`` (loopback DDS, its own domain):

    scripts/with_ros_env .venv/bin/python scripts/team_launch.py WORLD [--count N]
        [--steps 200] [--on-time SECONDS] [--policy evasive] [--seed 0]
        [--time-limit 60] [--jobs N] [--record BAG] [--out DIR]

1. ``regions WORLD --kstar`` (with ``--count N`` when the world names no regions):
   every region's least K, both proofs checked, the strategies in ``DIR/proofs``, and
   the world with its regions in ``DIR/world.yaml``; ``--jobs N`` solves in at most N
   processes (default: one a CPU this process may use);
2. ``team_sim_node`` and one ``executor_node`` a region (namespace ``drone_<region>``,
   every other drone its peer), as processes from the installed executables;
   With ``--on-time S`` the simulator flies the team in continuous time for S simulated
   seconds (3x real time, the target at 0.2 m/s) and each executor runs on its clock
   (``clock:=time``; the world's target must be allowed to stay); with ``--record BAG``
   the project's recorder records every topic of the team
   (:func:`surveillance_msgs_py.topics.team_topics`) into the new bag ``BAG``, the
   simulator held until the recorder has discovered every executor's topics, so that
   ``report BAG`` sums up the team;
3. waits for ``--steps`` steps (or the S seconds), then prints each drone's region, K,
   decisions with the guarantee claimed, and the evidence it took from its peers. Exit
   0 when every decision of every drone claimed its guarantee.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.status import from_status
from surveillance_sim.harness.observer import RecorderWatch
from surveillance_sim.harness.processes import NodeProcess
from surveillance_sim.harness.team import on_time_params, start_team, team_nodes


def solve_regions(args: argparse.Namespace, out: Path) -> dict[str, dict[str, object]]:
    """``regions --kstar`` into ``out``: each region's answer by name."""
    proofs = out / "proofs"
    proofs.mkdir(parents=True, exist_ok=True)
    command = [sys.executable, "-m", "surveillance_synth", "regions", str(args.world)]
    if args.count:
        command += ["--count", str(args.count)]
    command += ["-o", str(out / "world.yaml"), "--kstar", "--json", "--proof-dir", str(proofs)]
    command += ["--time-limit", f"{args.time_limit:g}"]
    if args.jobs is not None:
        command += ["--jobs", str(args.jobs)]
    proc = subprocess.run(command, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
        raise SystemExit(proc.returncode)
    return {r["region"]: r for r in json.loads(proc.stdout)["regions"]}


def parse_args() -> argparse.Namespace:
    """The script's arguments (one line and exit 2 for a bad one, as argparse does)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("world", type=Path)
    parser.add_argument("--count", type=int, help="propose this many regions")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--policy", default="evasive", choices=["random", "evasive"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--on-time", type=float, metavar="SECONDS", help="continuous time")
    parser.add_argument("--time-limit", type=float, default=60.0, help="seconds a region")
    parser.add_argument("--jobs", type=int, help="solving processes at most (default: one a CPU)")
    parser.add_argument(
        "--record", type=Path, metavar="BAG", help="record the team's topics into this new bag"
    )
    parser.add_argument("--out", type=Path, default=Path("team_run"))
    args = parser.parse_args()
    if args.jobs is not None and args.jobs < 1:
        parser.error(f"--jobs: expected a positive number of processes, got {args.jobs}")
    if args.record is not None and os.path.lexists(args.record):
        parser.error(f"--record: {args.record} exists already (give a new bag's folder)")
    return args


def main() -> int:
    """Solve, start and watch the team; return the exit status."""
    args = parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.record is not None:
        args.record.parent.mkdir(parents=True, exist_ok=True)
    regions = solve_regions(args, args.out)
    strategies = {name: Path(str(r["strategy"]["file"])) for name, r in regions.items()}  # type: ignore[index]
    env = dict(os.environ)
    print(f"{len(strategies)} drones, ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID')}, loopback only")
    rclpy.init()
    node = rclpy.create_node("team_launch")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    status: dict[str, list[DiagnosticStatus]] = {n: [] for n in strategies}
    for name in strategies:
        node.create_subscription(
            DiagnosticStatus,
            f"/drone_{name}/{topics.EXECUTOR_STATUS}",
            status[name].append,
            qos.STEP,
        )
    sim: list[DiagnosticStatus] = []
    node.create_subscription(DiagnosticStatus, f"/{topics.SIM_STATUS}", sim.append, qos.STEP)
    try:
        if not run_team(args, strategies, env, Listener(executor, sim, RecorderWatch(node))):
            return 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return report_drones(regions, status)


@dataclass
class Listener:
    """What this script hears of the run: the simulator's statuses, the recorder's."""

    executor: SingleThreadedExecutor
    sim: list[DiagnosticStatus]
    watch: RecorderWatch

    def spin_until(
        self, done: Callable[[], bool], deadline: float, failed: Callable[[], bool]
    ) -> bool:
        """Spin until ``done()``; False at ``deadline`` or once ``failed()``."""
        while not done():
            if time.monotonic() > deadline or failed():
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True


def run_team(
    args: argparse.Namespace, strategies: dict[str, Path], env: dict[str, str], hear: Listener
) -> bool:
    """Start the team (and its recorder), wait for the run's end, stop it.

    False when the team did not finish (or the recorder did not discover the drones).
    """
    subscribers = 1 if args.record is None else 2  # this script, and the recorder
    params = [f"max_steps:={args.steps}", f"wait_subscribers:={subscribers}"]
    params += [f"policy:={args.policy}", f"seed:={args.seed}"]
    executor_params: list[str] = []
    if args.on_time:
        sim_params, executor_params = on_time_params()
        params += [*sim_params, f"duration:={args.on_time:g}"]
    world = args.out / "world.yaml"
    nodes = team_nodes(world, strategies, sim_params=params, executor_params=executor_params)

    def launch(package: str, name: str, ros_args: list[str]) -> NodeProcess:
        return NodeProcess(package, name, env=env, log_dir=args.out, ros_args=ros_args)

    drones = [f"drone_{name}" for name in strategies]
    recorder = None if args.record is None else team_recorder(launch, args.record, drones)
    procs = start_team(nodes[1:], launch)  # the executors, then (heard) the simulator
    deadline = time.monotonic() + 60 + (args.on_time or args.steps)
    try:
        if recorder is not None:
            published = [f"{d}/{t}" for d in drones for t in RECORDER_HEARS]
            if not hear.spin_until(
                lambda: hear.watch.hears(["recorder_node"], published),
                time.monotonic() + 60,
                lambda: recorder.failed or any(p.failed for p in procs),
            ):
                print("the recorder did not discover every drone (see its log in --out)")
                return False
        procs = [*start_team(nodes[:1], launch), *procs]
        if not hear.spin_until(
            lambda: any(from_status(m).get("done") == "True" for m in hear.sim),
            deadline,
            lambda: any(p.failed for p in procs),
        ):
            print("the team did not finish its steps (see the node logs in --out)")
            return False
        hear.spin_until(lambda: False, time.monotonic() + 5, lambda: False)
    finally:
        for p in procs:
            p.stop()
        if recorder is not None:
            recorder.stop()  # last: it takes what is still on its way, closes the bag
            print(f"recorded the team into {args.record} (report {args.record})")
    return True


#: The executors' topics the recorder must have discovered before the simulator starts.
RECORDER_HEARS = (topics.WAYPOINT, topics.EXECUTOR_STATUS, topics.BELIEF_EXACT)


def team_recorder(launch: Callable[..., NodeProcess], bag: Path, drones: list[str]) -> NodeProcess:
    """The project's recorder of every topic of the team into the new bag ``bag``."""
    recorded = topics.team_topics(drones)
    ros_args = ["-p", f"bag:={bag}", "-p", "topics:=[" + ", ".join(recorded) + "]"]
    return launch("surveillance_sim", "recorder_node", ros_args=ros_args)


def report_drones(
    regions: dict[str, dict[str, object]], status: dict[str, list[DiagnosticStatus]]
) -> int:
    """Print each drone's region, K and guarantee; 0 when every decision claimed it."""
    held = True
    for name, r in regions.items():
        values = [from_status(m) for m in status[name]]
        claimed = sum(v["guarantee"] == "True" for v in values)
        shared = values[-1].get("info:peer_narrowed", "0") if values else "0"
        print(
            f"drone_{name}: region {name} ({r['cells']} cells), G p{r['k_star']}, "
            f"{claimed} of {len(values)} decisions with the guarantee, "
            f"peers' evidence narrowed its belief {shared} times"
        )
        held = held and bool(values) and claimed == len(values)
    return 0 if held else 1


if __name__ == "__main__":
    sys.exit(main())
