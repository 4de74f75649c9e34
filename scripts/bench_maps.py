"""Benchmark of a user's own map (issue 13; not a test): import, least K, liveness.

    .venv/bin/python scripts/bench_maps.py [--time-limit 120] [--out bench/maps.md]

The map is ``scripts/example_map.py``'s TurtleBot3-style flat (8 m x 6 m at 5 cm a
pixel), imported at 0.5 m and 1 m cells. For each: the import's time and size, ``kstar``
of ``G p{K}`` and of ``G p{K} & GF goal`` (least K, proved both ways: the strategy at
K* and the counterexample at K*-1 checked by the independent verifier), and ``GF p1 &
GF goal`` from the default partition (the answer checked the same way). One run each,
in this process; times are the synthesis's own.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path

from example_map import write_example  # beside this script

from surveillance_synth.check.kstar import least_k
from surveillance_synth.check.verify import verify_counterexample, verify_strategy
from surveillance_synth.formats.nav2_map import import_map
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import RoundLimitError, synthesize

ROOT = Path(__file__).resolve().parents[1]
CELLS = (0.5, 1.0)
FORMS = ("G p{K}", "G p{K} & GF goal")
LIVENESS = "GF p1 & GF goal"


def run(time_limit: float) -> list[str]:
    """The benchmark's markdown lines."""
    lines: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        map_yaml, overlay = write_example(Path(tmp))
        rows = []
        for cell in CELLS:
            t0 = time.perf_counter()
            world, _ = import_map(map_yaml, overlay, cell)
            imported = time.perf_counter() - t0
            game = world.to_game()
            where = (
                f"flat, {cell:g} m cells | {world.grid.rows}x{world.grid.cols} | "
                f"{game.n_target} | {imported:.3f}"
            )
            for form in FORMS:
                t0 = time.perf_counter()
                try:
                    answer = least_k(game, form, time_limit=time_limit)
                except RoundLimitError as exc:
                    rows.append(
                        f"| {where} | `{form}` | no answer within {time_limit:g} s ({exc}) |||"
                    )
                    continue
                took = time.perf_counter() - t0
                checks = ", ".join(
                    f"K={c.k}: {'yes' if c.result.realizable else 'no'} {c.seconds:.2f} s"
                    for c in answer.checks
                )
                rows.append(
                    f"| {where} | `{form}` | K* = {answer.k_star} | {took:.2f} | "
                    f"{'both proofs verified' if answer.proved else 'NOT proved'} | {checks} |"
                )
            t0 = time.perf_counter()
            spec = parse_spec(LIVENESS)
            try:
                result = synthesize(game, spec, time_limit=time_limit)
            except RoundLimitError:
                rows.append(f"| {where} | `{LIVENESS}` | no answer within {time_limit:g} s ||||")
                continue
            took = time.perf_counter() - t0
            if result.strategy is not None:
                ok = verify_strategy(game, result.strategy, spec).ok
            else:
                assert result.counterexample is not None
                ok = verify_counterexample(game, spec, result.counterexample).ok
            verdict = "realizable" if result.realizable else "unrealizable"
            checked = "verified" if ok else "NOT verified"
            rows.append(
                f"| {where} | `{LIVENESS}` | {verdict} | {took:.2f} | {checked} | "
                f"{result.iterations} rounds, {len(result.partition)} blocks, {result.path} |"
            )
        lines += [
            "# A user's own map",
            "",
            f"Measured {time.strftime('%Y-%m-%d')} on {platform.machine()}, Python "
            f"{platform.python_version()}, one run each: `.venv/bin/python scripts/bench_maps.py "
            f"--time-limit {time_limit:g}`.",
            "",
            "The map is `scripts/example_map.py`'s flat (8 m x 6 m, 5 cm pixels, unknown specks "
            "inside), imported with `import-map --cell C` (defaults: a cell with any occupied or "
            "unknown pixel is blocked). |Q|: free cells the agent can reach. `kstar` bisects K "
            "from the default partition; its time includes the two proofs' verification.",
            "",
            "| map | cells | \\|Q\\| | import s | spec | answer | s | checked | detail |",
            "|---|---|---|---|---|---|---|---|---|",
            *rows,
        ]
    return lines


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and write its table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time-limit", type=float, default=120.0)
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "maps.md")
    args = parser.parse_args(argv)
    text = "\n".join(run(args.time_limit)) + "\n"
    args.out.write_text(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
