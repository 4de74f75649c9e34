"""The executor on time (``clock:=time``): CPU, decision latency and setpoint jitter.

Run through ``scripts/with_ros_env``::

    scripts/with_ros_env .venv/bin/python scripts/bench_realtime.py --seconds 60

Starts ``executor_node`` as a process on the paper's 5x5 world (the target allowed to
stay, ``G p5``) with ``setpoint_rate_hz:=20``, against a wall-clock drone in this process
(:mod:`surveillance_sim.harness.drone`: Odometry at 50 Hz, a detector at 10 Hz that is
silent when it sees nothing, 1 m/s flight). Reported: the executor's CPU share (its
user and system time over the wall time, from ``/proc``), the decision latency from the
event that decides a step (the first sighting after an arrival, else the arrival plus
``detection_timeout``, as the drone sees them, to within one pose period) to the new
goal heard here, as median and p99, the executor's
own ``decide_us``, and the setpoint stream's rate and jitter (intervals between goals
heard here). Writes ``bench/realtime.md``.
"""

from __future__ import annotations

import argparse
import itertools
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.status import from_status
from surveillance_sim.harness.drone import Drone, Flight
from surveillance_sim.harness.processes import NodeProcess
from surveillance_synth.formats.world_file import load_world
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize

ROOT = Path(__file__).resolve().parents[1]
WORLD = ROOT / "src/surveillance_synth/surveillance_synth/worlds/paper5x5.yaml"
TIMEOUT = 0.3
RATE = 20.0
POSE_PERIOD = 1 / 50


def cpu_seconds(pid: int) -> float:
    """User plus system CPU seconds of process ``pid`` (``/proc/PID/stat``)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def quantiles(values: list[float]) -> tuple[float, float]:
    """Median and p99 of ``values``."""
    ordered = sorted(values)
    return statistics.median(ordered), ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]


def latencies(drone: Drone) -> list[float]:
    """Seconds from each step's deciding event to the next new goal heard here."""
    out = []
    changes = []  # times a goal with a new position was heard
    last = None
    for t, g in drone.goals:
        where = (g.pose.position.x, g.pose.position.y)
        if where != last:
            changes.append(t)
            last = where
    for arrived in drone.arrivals:
        seen = [s for s in drone.sightings if arrived <= s <= arrived + TIMEOUT]
        event = seen[0] if seen else arrived + TIMEOUT
        # the executor hears the arrival on a pose message: up to one pose period apart
        after = [c for c in changes if c >= event - POSE_PERIOD]
        if after:
            out.append(max(0.0, after[0] - event))
    return out


def main() -> int:
    """Run the benchmark; write ``bench/realtime.md``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--out", type=Path, default=ROOT / "bench/realtime.md")
    args = parser.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="bench_realtime_"))
    world_path = scratch / "paper5x5_stay.yaml"
    text = WORLD.read_text()
    world_path.write_text(
        text.replace("target: {speed: 1, may_stay: false}", "target: {speed: 1, may_stay: true}")
    )
    world = load_world(world_path)
    result = synthesize(world.to_game(), parse_spec("G p5"))
    assert result.strategy is not None
    strategy = scratch / "p5.json"
    result.strategy.write(strategy)
    rclpy.init()
    node = rclpy.create_node("bench_drone")
    spin = SingleThreadedExecutor()
    spin.add_node(node)
    statuses: list[DiagnosticStatus] = []
    node.create_subscription(DiagnosticStatus, topics.EXECUTOR_STATUS, statuses.append, qos.STEP)
    drone = Drone(node, world, Flight(pose_rate_hz=50.0, detection_rate_hz=10.0, speed=1.0))
    executor = NodeProcess(
        "surveillance_synth",
        "executor_node",
        env=dict(os.environ),
        log_dir=scratch,
        ros_args=[
            "-p", f"strategy:={strategy}", "-p", f"world:={world_path}", "-p", "clock:=time",
            "-p", "pose_type:=odometry", "-p", f"detection_timeout:={TIMEOUT}",
            "-p", f"setpoint_rate_hz:={RATE}", "-p", "altitude:=2.0",
            "-p", "sources:=[bench_drone]",
        ],
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not statuses and time.monotonic() < deadline:
            spin.spin_once(timeout_sec=0.05)
        if not statuses:
            raise SystemExit(f"no decision within 60 s:\n{executor.output()[-2000:]}")
        cpu0, wall0, goals0 = cpu_seconds(executor.popen.pid), time.monotonic(), len(drone.goals)
        end = wall0 + args.seconds
        while time.monotonic() < end:
            spin.spin_once(timeout_sec=0.01)
        cpu = cpu_seconds(executor.popen.pid) - cpu0
        wall = time.monotonic() - wall0
    finally:
        executor.stop()
        node.destroy_node()
        rclpy.shutdown()
    heard = [t for t, _ in drone.goals[goals0:]]
    gaps = [b - a for a, b in itertools.pairwise(heard)]
    lat = latencies(drone)
    decide = [int(from_status(s)["decide_us"]) / 1000 for s in statuses]
    values = [from_status(s) for s in statuses]
    faults = sum(int(v) for k, v in values[-1].items() if k.startswith("fault:"))
    lat_med, lat_p99 = quantiles(lat)
    dec_med, dec_p99 = quantiles(decide)
    gap_med, gap_p99 = quantiles(gaps)
    rate = (len(heard) - 1) / (heard[-1] - heard[0])
    sd = statistics.pstdev(gaps)
    rows = [
        ("executor CPU share", f"{100 * cpu / wall:.1f} % of one core"),
        ("decisions", f"{len(statuses)} ({len(statuses) / wall:.2f} a second), faults {faults}"),
        (
            "decision latency, event to goal heard",
            f"median {1000 * lat_med:.1f} ms, p99 {1000 * lat_p99:.1f} ms ({len(lat)} steps)",
        ),
        (
            "`decide_us` (an arrival or sighting to its goal decided)",
            f"median {dec_med:.2f} ms, p99 {dec_p99:.2f} ms",
        ),
        ("setpoint stream", f"{rate:.2f} Hz (asked {RATE:g} Hz)"),
        (
            "setpoint interval",
            f"median {1000 * gap_med:.1f} ms, p99 {1000 * gap_p99:.1f} ms, "
            f"max {1000 * max(gaps):.1f} ms, sd {1000 * sd:.1f} ms",
        ),
    ]
    table = "\n".join(f"| {k} | {v} |" for k, v in rows)
    args.out.write_text(
        "# The executor on time\n\n"
        f"Measured {time.strftime('%Y-%m-%d')} on {platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}: `scripts/with_ros_env .venv/bin/python "
        f"scripts/bench_realtime.py --seconds {args.seconds:g}`.\n\n"
        "The paper's 5x5 world (target may stay), `G p5`, the executor with `clock:=time`, "
        f"`detection_timeout:={TIMEOUT}`, `setpoint_rate_hz:={RATE:g}`, against a wall-clock "
        "drone in the benchmark's process: Odometry at 50 Hz, detections at 10 Hz (silent "
        f"when nothing is seen), 1 m/s. {wall:.0f} s measured.\n\n"
        "| figure | value |\n|---|---|\n" + table + "\n"
    )
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
