"""``make demo``: what the project can demonstrate so far, headless, exit 0 on success.

Run through ``scripts/with_ros_env`` (loopback DDS, own domain, logs in the run folder).
Solves the paper's 5x5 specs (``G p5``, ``G p2``, ``GF p2``) and verifies the
strategies; then starts the simulator and the executor as separate node processes from
their installed executables, follows the executor's status over DDS for a number of
steps, stops both with SIGINT and prints a summary.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.status import from_status
from surveillance_sim.processes import NodeProcess

_SHARED = Path(__file__).resolve().parents[2] / "shared" / "examples"
EXAMPLES = _SHARED if _SHARED.is_dir() else Path(__file__).resolve().parents[1] / "test" / "data"
PAPER5X5 = EXAMPLES / "paper5x5.json"
PAPER_CLAIMS = {"G p5": True, "G p2": False, "GF p2": True}


def synthesis_demo(run_dir: Path) -> bool:
    """Solve the paper's 5x5 specs with the command line and verify each strategy."""
    ok = True
    for spec, claim in PAPER_CLAIMS.items():
        out = run_dir / f"strategy-{spec.replace(' ', '_')}.json"
        solve = subprocess.run(
            [
                sys.executable,
                "-m",
                "surveillance_synth",
                "solve",
                str(PAPER5X5),
                "--spec",
                spec,
                "--json",
                "--strategy-out",
                str(out),
            ],
            capture_output=True,
            text=True,
            check=False,
        )
        if solve.returncode != 0:
            print(f"solve {spec!r} failed: {solve.stderr.strip()}")
            return False
        answer = json.loads(solve.stdout)
        verdict = "-"
        if answer["realizable"]:
            check = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "surveillance_synth",
                    "verify",
                    str(PAPER5X5),
                    str(out),
                    "--spec",
                    spec,
                ],
                capture_output=True,
                text=True,
                check=False,
            )
            verdict = "verified" if check.returncode == 0 else "NOT VERIFIED"
            ok &= check.returncode == 0
        ok &= answer["realizable"] is claim
        print(
            f"paper 5x5 {spec:6}: realizable={answer['realizable']} (paper: {claim}), "
            f"{answer['iterations']} refinements, {answer['partition_size']} blocks, "
            f"{answer['seconds']:.3f} s, strategy {verdict}"
        )
    return ok


def main() -> int:
    """Run the demonstration; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=50, help="simulator steps to follow")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds before giving up")
    args = parser.parse_args()
    run_dir = Path(os.environ.get("SURVEILLANCE_RUN_DIR", "."))
    env = dict(os.environ)
    print(f"run folder {run_dir}, ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID')}, loopback only")
    if not synthesis_demo(run_dir):
        print("demo FAILED (synthesis)", file=sys.stderr)
        return 1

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
