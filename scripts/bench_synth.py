"""Benchmark of the synthesis core (``make bench``; not a test).

    .venv/bin/python scripts/bench_synth.py [--time-limit 60] [--baseline REV] [--quick]

Every instance runs in its own process (so peak memory is its own). Sections:

1. The paper's 5x5 specs and the case studies (their partitions and the default one).
2. A seeded series of user-like maps: city blocks (streets every 4 cells, 3x3 buildings,
   12 % of building cells open) and 15 % random obstacles, sides 10 to 40, three seeds
   each; agent speed 2, target speed 1, both may stay, sensor range 5, one goal cell,
   a target label ``den`` (a 3x3 patch); specs ``G p10``, ``GF p1``,
   ``GF p1 & GF goal``, ``GF den -> GF p1 & GF goal``; from the default partition.
   Every realizable answer is checked by ``verify``, every unrealizable one by
   ``verify_counterexample``, and on the 10x10 maps by the simulator's replay policy.
3. Exact belief-set games (partition of singletons) of the 10x10 city maps: the
   compiled explorer and solver against the plain reference builder on the same game.
4. Line of sight (``export``) and a time limit inside a round.
5. ``depot`` (with ``--map`` and ``--overlay``, a Nav2 map such as nav2_bringup's depot):
   the whole-process ``solve`` and ``kstar`` runs issue 20 measured on it, at 1 m and 0.5 m.

"today" columns run the same instance on the revision ``--baseline`` (the last one
before this benchmark's engines) from a git worktree, in the same run; ratios are
today's time over ours.
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from surveillance_sim.simulator.simulated_game import Replay
from surveillance_synth.abstraction.explore import build_abstract_game
from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.abstraction.reference import build_abstract_game_reference
from surveillance_synth.check.verify import verify_counterexample, verify_strategy
from surveillance_synth.formats.world_file import load_world
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.gridworld import GridWorld
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.refinement.loop import RoundLimitError, synthesize
from surveillance_synth.solve.solved_game import solve_abstract_game

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ROOT / "src" / "surveillance_synth" / "surveillance_synth" / "worlds"
BASELINE = "c945c11"
SPECS = ("G p10", "GF p1", "GF p1 & GF goal", "GF den -> GF p1 & GF goal")
SIDES = (10, 12, 15, 20, 30, 40)
GOALS = {10: "<= 5 s", 12: "<= 5 s", 15: "<= 15 s", 20: "<= 60 s, <= 4 GB"}


def _largest_component(side: int, blocked: set[int]) -> list[int]:
    free = {c for c in range(side * side) if c not in blocked}
    best: list[int] = []
    seen: set[int] = set()
    for start in sorted(free):
        if start in seen:
            continue
        comp, k = [start], 0
        seen.add(start)
        while k < len(comp):
            r, c = divmod(comp[k], side)
            k += 1
            for rr, cc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                n = rr * side + cc
                if 0 <= rr < side and 0 <= cc < side and n in free and n not in seen:
                    seen.add(n)
                    comp.append(n)
        best = max(best, comp, key=len)
    return sorted(best)


def user_map(kind: str, side: int, seed: int) -> GridWorld:
    """A seeded map of the series: ``city`` blocks or ``random`` obstacles."""
    rng = random.Random(f"{kind}-{side}-{seed}")
    cells = range(side * side)
    if kind == "city":
        blocked = {c for c in cells if c // side % 4 and c % side % 4 and rng.random() >= 0.12}
    else:
        blocked = {c for c in cells if rng.random() < 0.15}
    free = _largest_component(side, blocked)
    agent, target, goal, den = rng.sample(free, 4)
    r0, c0 = divmod(den, side)
    patch = {c for c in free if abs(c // side - r0) <= 1 and abs(c % side - c0) <= 1}
    return GridWorld(
        rows=side,
        cols=side,
        obstacles=frozenset(set(cells) - set(free)),
        agent_start=agent,
        target_start=target,
        agent_speed=2,
        target_speed=1,
        agent_may_stay=True,
        target_may_stay=True,
        sensor_range=5.0,
        agent_labels={"goal": frozenset({goal})},
        target_labels={"den": frozenset(patch)},
        name=f"{kind} {side}x{side} #{seed}",
    )


def open_map(side: int, sensor_range: float | None) -> GridWorld:
    """An open square map (line of sight between every pair within range)."""
    return GridWorld(
        rows=side,
        cols=side,
        obstacles=frozenset(),
        agent_start=0,
        target_start=side * side - 1,
        agent_speed=2,
        target_speed=1,
        agent_may_stay=True,
        target_may_stay=True,
        sensor_range=sensor_range,
        name=f"open {side}x{side}",
    )


def instance(desc: dict[str, Any]) -> tuple[str, SurveillanceGame, Partition | None, str]:
    """The game, start partition and spec an instance descriptor names."""
    if desc["kind"] == "world":
        world = load_world(WORLDS / desc["world"])
        part = world.partitions.get(desc["partition"]) if desc["partition"] else None
        return world.grid.name, world.to_game(), part, desc["spec"] or world.spec or ""
    grid = user_map(desc["kind"], desc["side"], desc["seed"])
    return grid.name, grid.to_game(), None, desc["spec"]


def replay_follows(
    game: SurveillanceGame, tree: ConcreteCounterexample, side: int, seed: int
) -> bool:
    """Whether the simulator's replay target can follow the counterexample (200 steps)."""
    coords = [divmod(int(n), side) for n in game.agent_names or ()]
    replay = Replay(game, seed, tree, coords)
    if (tree.initial, game.target_initial) not in replay.good:
        return False
    rng = random.Random(seed)
    agent, target = game.agent_initial, game.target_initial
    for _ in range(200):
        target = replay.choose(target, agent)
        agent = rng.choice(game.agent_moves[agent])
        replay.agent_moved(agent)
        if replay.node is None or tree.observations[replay.node] == "violates":
            break
    return replay.deviations == 0


def run_one(desc: dict[str, Any], time_limit: float) -> dict[str, Any]:
    """Solve one instance in this process and check the answer; the result as a dict."""
    name, game, part, spec_text = instance(desc)
    spec = parse_spec(spec_text)
    out: dict[str, Any] = {"name": name, "q": game.n_target, "spec": spec_text}
    try:
        result = synthesize(game, spec, part, time_limit=time_limit)
    except RoundLimitError as exc:
        out.update(limit=str(exc), path=exc.stats.get("path"), phase=exc.stats.get("phase"))
        out["seconds"] = exc.stats.get("seconds")
    else:
        data = result.to_json()
        for key in ("realizable", "iterations", "partition_size", "seconds", "path", "time"):
            out[key] = data[key]
        out["states"] = data["abstract_game"]["belief_states"]
        out["start_blocks"] = result.rounds[0].to_json()["blocks"]
        t0 = time.perf_counter()
        if result.strategy is not None:
            verdict = verify_strategy(game, result.strategy, spec)
            out["checked"] = "verify OK" if verdict.ok else f"verify FAILED: {verdict.message}"
        else:
            assert result.counterexample is not None
            verdict = verify_counterexample(game, spec, result.counterexample)
            out["checked"] = "cex OK" if verdict.ok else f"cex FAILED: {verdict.message}"
            if desc.get("side") == 10:
                follows = replay_follows(game, result.counterexample, 10, 0)
                out["checked"] += ", replay OK" if follows else ", replay FAILED"
        out["check_s"] = time.perf_counter() - t0
    out["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def run_exact(desc: dict[str, Any], engine: str) -> dict[str, Any]:
    """Build and solve (``G p10``) one exact game with ``engine``; times and memory."""
    _, game, _, _ = instance(desc)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    finest = Partition.singletons(game.n_target)
    if engine == "reference":
        abstract = build_abstract_game_reference(game, finest)
    else:
        abstract = build_abstract_game(game, finest)
    t1 = time.perf_counter()
    solved = solve_abstract_game(abstract, parse_spec("G p10"))
    t2 = time.perf_counter()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {
        "states": abstract.n_target_states,
        "edges": abstract.n_edges,
        "build": t1 - t0,
        "solve": t2 - t1,
        "realizable": solved.realizable,
        "peak_mb": peak / 1024,
        "bytes_per_state": (peak - before) * 1024 / abstract.n_target_states,
    }


def child(args: list[str], timeout: float) -> dict[str, Any]:
    """Run this script in a child process with ``args``; its last line as JSON."""
    try:
        proc = subprocess.run(
            [sys.executable, __file__, *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return {"error": f"killed after {timeout:g} s"}
    try:
        result: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        result = {"error": f"failed: {proc.stderr.strip().splitlines()[-1:]}"}
    return result


# Run the package's command line and print the process's peak RSS (MB) to stderr at exit.
_LAUNCH = (
    "import atexit, resource, runpy, sys; "
    "atexit.register(lambda: sys.stderr.write("
    "'peak_mb %.0f\\n' % (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024))); "
    "sys.argv[0] = 'surveillance_synth'; "
    "runpy.run_module('surveillance_synth', run_name='__main__')"
)


def _timed(
    cmd: list[str], timeout: float, env: dict[str, str] | None
) -> tuple[float, subprocess.CompletedProcess[str]] | None:
    """Run ``cmd``: its wall seconds and result, or None when killed at ``timeout``."""
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=timeout, check=False, env=env
        )
    except subprocess.TimeoutExpired:
        return None
    return time.perf_counter() - t0, proc


def cli_run(
    args: list[str], timeout: float, pythonpath: Path | None = None
) -> tuple[float | None, dict[str, Any] | None, float | None]:
    """Wall seconds (None: killed), the JSON answer (None: none) and peak MB of one command.

    ``pythonpath``: the ``src/surveillance_synth`` of another revision (else this one's).
    """
    env = None
    if pythonpath is not None:
        env = {"PYTHONPATH": str(pythonpath), "PATH": "/usr/bin"}
    done = _timed([sys.executable, "-c", _LAUNCH, *args], timeout, env)
    if done is None:
        return None, None, None
    wall, proc = done
    peak = next(
        (float(x.split()[1]) for x in proc.stderr.splitlines() if x.startswith("peak_mb ")), None
    )
    try:
        answer: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        said = [x for x in proc.stderr.splitlines() if x and not x.startswith("peak_mb ")]
        answer = {"error": said[-1][-80:] if said else f"exit {proc.returncode}"}
    return wall, answer, peak


class Baseline:
    """The command line of revision ``rev``, from a worktree, timed on the same inputs."""

    def __init__(self, rev: str, scratch: Path) -> None:
        self.tree = scratch / "baseline"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(self.tree), rev],
            check=True,
            capture_output=True,
        )
        self.scratch = scratch
        # a fresh worktree compiles its numba loops at its first large game (10-20 s):
        # once here, so that no measured instance pays for it
        self.solve({"kind": "city", "side": 10, "seed": 1, "spec": "G p10"}, 120)

    def close(self) -> None:
        """Remove the worktree."""
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(self.tree)],
            check=False,
            capture_output=True,
        )

    def run(self, args: list[str], timeout: float) -> tuple[float | None, str]:
        """Seconds the command took (None: killed at ``timeout``) and its stdout."""
        env = {"PYTHONPATH": str(self.tree / "src" / "surveillance_synth"), "PATH": "/usr/bin"}
        done = _timed([sys.executable, "-m", "surveillance_synth", *args], timeout, env)
        return (None, "") if done is None else (done[0], done[1].stdout)

    def solve(self, desc: dict[str, Any], time_limit: float) -> str:
        """Today's time on an instance: seconds, or how it ended."""
        _, game, part, spec = instance(desc)
        path = self.scratch / "game.json"
        path.write_text(json.dumps(game.to_json()))
        args = ["solve", str(path), "--spec", spec, "--json", "--time-limit", str(time_limit)]
        if part is not None:
            ppath = self.scratch / "partition.json"
            ppath.write_text(json.dumps(part.to_lists()))
            args += ["--partition", str(ppath)]
        seconds, out = self.run(args, 2 * time_limit + 60)
        if seconds is None:
            return f"killed at {2 * time_limit + 60:g} s"
        try:
            answer = json.loads(out.strip().splitlines()[-1])
        except (IndexError, json.JSONDecodeError):
            return f"no answer ({seconds:.1f} s)"
        # the run's own seconds, as ours: start-up and loading are not compared
        if answer.get("realizable") is None or "seconds" not in answer:
            return f"no answer ({seconds:.1f} s)"
        return f"{answer['seconds']:.3f}"


def _fmt(x: Any, digits: int = 2) -> str:
    return f"{x:.{digits}f}" if isinstance(x, float) else str(x)


def _ratio(today: str, ours: float | None) -> str:
    if not today:
        return ""
    try:
        return f"{float(today.split(maxsplit=1)[0]) / ours:.1f}x" if ours else ""
    except ValueError:
        if not ours or not ("killed" in today or "no answer" in today):
            return ""
        return f"> {float(today.split()[-2].strip('(')) / ours:.0f}x"


def series_row(desc: dict[str, Any], r: dict[str, Any], today: str) -> str:
    """One row of the user-map series."""
    goal = GOALS.get(desc.get("side", 0), "reported")
    if "realizable" not in r:
        note = r.get("limit") or r.get("error", "")
        return (
            f"| {r.get('name', desc)} | {r.get('q', '')} | `{desc['spec']}` | {note} | "
            f"{r.get('path', '')} | | | | {_fmt(r.get('seconds'))} | "
            f"{r.get('peak_mb', 0):.0f} | {goal} | {today} | | |"
        )
    return (
        f"| {r['name']} | {r['q']} | `{r['spec']}` | {r['realizable']} | {r['path']} | "
        f"{r['iterations']} | {r['start_blocks']}->{r['partition_size']} | {r['states']} | "
        f"{r['seconds']:.2f} | {r['peak_mb']:.0f} | {goal} | {today} | "
        f"{_ratio(today, r['seconds'])} | {r['checked']} ({r['check_s']:.1f} s) |"
    )


def paper_instances() -> list[dict[str, Any]]:
    """The paper's 5x5 specs and the case studies."""
    out: list[dict[str, Any]] = []
    for spec in ("G p5", "G p2", "GF p2"):
        for part in (None, "columns"):
            out.append({"kind": "world", "world": "paper5x5.yaml", "partition": part, "spec": spec})
    for world, parts in (("case1.yaml", ("p7", "p12", None)), ("case2.yaml", ("p6", None))):
        for part in parts:
            out.append({"kind": "world", "world": world, "partition": part, "spec": None})
    return out


def main() -> int:
    """Run the benchmark (or, with --one/--exact, one instance) and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time-limit", type=float, default=60.0, help="seconds per instance")
    parser.add_argument("--baseline", default=BASELINE, help="revision of the 'today' columns")
    parser.add_argument("--quick", action="store_true", help="sides 10 and 12, one seed")
    parser.add_argument(
        "--sections", default="paper,series,exact,los", help="which sections, comma-separated"
    )
    parser.add_argument("--sides", help="sides of the series, comma-separated")
    parser.add_argument("--seeds", type=int, help="seeds per side of the series")
    parser.add_argument(
        "--specs", help=f"specs of the series, comma-separated (default: {', '.join(SPECS)})"
    )
    parser.add_argument(
        "--compare-all",
        action="store_true",
        help="run the baseline on every instance of the series (default: seed 0, sides <= 12)",
    )
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "synth.md")
    parser.add_argument("--map", type=Path, help="the depot section's Nav2 map YAML")
    parser.add_argument("--overlay", type=Path, help="the depot section's overlay")
    parser.add_argument("--one", help=argparse.SUPPRESS)
    parser.add_argument("--exact", help=argparse.SUPPRESS)
    parser.add_argument("--engine", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(run_one(json.loads(args.one), args.time_limit)))
        return 0
    if args.exact:
        print(json.dumps(run_exact(json.loads(args.exact), args.engine)))
        return 0
    limit = args.time_limit
    command = " ".join([".venv/bin/python scripts/bench_synth.py", *sys.argv[1:]])
    sections = set(args.sections.split(","))
    lines = [
        "# Synthesis benchmark",
        "",
        f"Command: `make bench` (`{command}`); {platform.machine()}, 2 cores, "
        f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}. "
        f'"today" is revision `{args.baseline}` run in the same session on the same '
        "inputs (its command line, from a worktree); ratios are today's time over ours.",
        "",
    ]

    def emit(line: str) -> None:
        lines.append(line)
        print(line, flush=True)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.out.with_suffix(".md.tmp")
        tmp.write_text("\n".join(lines) + "\n")
        tmp.replace(args.out)

    with tempfile.TemporaryDirectory() as scratch:
        base = Baseline(args.baseline, Path(scratch))
        try:
            if "paper" in sections:
                emit("## The paper's examples and case studies")
                emit("")
                emit("| instance | \\|Q\\| | spec | start | realizable | path | rounds | blocks | "
                     "states | s | peak MB | today s | ratio | checked |")  # fmt: skip
                emit("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
                for desc in paper_instances():
                    r = child(["--one", json.dumps(desc), "--time-limit", str(limit)], 4 * limit)
                    today = base.solve(desc, limit)
                    start = desc["partition"] or "default"
                    if "realizable" not in r:
                        why = r.get("limit") or r.get("error")
                        emit(f"| {desc['world']} | | | {start} | {why} | | | | | | | {today} | | |")
                        continue
                    emit(f"| {r['name']} | {r['q']} | `{r['spec']}` | {start} | "
                         f"{r['realizable']} | {r['path']} | {r['iterations']} | "
                         f"{r['start_blocks']}->{r['partition_size']} | {r['states']} | "
                         f"{r['seconds']:.3f} | {r['peak_mb']:.0f} | {today} | "
                         f"{_ratio(today, r['seconds'])} | "
                         f"{r['checked']} |")  # fmt: skip
                emit("")
            if "series" in sections:
                emit("## User-like maps from the default partition")
                emit("")
                which = "every instance" if args.compare_all else "seed 0 of sides 10 and 12"
                emit(f"Time limit {limit:g} s per instance (the answer, the run's own `seconds`); "
                     f"today's runs are {which}. Goals: issue 11.")  # fmt: skip
                emit("")
                emit("| map | \\|Q\\| | spec | realizable | path | rounds | blocks | states | s | "
                     "peak MB | goal | today s | ratio | checked |")  # fmt: skip
                emit("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
                sides = (10, 12) if args.quick else SIDES
                if args.sides:
                    sides = tuple(int(x) for x in args.sides.split(","))
                seeds = tuple(range(args.seeds or (1 if args.quick else 3)))
                specs = [x.strip() for x in args.specs.split(",")] if args.specs else SPECS
                for side in sides:
                    for kind in ("city", "random"):
                        for seed in seeds:
                            for spec in specs:
                                desc = {"kind": kind, "side": side, "seed": seed, "spec": spec}
                                one = ["--one", json.dumps(desc), "--time-limit", str(limit)]
                                r = child(one, 4 * limit + 60)
                                compared = args.compare_all or (side <= 12 and seed == 0)
                                today = base.solve(desc, limit) if compared else ""
                                emit(series_row(desc, r, today))
                emit("")
            if "exact" in sections:
                emit("## Exact belief-set games (partition of singletons), `G p10`")
                emit("")
                emit("Compiled explorer and solver against the plain reference builder (one state "
                     "at a time, Python ints, dictionaries) and the same solver, on the same game, "
                     "each in its own process. Goal: >= 1M belief states a second (build + "
                     "solve), <= 300 bytes a state.")  # fmt: skip
                emit("")
                emit("| map | belief states | edges | engine | build s | solve s | "
                     "states/s | bytes/state | peak MB | ratio |")  # fmt: skip
                emit("|---|---|---|---|---|---|---|---|---|---|")
                for seed in (0, 1) if not args.quick else (0,):
                    desc = {"kind": "city", "side": 10, "seed": seed, "spec": "G p10"}
                    ours = child(["--exact", json.dumps(desc), "--engine", "compiled"], 900)
                    ref = child(["--exact", json.dumps(desc), "--engine", "reference"], 900)
                    for engine, r in (("compiled", ours), ("reference", ref)):
                        if "states" not in r:
                            emit(f"| city 10x10 #{seed} | | | {engine} | {r.get('error')} "
                                 "| | | | | |")  # fmt: skip
                            continue
                        total = r["build"] + r["solve"]
                        ratio = ""
                        if engine == "compiled" and "states" in ref:
                            ratio = f"{(ref['build'] + ref['solve']) / total:.1f}x"
                        rate, size = r["states"] / total, r["bytes_per_state"]
                        emit(f"| city 10x10 #{seed} | {r['states']} | {r['edges']} | {engine} | "
                             f"{r['build']:.2f} | {r['solve']:.2f} | {rate:,.0f} | {size:.0f} | "
                             f"{r['peak_mb']:.0f} | {ratio} |")  # fmt: skip
                emit("")
            if "los" in sections:
                emit("## Line of sight and time limits (the command line, wall clock)")
                emit("")
                emit("| what | goal | ours s | today s | ratio |")
                emit("|---|---|---|---|---|")
                for side, reach, goal in ((50, None, 2.0), (100, 10.0, 5.0)):
                    path = Path(scratch) / f"open{side}.json"
                    grid = open_map(side, reach)
                    world = Path(scratch) / f"open{side}.yaml"
                    world.write_text(_world_yaml(grid))
                    t0 = time.perf_counter()
                    subprocess.run(
                        [sys.executable, "-m", "surveillance_synth", "export", str(world)],
                        stdout=path.open("w"),
                        check=True,
                    )
                    ours_s = time.perf_counter() - t0
                    seconds, _ = base.run(["export", str(world)], 200)
                    today = "killed at 200 s" if seconds is None else f"{seconds:.1f}"
                    what = f"export open {side}x{side}, range {reach or 'unlimited'}"
                    emit(f"| {what} | <= {goal:g} s | {ours_s:.2f} | {today} | "
                         f"{_ratio(today, ours_s)} |")  # fmt: skip
                world = Path(scratch) / "open50.yaml"
                for tl in (5.0, 20.0):
                    cmd = [
                        "solve",
                        str(world),
                        "--spec",
                        "GF p1",
                        "--json",
                        "--time-limit",
                        str(tl),
                    ]
                    t0 = time.perf_counter()
                    proc = subprocess.run(
                        [sys.executable, "-m", "surveillance_synth", *cmd],
                        capture_output=True,
                        text=True,
                        check=False,
                    )
                    ours_s = time.perf_counter() - t0
                    seconds, _ = base.run(cmd, 200)
                    today = "killed at 200 s" if seconds is None else f"{seconds:.1f}"
                    what = (
                        f"`solve` open 50x50 `GF p1 --time-limit {tl:g}` (exit {proc.returncode})"
                    )
                    emit(f"| {what} | <= {1.1 * tl:g} s | {ours_s:.2f} | {today} | |")
            if "depot" in sections and args.map is not None and args.overlay is not None:
                emit("")
                emit(f"## {args.map.stem}: issue 20's one-drone runs (whole process, wall clock)")
                emit("")
                for row in depot_section(base, args.map, args.overlay, Path(scratch)):
                    emit(row)
        finally:
            base.close()
    return 0


DEPOT_RUNS = (
    (1.0, ["solve", "--spec", "G p10"], 120),
    (1.0, ["solve", "--spec", "G p50"], 120),
    (1.0, ["solve", "--spec", "G p100"], 120),
    (1.0, ["solve", "--spec", "G p100 & GF goal"], 120),
    (0.5, ["solve", "--spec", "G p10"], 120),
    (1.0, ["kstar", "--spec-form", "G p{K}"], 300),
)


def _answer(kind: str, wall: float | None, answer: dict[str, Any] | None) -> str:
    """One command's answer in words: realizable or not, K* or its bracket, or how it ended."""
    if wall is None:
        return "killed"
    if answer is None or "error" in answer:
        return f"error: {(answer or {}).get('error', '')}".replace("|", "/")
    if kind == "kstar":
        if answer.get("k_star") is not None:
            return f"K* = {answer['k_star']}"
        low, high = answer.get("k_lower"), answer.get("k_upper")
        return "no bounds" if low is None and high is None else f"K* in [{low}, {high}]"
    if answer.get("realizable") is None:
        return f"no answer: {answer.get('limit', '')}".rstrip(": ")
    return "realizable" if answer["realizable"] else "unrealizable"


def depot_section(base: Baseline, map_yaml: Path, overlay: Path, scratch: Path) -> list[str]:
    """Issue 20's one-drone runs on a Nav2 map, whole process, ours and the baseline's."""
    rows = [
        "| cell | command | ours | s | peak MB | today | today s | today peak MB | ratio |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for cell, command, limit in DEPOT_RUNS:
        world, game = scratch / f"depot{cell:g}.yaml", scratch / f"depot{cell:g}.json"
        if not game.exists():  # both revisions read the same surveillance-game/1 file
            subprocess.run(
                [sys.executable, "-m", "surveillance_synth", "import-map", str(map_yaml),
                 "--overlay", str(overlay), "--cell", f"{cell:g}", "-o", str(world)],
                check=True, capture_output=True,
            )  # fmt: skip
            with game.open("w") as out:
                subprocess.run(
                    [sys.executable, "-m", "surveillance_synth", "export", str(world)],
                    check=True, stdout=out,
                )  # fmt: skip
        args = [command[0], str(game), *command[1:], "--json", "--time-limit", f"{limit:g}"]
        ours = cli_run(args, 2 * limit + 60)
        today = cli_run(args, 2 * limit + 60, base.tree / "src" / "surveillance_synth")
        cells = []
        for wall, answer, peak in (ours, today):
            cells += [
                _answer(command[0], wall, answer),
                "" if wall is None else f"{wall:.1f}",
                "" if peak is None else f"{peak:.0f}",
            ]
        # a ratio only between two runs that both answered, the same
        answered = cells[0] in ("realizable", "unrealizable") or cells[0].startswith("K* = ")
        ratio = _ratio(cells[4], ours[0]) if answered and cells[0] == cells[3] else ""
        what = " ".join(
            command[:1] + [f"`{x}`" if " " in x or "{" in x else x for x in command[1:]]
        )
        rows.append(f"| {cell:g} m | {what} | {' | '.join(cells)} | {ratio} |")
        print(rows[-1], flush=True)
    return rows


def _world_yaml(grid: GridWorld) -> str:
    """A ``surveillance-world/1`` file of an open map (both starts in the map)."""
    rows = []
    for r in range(grid.rows):
        row = ""
        for c in range(grid.cols):
            cell = r * grid.cols + c
            row += "A" if cell == grid.agent_start else "T" if cell == grid.target_start else "."
        rows.append(f"  {row}\n")
    reach = "null" if grid.sensor_range is None else f"{grid.sensor_range:g}"
    return (
        f"format: surveillance-world/1\nname: {grid.name}\nmap: |\n{''.join(rows)}"
        "agent: {speed: 2, may_stay: true}\ntarget: {speed: 1, may_stay: true}\n"
        f"sensor: {{range: {reach}}}\n"
    )


if __name__ == "__main__":
    sys.exit(main())
