#!/usr/bin/env python3
"""Where liveness at size loses its time: the antichains' fixpoint, their proof, a probe.

For each map of ``bench_synth.py``'s series and each spec: the antichain engine alone
(:func:`~surveillance_synth.solve.antichains.prove`, no race, no refinement), its
fixpoint with its proof (the strategy or the target's counterexample), then the proof's
check by ``check/verify.py``, each timed; ``--race`` the whole race at the bench's
goals; ``--rates`` the engine's seconds against the race's model of them; and a probe
of the decomposition of ``GF pK`` through singleton beliefs (issue 30, part 5): the
greatest set of singleton belief states from each of which the agent forces, within
``--depth`` steps, a singleton state of the set, having met every Büchi atom on the way.
The probe is one-sided (it only ever proves a spec realizable: a target that is never
forced into sight may still lose ``GF p1``), so it is measured here, not an engine. Run
with
``PYTHONPATH=src/surveillance_synth scripts/with_ros_env`` (``bench_synth`` needs the
simulator).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterator
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_synth import user_map

from surveillance_synth.check.verify import verify_counterexample, verify_strategy
from surveillance_synth.errors import Unsuited
from surveillance_synth.model.belief import UNSEEN, BeliefModel
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import Spec, parse_spec
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.refinement.loop import RoundLimitError, synthesize
from surveillance_synth.solve.antichains import prove, within_seconds
from surveillance_synth.solve.antichains.fixpoint import AntichainSolver

State = tuple[int, int]
#: The race's model of the antichains' speed: units of work a second (``--rates``).
MODEL_RATE = 600e6
#: ``--race``'s time limit per side: the bench's goals (bench_synth.GOALS)
RACE_LIMITS = {10: 5.0, 12: 5.0, 15: 15.0, 20: 60.0}


class _LateError(Exception):
    """The probe's time is up."""


class SingletonProbe:
    """The recurrence through singleton beliefs, searched forward (module docstring)."""

    def __init__(
        self, game: SurveillanceGame, spec: Spec, depth: int, seconds: float, sightings: bool
    ) -> None:
        self.game, self.model, self.depth = game, BeliefModel(game), depth
        #: points only where the target was seen (else every singleton belief)
        self.sightings = sightings
        self.atoms = spec.buchi
        self.full = (1 << len(self.atoms)) - 1
        self.deadline = time.perf_counter() + seconds
        self.bad: set[State] = set()
        self.good: dict[State, set[State]] = {}  # point -> the points its search reaches
        self.fails: dict[tuple[int, int, int], int] = {}  # (a, B, flags) -> depth lost at
        self.nodes = 0
        self._won: dict[tuple[int, int, int], int] = {}  # this search's wins: depth
        self._deps: set[State] = set()  # the points this search reaches

    def _flags(self, a: int, belief: int) -> int:
        return sum(1 << i for i, x in enumerate(self.atoms) if self.model.holds(x, a, belief))

    def _wins(self, a: int, belief: int, flags: int, d: int) -> bool:
        """The agent forces a point of the set within ``d`` steps from ``(a, B)``."""
        key, won = (a, belief, flags), self._won
        if won.get(key, 0) >= d:
            return True
        if self.fails.get(key, 0) >= d:  # the set only shrinks: a loss stays one
            return False
        self.nodes += 1
        if not self.nodes % 4096 and time.perf_counter() > self.deadline:
            raise _LateError
        moves = self.game.agent_moves[a]
        for obs, after in self.model.observations(a, belief):
            ends = not (self.sightings and obs == UNSEEN)  # a point may end the search here
            known = ends and any(self._point(a2, after, flags, self.good) for a2 in moves)
            if not known and not any(
                (ends and self._point(a2, after, flags, None)) or self._on(a2, after, flags, d)
                for a2 in moves
            ):
                self.fails[key] = d
                return False
        won[key] = d
        return True

    def _point(self, a2: int, after: int, flags: int, among: dict | None) -> bool:
        """``(a2, after)`` is a point of the set (and of ``among``) with every atom met."""
        s = (a2, after)
        if after.bit_count() != 1 or s in self.bad or (among is not None and s not in among):
            return False
        if flags | self._flags(a2, after) != self.full:
            return False
        self._deps.add(s)
        return True

    def _on(self, a2: int, after: int, flags: int, d: int) -> bool:
        return d > 1 and self._wins(a2, after, flags | self._flags(a2, after), d - 1)

    def _search(self, s: State) -> set[State] | None:
        """The points the agent forces from point ``s`` (deepening), None if none."""
        for d in range(1, self.depth + 1):
            self._won, self._deps = {}, set()
            if self._wins(*s, 0, d):
                return self._deps
        return None

    def run(self) -> bool | None:
        """True: realizable (through singletons); False: not so; None: out of time."""
        start = (self.game.agent_initial, 1 << self.game.target_initial)
        users: dict[State, set[State]] = {}
        todo = [start]
        try:
            while todo and start not in self.bad:
                s = todo.pop()
                if s in self.bad:
                    continue
                deps = self._search(s)
                if deps is None:
                    self.bad.add(s)
                    todo += [u for u in users.pop(s, ()) if u not in self.bad]
                    continue
                self.good[s] = deps
                for x in deps:
                    users.setdefault(x, set()).add(s)
                    todo += [] if x in self.good or x in self.bad else [x]
        except _LateError:
            return None
        return start not in self.bad


def fixpoint_and_proof(game: SurveillanceGame, spec: Spec, seconds: float) -> list[str]:
    """The antichains' answer with its proof and their seconds, then the proof's check.

    The engine's own path (:func:`~surveillance_synth.solve.antichains.prove`): an
    iteration of ``νZ`` whose strategy stays in it ends the solve.
    """
    t0 = time.perf_counter()
    try:
        solver = AntichainSolver(game, spec, within_seconds(lambda: None, seconds))
        solution, proof = prove(solver)
    except Unsuited as exc:
        return [f"no answer ({exc})", f"{time.perf_counter() - t0:.2f}", "", "", ""]
    t1 = time.perf_counter()
    if isinstance(proof, ConcreteCounterexample):
        what, ok = f"counterexample, {len(proof)} nodes", verify_counterexample(game, spec, proof)
    elif proof is not None:
        what, ok = f"strategy, {len(proof)} nodes", verify_strategy(game, proof, spec)
    else:
        what, ok = "none (assumptions)", None
    t2 = time.perf_counter()
    checked = "" if ok is None else ("verify OK" if ok.ok else "verify FAILED")
    return [str(solution.realizable), f"{t1 - t0:.2f}", what, f"{t2 - t1:.2f}", checked]


def rates_row(game: SurveillanceGame, spec: Spec, seconds: float) -> list[str]:
    """The engine alone, compiled: seconds, bytes, operations, and the race's model of it.

    The model (:data:`~surveillance_synth.solve.antichains.families.OPERATION_WORK`):
    seconds = (bytes + 27 000 x operations) / 600M.
    """
    t0 = time.perf_counter()
    solver = AntichainSolver(game, spec, within_seconds(lambda: None, seconds), compiled=True)
    try:
        solution, _ = prove(solver)
        answer = str(solution.realizable)
    except Unsuited:
        answer = "no answer"
    spent = time.perf_counter() - t0
    ops = solver.ops
    model = ops.done() / MODEL_RATE
    return [
        answer, f"{spent:.2f}", f"{ops.work / 1e6:.1f}M", str(ops.operations),
        f"{ops.work / spent / 1e6:.0f}M", f"{model:.2f}", f"{model / spent:.2f}",
    ]  # fmt: skip


def instances(args: argparse.Namespace) -> Iterator[tuple[int, str, SurveillanceGame, Spec]]:
    """The bench's maps and specs: side, map name, game, spec."""
    for side in (int(x) for x in args.sides.split(",")):
        for kind in ("city", "random"):
            for seed in range(args.seeds):
                grid = user_map(kind, side, seed)
                game = grid.to_game()
                for text in args.specs.split(","):
                    yield side, grid.name, game, parse_spec(text)


def race_row(game: SurveillanceGame, spec: Spec, limit: float) -> list[str]:
    """The race's answer within ``limit`` s: answer, path, seconds, its check."""
    t0 = time.perf_counter()
    try:
        r = synthesize(game, spec, time_limit=limit)
    except RoundLimitError as exc:
        return [f"no answer ({exc})", "", f"{time.perf_counter() - t0:.2f}", ""]
    seconds = time.perf_counter() - t0
    if r.strategy is not None:
        ok = verify_strategy(game, r.strategy, spec).ok
    else:
        assert r.counterexample is not None
        ok = verify_counterexample(game, spec, r.counterexample).ok
    return [str(r.realizable), r.path, f"{seconds:.2f}", "verify OK" if ok else "verify FAILED"]


def rates_table(args: argparse.Namespace) -> int:
    """The engine alone on each instance against the race's model of its seconds."""
    print("| map | spec | answer | s | bytes | operations | bytes/s | model s | model/s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for _, name, game, spec in instances(args):
        row = rates_row(game, spec, args.time_limit)
        print("| " + " | ".join([name, f"`{spec.text}`", *row]) + " |", flush=True)
    return 0


def race_table(args: argparse.Namespace) -> int:
    """Each instance through the whole race, limited to its side's goal, answers verified.

    The race is refinement, the exact game and the antichains: the bench targets' count.
    """
    print("| map | spec | answer | path | s | checked |")
    print("|---|---|---|---|---|---|")
    for side, name, game, spec in instances(args):
        row = race_row(game, spec, RACE_LIMITS.get(side, args.time_limit))
        print("| " + " | ".join([name, f"`{spec.text}`", *row]) + " |", flush=True)
    return 0


def main() -> int:
    """Print the table (markdown)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sides", default="10,12")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--specs", default="GF p1,GF p1 & GF goal")
    parser.add_argument("--time-limit", type=float, default=10.0, help="per engine and proof (s)")
    parser.add_argument("--depth", type=int, default=12, help="the probe's steps to a singleton")
    parser.add_argument(
        "--points", choices=("sightings", "singletons"), default="sightings",
        help="the probe's singleton states: after a sighting only, or every one",
    )  # fmt: skip
    parser.add_argument("--no-probe", action="store_true", help="the engine and its proof only")
    parser.add_argument(
        "--race", action="store_true",
        help="the whole race (synthesize) instead, limited to each side's goal (60 s at 20)",
    )  # fmt: skip
    parser.add_argument(
        "--rates", action="store_true",
        help="the engine alone, compiled: its seconds against the race's model of them",
    )  # fmt: skip
    args = parser.parse_args()
    if args.race:
        return race_table(args)
    if args.rates:
        return rates_table(args)
    print("| map | spec | antichains | s | proof | s | checked | singleton probe | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for _, name, game, spec in instances(args):
        cells = fixpoint_and_proof(game, spec, args.time_limit)
        t0 = time.perf_counter()
        said = "not run"
        if not args.no_probe:
            probe = SingletonProbe(
                game, spec, args.depth, args.time_limit, args.points == "sightings"
            ).run()
            said = {True: "realizable", False: "not proved", None: "no answer"}[probe]
        row = [name, f"`{spec.text}`", *cells, said, f"{time.perf_counter() - t0:.2f}"]
        print("| " + " | ".join(row) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
