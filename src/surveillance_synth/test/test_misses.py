"""A detector that misses (``sensor: {misses: m}``): the copy game against a direct oracle.

The oracle below does not build the copy game of ``model/misses.py``. It plays the
belief-set game of Section II-B directly on the grid world: a belief is a set of pairs
(cell, consecutive misses); from ``(a, B)`` the target at ``(c, j)`` moves to a cell
``c'`` of its moves; a ``c'`` in sight of ``a`` is seen (the observation ``c'``, belief
``{(c', 0)}``) or, when ``j < m``, missed (``(c', j + 1)``, unseen); a ``c'`` out of sight
is unseen with the count reset, ``(c', 0)``. ``p_K`` counts the cells of ``B`` the
agent cannot rule out from ``a``: every cell with a pair that is not "in sight and never
missed" (a missed target may be missed again, so those are unknown). ``G p_K`` is
decided by a brute-force greatest fixpoint over the reachable belief states, and K* is
the least K it holds for. The solver's K* (``check/kstar.py``) and each engine's answer
to ``G p_K`` must agree with it for m = 1, 2; for m = 0 the world's game is today's.
"""

from __future__ import annotations

import dataclasses
import json
from collections import deque
from pathlib import Path

import pytest

from surveillance_synth.abstraction.explore import build_abstract_game
from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.abstraction.reference import build_abstract_game_reference
from surveillance_synth.check.kstar import least_k, n_cells
from surveillance_synth.check.verify import verify_counterexample, verify_strategy
from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.world_dump import dump_world
from surveillance_synth.formats.world_file import load_world, parse_world
from surveillance_synth.model.cells import CellCount
from surveillance_synth.model.game import game_from_json
from surveillance_synth.model.gridworld import GridWorld
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize
from surveillance_synth.solve.antichains import solve_by_antichains
from surveillance_synth.solve.solved_game import safety_allowance, solve_abstract_game
from surveillance_synth.solve.strategy import Strategy
from synth_testlib import PAPER5X5, run_cli

WORLDS = Path(__file__).resolve().parents[1] / "surveillance_synth" / "worlds"

#: The worlds the antichain engine is run on: on G pK with many hidden cells its C(n, K)
#: maximal sets blow up (it races only GF pK specs in ``solve``), so only the small ones.
ANTICHAIN_WORLDS = {"3x3", "3x3-stay"}

Pair = tuple[int, int]
State = tuple[int, frozenset[Pair]]


class Oracle:
    """The direct belief-set game of a grid world whose detector misses (module docstring)."""

    def __init__(self, grid: GridWorld, misses: int) -> None:
        self.m = misses
        self.sees = {
            (a, c): grid.line_of_sight(a, c) for a in grid.free for c in grid.free
        }  # vis(a, c), from the world's own geometry
        self.target = {
            c: [
                d
                for d in grid.reachable(c, grid.target_speed, grid.target_may_stay)
                if d not in grid.target_forbidden
            ]
            or [c]
            for c in grid.free
        }
        self.agent = {
            a: grid.reachable(a, grid.agent_speed, grid.agent_may_stay) or [a] for a in grid.free
        }
        self.start: State = (grid.agent_start, frozenset({(grid.target_start, 0)}))
        self.states, self.succ = self._explore()

    def observations(self, a: int, belief: frozenset[Pair]) -> list[frozenset[Pair]]:
        """The beliefs after the target's move from ``(a, belief)``: each sighting, unseen."""
        seen: set[int] = set()
        unseen: set[Pair] = set()
        for c, j in belief:
            for d in self.target[c]:
                if self.sees[a, d]:
                    seen.add(d)
                    if j < self.m:
                        unseen.add((d, j + 1))
                else:
                    unseen.add((d, 0))
        out = [frozenset({(d, 0)}) for d in sorted(seen)]
        if unseen:
            out.append(frozenset(unseen))
        return out

    def _explore(self) -> tuple[list[State], dict[State, list[list[State]]]]:
        succ: dict[State, list[list[State]]] = {}
        queue = deque([self.start])
        succ[self.start] = []
        order = []
        while queue:
            state = queue.popleft()
            order.append(state)
            a, belief = state
            rows = []
            for after in self.observations(a, belief):
                row = [(a2, after) for a2 in self.agent[a]]
                for nxt in row:
                    if nxt not in succ:
                        succ[nxt] = []
                        queue.append(nxt)
                rows.append(row)
            succ[state] = rows
        return order, succ

    def unknown(self, a: int, belief: frozenset[Pair]) -> int:
        """The cells of ``belief`` the agent at ``a`` cannot rule out (module docstring)."""
        return len({c for c, j in belief if j > 0 or not self.sees[a, c]})

    def realizable(self, k: int) -> bool:
        """``G p_k`` from the initial state, by the greatest fixpoint of safe states."""
        win = {s for s in self.states if self.unknown(*s) <= k}
        changed = True
        while changed:
            changed = False
            for s in list(win):
                if not all(any(n in win for n in row) for row in self.succ[s]):
                    win.discard(s)
                    changed = True
        return self.start in win

    def k_star(self) -> int | None:
        """The least K >= 1 with ``G p_K`` realizable (None: none up to the cell count)."""
        cells = len({c for _, b in self.states for c, _ in b})
        return next((k for k in range(1, cells + 1) if self.realizable(k)), None)


def grid(rows: int, cols: int, obstacles: set[int], a: int, t: int, *, stay: bool) -> GridWorld:
    return GridWorld(
        rows=rows,
        cols=cols,
        obstacles=frozenset(obstacles),
        agent_start=a,
        target_start=t,
        target_may_stay=stay,
        agent_may_stay=stay,
    )


WORLD_CASES = {
    "3x3": grid(3, 3, {4}, 0, 8, stay=False),
    "3x3-stay": grid(3, 3, {4}, 0, 8, stay=True),
    "4x4": grid(4, 4, {5, 10}, 0, 15, stay=False),
    "4x4-stay": grid(4, 4, {5, 10}, 0, 15, stay=True),
    "3x4-open-stay": grid(3, 4, set(), 0, 11, stay=True),
}


def with_misses(g: GridWorld, m: int) -> GridWorld:
    return dataclasses.replace(g, sensor_misses=m)


@pytest.mark.parametrize("m", [1, 2])
@pytest.mark.parametrize("name", sorted(WORLD_CASES))
def test_k_star_with_misses_agrees_with_the_direct_oracle(name: str, m: int) -> None:
    world = with_misses(WORLD_CASES[name], m)
    oracle = Oracle(world, m)
    expected = oracle.k_star()
    game = world.to_game()
    assert game.n_target == (m + 1) * len(world.free)
    answer = least_k(game, "G p{K}")
    assert answer.k_star == expected, (name, m)
    assert answer.proved
    # each engine on G p_K at K* and K*-1: the abstract rounds, the exact game, antichains
    for k in {expected - 1, expected} - {0} if expected is not None else set():
        spec = parse_spec(f"G p{k}")
        want = oracle.realizable(k)
        rounds = synthesize(game, spec, exact_budget=None, antichains=False)
        exact = synthesize(game, spec, Partition.singletons(game.n_target), exact_budget=None)
        assert (rounds.realizable, exact.realizable) == (want, want)
        if name not in ANTICHAIN_WORLDS:
            continue
        solution, proof = solve_by_antichains(game, spec, lambda: None)
        assert solution.realizable == want
        for result in (rounds, exact):
            if result.strategy is not None:
                assert verify_strategy(game, result.strategy, spec).ok
            else:
                assert result.counterexample is not None
                assert verify_counterexample(game, spec, result.counterexample).ok
        if isinstance(proof, Strategy):
            assert verify_strategy(game, proof, spec).ok


@pytest.mark.parametrize("m", [1, 2])
def test_more_misses_never_lower_k_star_and_the_oracle_says_so_too(m: int) -> None:
    world = WORLD_CASES["4x4-stay"]
    before = Oracle(world, m - 1).k_star()
    after = Oracle(with_misses(world, m), m).k_star()
    assert before is not None and after is not None and after >= before
    assert least_k(with_misses(world, m).to_game(), "G p{K}").k_star == after


def test_paper_5x5_with_one_miss_agrees_with_the_oracle() -> None:
    world = load_world(WORLDS / "paper5x5.yaml")
    g = with_misses(world.grid, 1)
    expected = Oracle(g, 1).k_star()
    assert least_k(g.to_game(), "G p{K}").k_star == expected


def test_without_misses_the_oracle_is_the_plain_game() -> None:
    """m = 0: the oracle's K* is the solver's on today's game (the oracle itself checked)."""
    for name, world in WORLD_CASES.items():
        assert least_k(world.to_game(), "G p{K}").k_star == Oracle(world, 0).k_star(), name


def test_zero_misses_exports_todays_game_exactly() -> None:
    text = (WORLDS / "paper5x5.yaml").read_text()
    plain = load_world(WORLDS / "paper5x5.yaml").to_game()
    zero = parse_world(text.replace("sensor: {range: null}", "sensor: {range: null, misses: 0}"))
    assert zero.to_game().to_json() == plain.to_json()
    assert "cells" not in plain.to_json()["target"]
    reference = json.loads(PAPER5X5.read_text())
    assert plain.same_as(game_from_json(reference))


def test_a_misses_game_round_trips_through_json_and_names_its_cells() -> None:
    world = load_world(WORLDS / "paper5x5.yaml")
    game = with_misses(world.grid, 2).to_game()
    data = game.to_json()
    n = len(world.grid.free)
    assert data["target"]["cells"] == [int(x) for x in data["names"]["agent"]] * 3
    assert data["names"]["target"] == data["names"]["agent"] * 3
    back = game_from_json(json.loads(json.dumps(data)))
    assert back == game and back.to_json() == data
    assert back.grid_cells() == tuple(world.grid.free)
    assert back.target_grid_cells() == tuple(world.grid.free) * 3
    assert [back.misses_of(t) for t in (0, n, 2 * n + 1)] == [0, 1, 2]
    assert back.location_of_cell(world.grid.free[5]) == 5
    assert n_cells(back) == n


def test_the_world_file_reads_writes_and_refuses_sensor_misses(tmp_path: Path) -> None:
    text = (WORLDS / "paper5x5.yaml").read_text()
    world = parse_world(text.replace("sensor: {range: null}", "sensor: {range: 3, misses: 2}"))
    assert world.grid.sensor_misses == 2
    again = parse_world(dump_world(world))
    assert again.grid == world.grid and again.to_game() == world.to_game()
    assert len(world.partitions["rows"]) == 5  # a partition's blocks hold every copy
    assert world.partitions["rows"].n == world.to_game().n_target
    for bad in ("-1", "17", "1.5", "true", "[1]"):
        broken = text.replace("sensor: {range: null}", f"sensor: {{misses: {bad}}}")
        with pytest.raises(InputError, match=r"sensor\.misses") as info:
            parse_world(broken, "w.yaml")
        assert "\n" not in str(info.value)
    path = tmp_path / "bad.yaml"
    path.write_text(text.replace("sensor: {range: null}", "sensor: {misses: 99}"))
    done = run_cli("export", path)
    assert done.returncode == 2 and "sensor.misses" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


def test_verify_accepts_a_misses_strategy_and_refuses_a_tampered_one() -> None:
    game = with_misses(WORLD_CASES["4x4-stay"], 1).to_game()
    k = least_k(game, "G p{K}").k_star
    assert k is not None
    spec = parse_spec(f"G p{k}")
    result = synthesize(game, spec)
    assert result.strategy is not None
    assert verify_strategy(game, result.strategy, spec).ok
    # the same strategy claims a tighter bound: refused on the cells it leaves unknown
    assert k > 1
    tighter = parse_spec(f"G p{k - 1}")
    verdict = verify_strategy(game, result.strategy, tighter)
    assert not verdict.ok and verdict.kind == "safety"
    # a node whose "unseen" answer moves the agent where it cannot go is refused
    s = result.strategy
    n0 = s.initial
    legal = game.agent_moves[s.agents[n0]]
    far = next(i for i, a in enumerate(s.agents) if a not in legal)
    row = dict(s.next[n0])
    key = next(iter(row))
    row[key] = far
    forged = dataclasses.replace(s, next=[row, *s.next[1:]] if n0 == 0 else s.next)
    assert n0 == 0
    verdict = verify_strategy(game, forged, spec)
    assert not verdict.ok and verdict.kind == "move"


def test_builders_agree_and_count_cells_on_a_misses_game() -> None:
    """Frontier, compiled and reference builders build one game; pruning counts cells."""
    game = with_misses(WORLD_CASES["4x4-stay"], 2).to_game()
    part = Partition.singletons(game.n_target)
    ref = build_abstract_game_reference(game, part)
    spec = parse_spec("G p3")
    answer = solve_abstract_game(ref, spec).realizable
    allowance = safety_allowance(game, spec)
    built = [
        build_abstract_game(game, part, compiled=c, allowance=allowance) for c in (False, True)
    ]
    assert built[0].signature() == built[1].signature()
    for b in built:
        assert solve_abstract_game(b, spec).realizable == answer
    # the pruned games stop only past p3 in cells; counted by copies, more would stop
    cells = CellCount(game)
    b = built[0]
    stopped = [u for u in range(b.n_target_states) if b.t_ptr[u] == b.t_ptr[u + 1]]
    for u in stopped:
        hidden = b.concretization[u] & ~game.visible[int(b.t_agent[u])]
        assert cells.count(hidden) > 3


def test_cell_count_layouts_agree() -> None:
    """The layered fold and the general one give one count; the identity is bit_count."""
    game = with_misses(WORLD_CASES["3x3"], 2).to_game()
    layered = CellCount(game)
    assert layered.layer == len(WORLD_CASES["3x3"].free)
    swapped = list(game.target_cells or ())
    swapped[8], swapped[9] = swapped[9], swapped[8]  # copy 1 in another order: not layered
    shuffled = dataclasses.replace(game, target_cells=tuple(swapped))
    general = CellCount(shuffled)
    assert general.layer is None and not general.identity
    plain = CellCount(WORLD_CASES["3x3"].to_game())
    assert plain.identity
    for s in range(0, 1 << game.n_target, 9973):
        cells = {game.cell_of(t) for t in range(game.n_target) if s >> t & 1}
        assert layered.count(s) == len(cells)
        assert general.count(s) == len({shuffled.cell_of(t) for t in range(24) if s >> t & 1})
        low = s & ((1 << 8) - 1)
        assert plain.count(low) == low.bit_count()


def test_detector_budget_prints_the_least_m_and_refuses_bad_options() -> None:
    done = run_cli("detector-budget", "--miss-rate", "0.1", "--steps", "1000", "--risk", "0.01")
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("misses m = 4:")  # 1000 * 0.1**5 is 0.01 exactly
    done = run_cli(
        "detector-budget", "--miss-rate", "0.5", "--steps", "4", "--risk", "0.3", "--json"
    )
    assert json.loads(done.stdout)["misses"] == 3  # 4 / 16 <= 0.3 < 4 / 8
    for option, args in (
        ("--miss-rate", ["--miss-rate", "1", "--steps", "5", "--risk", "0.1"]),
        ("--steps", ["--miss-rate", "0.2", "--steps", "0", "--risk", "0.1"]),
        ("--risk", ["--miss-rate", "0.2", "--steps", "5", "--risk", "0"]),
    ):
        done = run_cli("detector-budget", *args)
        assert done.returncode == 2 and option in done.stderr, done.stderr
        assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


def test_detector_budget_gives_k_star_at_m_and_at_zero(tmp_path: Path) -> None:
    world = tmp_path / "w.yaml"
    world.write_text(dump_world(dataclasses.replace(load_world(WORLDS / "paper5x5.yaml"))))
    args = ("--miss-rate", "0.5", "--steps", "1", "--risk", "0.3", str(world), "--json")
    done = run_cli("detector-budget", *args)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["misses"] == 1
    by_m = {e["misses"]: e["k_star"] for e in out["k_star"]}
    g = load_world(world).grid
    assert by_m == {0: Oracle(g, 0).k_star(), 1: Oracle(with_misses(g, 1), 1).k_star()}
