#!/usr/bin/env python3
"""Regions on a Dask cluster: 1 worker against 2, and the per-task overhead (bench/cluster.md).

    .venv/bin/python scripts/bench_cluster.py --world /work/maps/depot1.yaml \\
        --counts 2,3,4 --time-limit 60 --max-memory 3000 --sizes 4,8,16

0. With ``--baseline TREE`` (a checkout of the revision before, its source run from
   there): ``regions WORLD --count N --kstar --jobs 2`` of that tree (its process pool)
   and of this one (the default local cluster), back to back, the order alternating.
1. ``regions WORLD --count N --kstar --json --scheduler ADDRESS`` on a cluster this script
   starts (``dask scheduler`` and ``dask worker`` on 127.0.0.1, one thread a worker) with
   one worker and with two, the two runs of each N back to back (the order alternating);
   the bounds of both must agree.
2. The per-task overhead against region size: for the regions of ``--count`` S in
   ``--sizes``, each region's least K called in this process (:func:`region_answer`)
   and as a task on a one-worker cluster (submit, run, result back), alternating, and
   the check of its proofs again here (:func:`prove_again`, what a cluster answer adds);
   the numba loops are compiled in both processes before anything is measured.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import pickle
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from distributed import Client

from surveillance_synth.check.composition import (
    RegionTask,
    region_answer,
    region_games,
    region_task,
)
from surveillance_synth.check.parallel_kstar import prove_again
from surveillance_synth.formats.inputs import load_world_or_map
from surveillance_synth.model.region import propose_regions

ROOT = Path(__file__).resolve().parents[1]
#: the workers as README starts them: Dask's profiler off
WORKER_ENV = {**os.environ, "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False"}
BIN = Path(sys.executable).parent


@contextlib.contextmanager
def cluster(workers: int, folder: Path) -> Iterator[str]:
    """A scheduler and ``workers`` one-thread workers on 127.0.0.1; its address."""
    address_file = folder / f"scheduler-{workers}.json"
    procs = [
        subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(address_file)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
    ]  # fmt: skip
    try:
        while not address_file.exists() or not address_file.read_text().strip():
            time.sleep(0.1)
        address = json.loads(address_file.read_text())["address"]
        for _ in range(workers):
            procs.append(
                subprocess.Popen(
                    [str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-nanny",
                     "--host", "127.0.0.1", "--no-dashboard", "--memory-limit", "0",
                     "--local-directory", str(folder)],
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=WORKER_ENV,
                )
            )  # fmt: skip
        with Client(address, timeout=120, set_as_default=False) as client:
            client.wait_for_workers(workers, timeout=300)
        yield address
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()
        address_file.unlink(missing_ok=True)


def timed_regions(
    args: argparse.Namespace, count: int, how: list[str], env: dict[str, str] | None = None
) -> dict[str, Any]:
    """One ``regions WORLD --count N --kstar --json`` run with ``how``: answer and wall s."""
    command = [
        sys.executable, "-m", "surveillance_synth", "regions", str(args.world), "--count",
        str(count), "--kstar", "--json", "--time-limit", str(args.time_limit),
        "--max-memory", str(args.max_memory), *how,
    ]  # fmt: skip
    t0 = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, check=False, env=env)
    wall = time.perf_counter() - t0
    if done.returncode not in (0, 3):
        raise SystemExit(f"regions failed ({done.returncode}): {done.stderr.strip()}")
    answer: dict[str, Any] = json.loads(done.stdout)
    answer["wall"] = wall
    return answer


def regions_run(args: argparse.Namespace, count: int, address: str) -> dict[str, Any]:
    """One ``regions --kstar`` run on the cluster at ``address``."""
    return timed_regions(args, count, ["--scheduler", address])


def local_run(args: argparse.Namespace, count: int, tree: Path | None) -> dict[str, Any]:
    """``regions --count N --kstar --jobs 2`` here (``tree`` None) or of another tree's source."""
    env = dict(os.environ)
    if tree is not None:
        src = tree / "src"
        env["PYTHONPATH"] = f"{src / 'surveillance_synth'}:{src / 'surveillance_msgs_py'}"
    return timed_regions(args, count, ["--jobs", "2"], env)


def bound_text(answer: dict[str, Any]) -> str:
    """Each region's K (or bracket) and the team's bound."""
    ks = []
    for r in answer["regions"]:
        k = r["k_star"] if r["k_star"] is not None else f"[{r['k_lower']}, {r['k_upper']}]"
        ks.append(f"{r['region']}: {k}")
    return f"{'; '.join(ks)} -> {answer['team_bound']}"


def pair_row(count: int, first: dict[str, Any], second: dict[str, Any]) -> str:
    """A table row of two runs of the same cut: their answers, wall s and ratio."""
    same = bound_text(first) == bound_text(second)
    return (
        f"| {count} | {bound_text(second)} | {first['wall']:.1f} | {second['wall']:.1f} | "
        f"{first['wall'] / second['wall']:.2f}x | {'yes' if same else 'NO'} |"
    )


def paired_table(
    args: argparse.Namespace, names: tuple[str, str], run: Any, runners: tuple[Any, Any]
) -> list[str]:
    """Each cut run both ways back to back (the order alternating), a row each."""
    rows = [
        f"| regions | each region's K -> team bound | {names[0]} s | {names[1]} s | ratio "
        "| same answer |",
        "|---|---|---|---|---|---|",
    ]
    for i, count in enumerate(args.counts):
        order = (0, 1) if i % 2 == 0 else (1, 0)
        got = {j: run(args, count, runners[j]) for j in order}
        rows.append(pair_row(count, got[0], got[1]))
        print(rows[-1], flush=True)
    return rows


def baseline_table(args: argparse.Namespace) -> list[str]:
    """Part 0: the default (a local cluster of --jobs 2) against the baseline's processes."""
    return paired_table(args, ("baseline", "local cluster"), local_run, (args.baseline, None))


def workers_table(args: argparse.Namespace, folder: Path) -> list[str]:
    """Part 1: the depot regions on one worker and on two."""
    with cluster(1, folder) as one, cluster(2, folder) as two:
        return paired_table(args, ("1 worker", "2 workers"), regions_run, (one, two))


def overhead_table(args: argparse.Namespace, folder: Path) -> list[str]:
    """Part 2: one region in process against the same region as a task."""
    world = load_world_or_map(args.world, None)
    memory = int(args.max_memory * 2**20)
    rows = [
        "| regions | region | cells | K | in process s | as a task s | overhead s "
        "| proved again here s | task KB | answer KB |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    with cluster(1, folder) as address, Client(address, set_as_default=False) as client:
        warm = region_games(world, propose_regions(world.grid, max(args.sizes) * 2, 0))[0]
        warm_task = RegionTask(warm, "G p{K}", args.time_limit, None, memory, None)
        region_answer(warm_task)  # the numba loops compiled here and there
        client.submit(region_task, warm_task, pure=False).result()
        t0 = time.perf_counter()
        client.submit(abs, -1, pure=False).result()
        empty = time.perf_counter() - t0
        for size in args.sizes:
            games = region_games(world, propose_regions(world.grid, size, 0))
            for j, rg in enumerate(games[: args.per_size]):
                task = RegionTask(rg, "G p{K}", args.time_limit, None, memory, None)
                times: dict[str, float] = {"here": float("inf"), "task": float("inf")}
                for rep in range(args.repeat):  # the least of the repeats, order alternating
                    for where in ("here", "task") if (j + rep) % 2 == 0 else ("task", "here"):
                        t0 = time.perf_counter()
                        if where == "here":
                            answer = region_answer(task)
                        else:
                            answer = client.submit(region_task, task, pure=False).result()
                        times[where] = min(times[where], time.perf_counter() - t0)
                t0 = time.perf_counter()
                prove_again(rg.game, answer)
                again = time.perf_counter() - t0
                k = (
                    answer.k_star
                    if answer.k_star is not None
                    else f"[{answer.k_lower}, {answer.k_upper}]"
                )
                kb = [len(pickle.dumps(x)) // 1024 for x in (task, answer)]
                rows.append(
                    f"| {size} | {rg.name} | {len(rg.cells)} | {k} | {times['here']:.3f} | "
                    f"{times['task']:.3f} | {times['task'] - times['here']:+.3f} | {again:.3f} | "
                    f"{kb[0]} | {kb[1]} |"
                )
                print(rows[-1], flush=True)
    rows.append("")
    rows.append(f"An empty task's round trip on that cluster: {empty * 1000:.1f} ms.")
    return rows


def main() -> int:
    """Measure both parts and print their tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", type=Path, required=True)
    parser.add_argument("--counts", default="2,3,4")
    parser.add_argument("--sizes", default="4,8,16", help="region counts of the overhead part")
    parser.add_argument("--per-size", type=int, default=3, help="regions measured per count")
    parser.add_argument("--repeat", type=int, default=3, help="overhead runs a region (least)")
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--max-memory", type=float, default=3000.0)
    parser.add_argument("--skip-workers", action="store_true", help="only the overhead part")
    parser.add_argument(
        "--baseline", type=Path, help="a tree of the revision before (its source is run)"
    )
    parser.add_argument("--only-baseline", action="store_true", help="only that comparison")
    args = parser.parse_args()
    args.counts = [int(c) for c in args.counts.split(",")]
    args.sizes = [int(c) for c in args.sizes.split(",")]
    print(f"{platform.machine()}, Python {platform.python_version()}, {os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if args.baseline is not None:
            print("\n".join(baseline_table(args)), flush=True)
            if args.only_baseline:
                return 0
        if not args.skip_workers:
            print("\n".join(workers_table(args, folder)), flush=True)
        print("\n".join(overhead_table(args, folder)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
