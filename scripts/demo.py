"""``make demo``: what the project can demonstrate so far, headless, exit 0 on success.

Run through ``scripts/with_ros_env`` (loopback DDS, own domain, logs in the run folder).
Starts the simulator and the executor as separate node processes from their installed
executables, follows the executor's status over DDS for a number of steps, stops both
with SIGINT and prints a summary.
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
from surveillance_sim.processes import NodeProcess


def main() -> int:
    """Run the demonstration; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=50, help="simulator steps to follow")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds before giving up")
    args = parser.parse_args()
    run_dir = Path(os.environ.get("SURVEILLANCE_RUN_DIR", "."))
    env = dict(os.environ)
    print(f"run folder {run_dir}, ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID')}, loopback only")

    rclpy.init()
    node = rclpy.create_node("demo_observer")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    statuses: list[dict[str, str]] = []
    node.create_subscription(
        DiagnosticStatus,
        topics.EXECUTOR_STATUS,
        lambda m: statuses.append(from_status(m)),
        qos.STEP,
    )
    procs = [
        NodeProcess(
            "surveillance_sim",
            "sim_node",
            env=env,
            log_dir=run_dir,
            ros_args=["-p", "rate_hz:=50.0", "-p", f"max_steps:={args.steps}"],
        ),
        NodeProcess("surveillance_synth", "executor_node", env=env, log_dir=run_dir),
    ]
    started = time.monotonic()
    ok = False
    try:
        deadline = started + args.timeout
        while time.monotonic() < deadline and all(p.alive for p in procs):
            executor.spin_once(timeout_sec=0.05)
            if statuses and int(statuses[-1]["sim_step"]) >= args.steps:
                ok = True
                break
    finally:
        codes = [p.stop() for p in procs]
        node.destroy_node()
        rclpy.try_shutdown()
    seconds = time.monotonic() - started
    last = statuses[-1] if statuses else {}
    print(
        f"steps followed: {last.get('sim_step', 0)} of {args.steps}; "
        f"executor statuses received: {len(statuses)}; faults: {last.get('faults', '-')}; "
        f"{seconds:.2f} s"
    )
    for proc, code in zip(procs, codes, strict=True):
        print(f"{proc.name}: exit {code} (log {proc.output_path})")
    if not ok or any(codes):
        print("demo FAILED", file=sys.stderr)
        return 1
    print("demo OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
