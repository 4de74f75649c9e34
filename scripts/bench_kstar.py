"""Benchmark of kstar's bracket over time (issue 30; not a test), ours against a revision.

    .venv/bin/python scripts/bench_kstar.py --baseline REV [--maps depot1.yaml,depot1-5m.yaml]
        [--out bench/kstar.md]

Each case runs ``python -m surveillance_synth -v kstar WORLD --json`` with its time limit
and ``--max-memory``, first as this tree's installed command line and then (with
``--baseline``) from a git worktree of REV, back to back. The bracket is followed in the
log as it moves (``K=k: realizable`` lowers the upper end, ``K=k: unrealizable`` raises
the lower one), stamped with the seconds since the process started; the last column is
the answer's JSON (both ends, whether proved) and the peak resident memory of the
process (``/usr/bin/time``). The worlds are the paper's (``worlds/``) and the maps given.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from bench_worktree import baseline_tree  # beside this script

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ROOT / "src" / "surveillance_synth" / "surveillance_synth" / "worlds"
PAPER = ("paper5x5.yaml", "case1.yaml", "case2.yaml", "team_rooms.yaml")
#: A map's time limit (s) and memory bound (MB): the acceptance runs of issue 30.
MAP_LIMITS = {"depot1.yaml": (120, 4000), "depot1-5m.yaml": (600, 8000)}
CHECKED = re.compile(r"K=(\d+): (realizable|unrealizable)")
PEAK = re.compile(r"MAXRSS (\d+)")


def run_kstar(world: Path, limit: float, memory: int, tree: Path | None) -> dict[str, Any]:
    """One kstar run: its bracket history, answer, wall seconds and peak memory (MB)."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree / "src" / "surveillance_synth")
    command = [
        "/usr/bin/time", "-f", "MAXRSS %M", sys.executable, "-m", "surveillance_synth", "-v",
        "kstar", str(world), "--json", "--time-limit", str(limit), "--max-memory", str(memory),
    ]  # fmt: skip
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    history: list[tuple[float, int, int | None]] = []
    peak = [0]
    lo, hi = 1, None

    def follow() -> None:
        nonlocal lo, hi
        assert proc.stderr is not None
        for line in proc.stderr:
            rss = PEAK.search(line)
            if rss is not None:
                peak[0] = int(rss[1]) // 1024
            found = CHECKED.search(line)
            if found is None:
                continue
            k, verdict = int(found[1]), found[2]
            if verdict == "realizable":
                hi = k if hi is None else min(hi, k)
            else:
                lo = max(lo, k + 1)
            history.append((time.perf_counter() - t0, lo, hi))

    reader = threading.Thread(target=follow)
    reader.start()
    assert proc.stdout is not None
    out = proc.stdout.read()  # stderr is the reader's alone
    proc.wait(timeout=limit + 600)
    reader.join()
    wall = time.perf_counter() - t0
    answer = json.loads(out) if out.strip() else {}
    return {"history": history, "answer": answer, "wall": wall, "peak": peak[0]}


def _bracket(lo: int, hi: int | None) -> str:
    return f"{lo}" if hi == lo else f"[{lo}, {'?' if hi is None else hi}]"


def row(name: str, rev: str, run: dict[str, Any]) -> str:
    """One table row: the bracket after each move, the answer, wall time, peak."""
    moves = ", ".join(f"{t:.1f} s: {_bracket(lo, hi)}" for t, lo, hi in run["history"])
    a = run["answer"]
    end = _bracket(a.get("k_lower", 1), a.get("k_upper"))
    proved = "proved" if a.get("proved") else "not proved"
    if a.get("limit"):
        proved += ", limit"
    wall, peak = f"{run['wall']:.1f}", run["peak"]
    return f"| {name} | {rev} | {moves or '-'} | {end} ({proved}) | {wall} | {peak} |"


def main(argv: list[str] | None = None) -> int:
    """Run every case as ours and as the baseline, write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", help="the revision of the 'before' rows (a worktree)")
    parser.add_argument("--maps", default="/work/maps/depot1.yaml,/work/maps/depot1-5m.yaml")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "kstar.md")
    args = parser.parse_args(argv)
    cases = [(WORLDS / name, 120, 4000) for name in PAPER]
    for path in filter(None, args.maps.split(",")):
        limit, memory = MAP_LIMITS.get(Path(path).name, (120, 4000))
        cases.append((Path(path), limit, memory))
    rows = []
    with tempfile.TemporaryDirectory() as tmp, baseline_tree(args.baseline, Path(tmp)) as base:
        for world, limit, memory in cases:
            name = f"{world.name} ({limit:g} s, {memory} MB)"
            rows.append(row(name, "ours", run_kstar(world, limit, memory, None)))
            if base is not None:
                rows.append(row(name, args.baseline, run_kstar(world, limit, memory, base)))
            print(rows[-1], flush=True)
    lines = [
        "# The least K: the bracket over time",
        "",
        f"Measured {time.strftime('%Y-%m-%d')} on {platform.machine()}, Python "
        f"{platform.python_version()}, {len(os.sched_getaffinity(0))} CPUs shared with other "
        f"runs (the machine was loaded), one run each, ours and the baseline back to back: "
        f"`.venv/bin/python scripts/bench_kstar.py {' '.join(sys.argv[1:])}`.",
        "",
        "`kstar WORLD --json` of `G p{K}`; the bracket after each check, at the seconds since "
        "the process started (imports included); the answer's ends, whether both proofs "
        "were checked; wall seconds; peak resident memory (MB).",
        "",
        "| world (limits) | revision | bracket over time | answer | wall s | peak MB |",
        "|---|---|---|---|---|---|",
        *rows,
    ]
    text = "\n".join(lines) + "\n"
    args.out.write_text(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
