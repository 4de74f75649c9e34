"""Start-up of the command line, and spot checks of bench/synth.md, against a revision.

Each command runs as a whole new process, alternating between this tree and the
revision given (``--baseline``, checked out into a temporary git worktree), so the two
sides share the machine's noise. Both sides run from their sources (PYTHONPATH), with
their modules compiled to bytecode first, as an installed package is. Writes
``bench/startup.md``::

    scripts/with_ros_env .venv/bin/python scripts/bench_startup.py --baseline 84a3f5b
"""

from __future__ import annotations

import argparse
import compileall
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_synth import Baseline  # beside this script

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("surveillance_synth", "surveillance_sim", "surveillance_msgs_py")
WORLDS = "src/surveillance_synth/surveillance_synth/worlds"
CASE1 = f"{WORLDS}/case1.yaml"

#: Whole-process commands: name, arguments (a strategy of case 1 p7 is written first).
STARTUP = (
    ("--help", ["--help"]),
    ("solve case 1 p7", ["solve", CASE1, "--partition", "p7", "--strategy-out", "{out}"]),
    ("verify case 1 p7", ["verify", CASE1, "{out}", "--spec", "GF p1 & GF goal"]),
)
#: The floor of a solve's start-up: the interpreter, numpy, numpy and PyYAML.
FLOOR = (
    ("the interpreter", "pass"),
    ("numpy", "import numpy"),
    ("numpy and PyYAML", "import numpy, yaml"),
)
#: bench/synth.md's spot checks: name, solve arguments.
SPOT = (
    ("case1 p7", [CASE1, "--partition", "p7"]),
    ("case1 p12", [CASE1, "--partition", "p12"]),
    ("paper5x5 G p5", [f"{WORLDS}/paper5x5.yaml", "--spec", "G p5"]),
    ("paper5x5 G p2", [f"{WORLDS}/paper5x5.yaml", "--spec", "G p2"]),
    ("paper5x5 GF p2", [f"{WORLDS}/paper5x5.yaml", "--spec", "GF p2"]),
)


def command(tree: Path, args: list[str], scratch: Path) -> tuple[float, str]:
    """Run ``python -m surveillance_synth ARGS`` from ``tree``: its seconds and stdout."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(str(tree / "src" / p) for p in PACKAGES)
    argv = [a.replace("{out}", str(scratch / f"{tree.name}.json")) for a in args]
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "surveillance_synth", *argv],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{tree}: {' '.join(argv)}: exit {proc.returncode}: {proc.stderr}")
    return seconds, proc.stdout


def alternate(trees: list[Path], args: list[str], runs: int, scratch: Path) -> list[list[Any]]:
    """``runs`` rounds, each tree once a round: per tree, its (seconds, stdout) runs."""
    out: list[list[Any]] = [[] for _ in trees]
    for _ in range(runs):
        for i, tree in enumerate(trees):
            if "verify" in args:
                command(tree, STARTUP[1][1], scratch)
            out[i].append(command(tree, args, scratch))
    return out


def cell(values: list[float]) -> str:
    """A median with its range."""
    return f"{statistics.median(values):.3f} s ({min(values):.3f}-{max(values):.3f})"


def main() -> int:
    """Measure and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", required=True, help="revision to compare with")
    parser.add_argument("--runs", type=int, default=11, help="runs a command and side")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "startup.md")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp)
        baseline = Baseline(args.baseline, scratch)  # a git worktree of the revision
        try:
            trees = [baseline.tree, ROOT]
            for tree in trees:
                compileall.compile_dir(tree / "src", quiet=1)
            lines = table(trees, args, scratch)
        finally:
            baseline.close()
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def table(trees: list[Path], args: argparse.Namespace, scratch: Path) -> list[str]:
    """The Markdown of both tables."""
    head = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    how = " ".join(["scripts/with_ros_env", ".venv/bin/python", *sys.argv])
    lines = [
        "# Start-up and spot checks",
        "",
        f"Measured {time.strftime('%Y-%m-%d')} on {os.uname().machine}, {os.cpu_count()} cores, "
        f"Python {sys.version.split()[0]}: `{how}`.",
        f"Whole processes, {args.runs} alternating runs a side; old is `{args.baseline}`, new is "
        f"`{head}` (with the working tree's changes). Median (min-max).",
        "",
        "| command | old | new | ratio of medians |",
        "|---|---|---|---|",
    ]
    for name, argv in STARTUP:
        old, new = ([s for s, _ in runs] for runs in alternate(trees, argv, args.runs, scratch))
        ratio = statistics.median(old) / statistics.median(new)
        lines.append(f"| `{name}` | {cell(old)} | {cell(new)} | {ratio:.2f}x |")
    lines += [
        "",
        "What every solve of a YAML world pays before any of the suite's code runs",
        "(the same on both sides):",
        "",
        "| process | median (min-max) |",
        "|---|---|",
    ]
    for name, code in FLOOR:
        secs = []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], check=True)
            secs.append(time.perf_counter() - t0)
        lines.append(f"| `python -c {code!r}` ({name}) | {cell(secs)} |")
    lines += [
        "",
        "bench/synth.md's spot checks: the solve's own `seconds` (start-up and loading",
        "excluded) and the answer, which must be the same on both sides.",
        "",
        "| instance | answer (realizable, rounds, blocks, states) | old s | new s | ratio |",
        "|---|---|---|---|---|",
    ]
    for name, argv in SPOT:
        sides = alternate(trees, ["solve", *argv, "--json"], args.runs, scratch)
        answers = set()
        secs = []
        for runs in sides:
            js = [json.loads(out) for _, out in runs]
            answers |= {
                (j["realizable"], j["iterations"], j["partition_size"],
                 j["abstract_game"]["belief_states"])
                for j in js
            }  # fmt: skip
            secs.append([j["seconds"] for j in js])
        if len(answers) != 1:
            raise SystemExit(f"{name}: the answers differ: {answers}")
        old, new = (statistics.median(s) for s in secs)
        lines.append(f"| {name} | {answers.pop()} | {old:.3f} | {new:.3f} | {old / new:.2f}x |")
    return lines


if __name__ == "__main__":
    sys.exit(main())
