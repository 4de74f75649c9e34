"""K* when the detector may miss: m = 0..3 consecutive misses (bench/detector.md).

    .venv/bin/python scripts/bench_detector.py [--time-limit 45] [--misses 0,1,2,3]
        [--map depot.yaml --overlay overlay.yaml --cell 1.0 --count 3] [-o bench/detector.md]

For each world and m, the world is written again with ``sensor: {misses: m}`` and
``kstar`` (or, for a Nav2 map, ``regions --count N --kstar`` over the map imported with
the overlay's ``sensor.misses`` set) runs in its own process with ``--time-limit``; the
table gives its answer, wall time and the peak resident memory of the largest process
(``wait4``'s ``ru_maxrss``). A check stopped by the limit shows its bracket and "not
within limit". Worlds: the paper's 5x5 (the target must move), the same with staying
allowed, and case 1 (``GF p{K} & GF goal``, its own spec form).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from surveillance_synth.formats.world_dump import dump_world
from surveillance_synth.formats.world_file import load_world

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ROOT / "src" / "surveillance_synth" / "surveillance_synth" / "worlds"


def run_measured(args: list[str], timeout: float) -> tuple[dict[str, Any] | None, float, int]:
    """Run ``python -m surveillance_synth ARGS``: its JSON answer, wall seconds, peak KiB."""
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "surveillance_synth", *args],
            stdout=out,
            stderr=subprocess.DEVNULL,
        )
        deadline = t0 + timeout
        while True:
            pid, _, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() > deadline:
                proc.kill()
                pid, _, usage = os.wait4(proc.pid, 0)
                break
            time.sleep(0.02)
        proc.returncode = 0  # reaped here: keep Popen from waiting again
        seconds = time.perf_counter() - t0
        out.seek(0)
        text = out.read().decode()
    try:
        answer = json.loads(text.strip().splitlines()[-1]) if text.strip() else None
    except json.JSONDecodeError:
        answer = None
    return answer, seconds, usage.ru_maxrss


def world_with_misses(source: Path, misses: int, tmp: Path, stay: bool | None = None) -> Path:
    """``source`` written again with ``sensor.misses`` (and the target's staying) set."""
    world = load_world(source)
    grid = dataclasses.replace(world.grid, sensor_misses=misses)
    if stay is not None:
        grid = dataclasses.replace(grid, target_may_stay=stay)
    path = tmp / f"{source.stem}-{'stay-' if stay else ''}m{misses}.yaml"
    path.write_text(dump_world(dataclasses.replace(world, grid=grid)))
    return path


def kstar_cell(answer: dict[str, Any] | None) -> tuple[str, str]:
    """The K* column and the proof column of a ``kstar --json`` answer."""
    if answer is None:
        return "no answer (killed at the limit)", "not within limit"
    if answer.get("k_star") is not None:
        return str(answer["k_star"]), "proved" if answer.get("proved") else "proof failed"
    upper = answer.get("k_upper")
    return f"[{answer.get('k_lower')}, {upper if upper is not None else '?'}]", "not within limit"


def regions_cell(answer: dict[str, Any] | None) -> tuple[str, str]:
    """Each region's K and the team bound of a ``regions --kstar --json`` answer."""
    if answer is None:
        return "no answer (killed at the limit)", "not within limit"
    parts, limited = [], False
    for r in answer.get("regions", []):
        k = r.get("k_star")
        if k is None:
            k = f"[{r.get('k_lower')}, {r.get('k_upper')}]"
            limited = True
        parts.append(f"{r['region']}: {r['cells']} cells, K {k}")
    bound = answer.get("team_bound", answer.get("bound"))
    shown = "; ".join(parts) + f"; team bound {bound}"
    return shown, "not within limit" if limited else "proved"


def main() -> int:
    """Run every world for every m and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time-limit", type=float, default=45.0)
    parser.add_argument("--misses", default="0,1,2,3")
    parser.add_argument("--map", type=Path, help="a Nav2 map YAML (with --overlay)")
    parser.add_argument("--overlay", type=Path)
    parser.add_argument("--cell", type=float, default=1.0)
    parser.add_argument("--count", type=int, default=3)
    parser.add_argument("-o", "--output", type=Path)
    args = parser.parse_args()
    ms = [int(m) for m in args.misses.split(",")]
    limit = args.time_limit
    rows = []
    with tempfile.TemporaryDirectory() as tmpname:
        tmp = Path(tmpname)
        cases = [
            ("paper 5x5 (target moves)", WORLDS / "paper5x5.yaml", None, "G p{K}"),
            ("paper 5x5 (target may stay)", WORLDS / "paper5x5.yaml", True, "G p{K}"),
            ("case 1 (10x15)", WORLDS / "case1.yaml", None, "GF p{K} & GF goal"),
        ]
        for label, source, stay, form in cases:
            for m in ms:
                world = world_with_misses(source, m, tmp, stay)
                cmd = ["kstar", str(world), "--spec-form", form, "--json"]
                answer, seconds, kib = run_measured(
                    [*cmd, "--time-limit", f"{limit:g}"], limit + 30
                )
                k, proof = kstar_cell(answer)
                n_target = (m + 1) * _free_cells(world)
                rows.append((label, f"`{form}`", m, n_target, k, proof, seconds, kib))
                print(rows[-1], flush=True)
        if args.map is not None and args.overlay is not None:
            for m in ms:
                overlay = tmp / f"overlay-m{m}.yaml"
                overlay.write_text(_overlay_with_misses(args.overlay, m))
                world = tmp / f"depot-m{m}.yaml"
                subprocess.run(
                    [sys.executable, "-m", "surveillance_synth", "import-map", str(args.map),
                     "--overlay", str(overlay), "--cell", f"{args.cell:g}", "-o", str(world)],
                    check=True, capture_output=True,
                )  # fmt: skip
                cmd = ["regions", str(world), "--count", str(args.count), "--kstar", "--json"]
                answer, seconds, kib = run_measured([*cmd, "--time-limit", f"{limit:g}"], limit * 3)
                k, proof = regions_cell(answer)
                label = f"{args.map.stem} {args.cell:g} m, {args.count} regions"
                n_target = (m + 1) * _free_cells(world)
                rows.append((label, "`G p{K}`", m, n_target, k, proof, seconds, kib))
                print(rows[-1], flush=True)
    text = _table(rows, args, ms)
    if args.output is not None:
        tmp_out = args.output.with_suffix(".tmp")
        tmp_out.write_text(text)
        tmp_out.replace(args.output)  # atomic
    else:
        print(text)
    return 0


def _free_cells(world: Path) -> int:
    return len(load_world(world).grid.free)


def _overlay_with_misses(path: Path, misses: int) -> str:
    """The overlay's text with ``sensor: {range: ..., misses: m}``."""
    data = yaml.safe_load(path.read_text())
    sensor = dict(data.get("sensor") or {})
    sensor["misses"] = misses
    data["sensor"] = sensor
    return yaml.safe_dump(data, sort_keys=False)


def _table(rows: list[tuple[Any, ...]], args: argparse.Namespace, ms: list[int]) -> str:
    depot = f" --map {args.map} --overlay {args.overlay}" if args.map else ""
    command = (
        f".venv/bin/python scripts/bench_detector.py --time-limit {args.time_limit:g} "
        f"--misses {','.join(map(str, ms))}{depot} --cell {args.cell:g} --count {args.count}"
    )
    base = {r[0]: r for r in rows if r[2] == 0}
    lines = [
        "# A detector that misses: K* for m = 0..3 consecutive misses",
        "",
        f"Measured {time.strftime('%Y-%m-%d')} on {platform.machine()}, Python "
        f"{platform.python_version()}, {os.cpu_count()} CPUs, one run: `{command}`.",
        "",
        "A world's `sensor: {misses: m}` makes m + 1 copies of each target location "
        "(docs/formats.md); `p_K` counts distinct cells, so K* is comparable across m. "
        f"Each K* is one `kstar` (or `regions --kstar`) process with `--time-limit "
        f"{args.time_limit:g}` (for all of a K*'s checks; for regions, each region); s is "
        "its wall time with the process start, memory the peak resident set of its largest "
        "process. x m=0: time over the same world's time with m = 0. A bracket is what a "
        "limit left settled (its ends proved).",
        "",
        "| world | spec form | m | target locations | K* | proof | s | x m=0 | peak MB |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, form, m, nt, k, proof, seconds, kib in rows:
        ratio = seconds / base[label][6] if label in base and base[label][6] > 0 else 1.0
        lines.append(
            f"| {label} | {form} | {m} | {nt} | {k} | {proof} | {seconds:.2f} | "
            f"{ratio:.1f}x | {kib / 1024:.0f} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
