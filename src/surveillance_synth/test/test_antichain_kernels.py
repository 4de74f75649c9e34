"""The antichain engine's compiled loops give exactly its pure-Python ones' results.

Same sets in the same order, the same work at the same checks, the same fixpoint and the
same proofs, on seeded random beliefs and games; every small input is sent through the
kernels (``SMALL`` 0). And the engine's turns inside a round's build.
"""

from __future__ import annotations

import random

import pytest

from surveillance_synth.check.verify import verify_strategy
from surveillance_synth.model.game import load_game
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement import antichain_race
from surveillance_synth.refinement.loop import synthesize
from surveillance_synth.solve.antichains import families, rows
from surveillance_synth.solve.antichains.families import BeliefFamilies, covers, maximal
from surveillance_synth.solve.antichains.fixpoint import AntichainSolver
from surveillance_synth.solve.antichains.proofs import counterexample_from, strategy_from
from synth_testlib import PAPER5X5, random_graph_game, random_grid_game, random_spec

pytest.importorskip("numba")


@pytest.fixture
def every_input_compiled(monkeypatch: pytest.MonkeyPatch) -> None:
    """No input is small enough to stay in Python."""
    monkeypatch.setattr(rows, "SMALL", 0)


def _belief_ops(rng: random.Random, compiled: bool) -> tuple[BeliefFamilies, list[int]]:
    game = random_grid_game(rng, sides=(8, 12))
    works: list[int] = []
    return BeliefFamilies(game, lambda: None, works.append, compiled=compiled), works


@pytest.mark.usefixtures("every_input_compiled")
@pytest.mark.parametrize("seed", range(30))
def test_the_kernels_keep_the_same_sets_in_the_same_order(seed: int) -> None:
    """``maximal``, ``covers``, ``merge`` and ``pre∀`` on beliefs of up to 144 bits."""
    fast, fast_works = _belief_ops(random.Random(seed), compiled=True)
    slow, slow_works = _belief_ops(random.Random(seed), compiled=False)
    assert fast.fast is not None and slow.fast is None
    rng = random.Random(f"beliefs-{seed}")
    n = fast.game.n_target
    for _ in range(20):
        dense = rng.choice((0.1, 0.5, 0.9))
        sets = [
            sum(1 << t for t in range(n) if rng.random() < dense)
            for _ in range(rng.randint(0, 3000 if rng.random() < 0.1 else 60))
        ]
        kept = fast.maximal(sets)
        assert kept == slow.maximal(sets) == maximal(sets)
        assert fast.work == slow.work and fast_works == slow_works
        queries = sets[: len(sets) // 2] + [rng.getrandbits(n) & fast.full for _ in range(20)]
        expected = [b for b in queries if not covers(kept, b)]
        assert fast.uncovered(kept, queries) == slow.uncovered(kept, queries) == expected
        assert [fast.covers(kept, b) for b in queries] == [covers(kept, b) for b in queries]
        more = sets[::3] + queries
        assert fast.merge(kept, more) == slow.merge(kept, more) == maximal([*sets, *more])
        a, told = rng.randrange(fast.game.n_agent), rng.getrandbits(n) & fast.full
        assert fast.maximal_pre(a, set(sets), told) == slow.maximal_pre(a, set(sets), told)
        assert fast.work == slow.work and fast_works == slow_works


def _solved(game, spec, compiled: bool | None):  # type: ignore[no-untyped-def]
    works: list[int] = []
    solver = AntichainSolver(game, spec, lambda: None, works.append, compiled=compiled)
    solution = solver.solve()
    if solution.realizable:
        proof = strategy_from(solution, solver).to_json()
    else:
        proof = None if spec.assumptions else counterexample_from(solution, solver).to_json()
    return solution, proof, works, solver.ops.work


@pytest.mark.usefixtures("every_input_compiled")
@pytest.mark.parametrize("seed", range(60))
def test_the_compiled_engine_gives_the_same_fixpoint_and_proofs(seed: int) -> None:
    """Seeded random games and specs: every family, level, proof and work count agree."""
    rng = random.Random(f"antichain-kernels-{seed}")
    game = random_grid_game(rng, sides=(3, 6)) if seed % 2 else random_graph_game(rng)
    spec = parse_spec(random_spec(rng))
    fast = _solved(game, spec, compiled=True)
    slow = _solved(game, spec, compiled=False)
    assert fast[0] == slow[0], (seed, spec.text)
    assert fast[1:] == slow[1:], (seed, spec.text)


@pytest.mark.usefixtures("every_input_compiled")
def test_the_loops_compiled_part_way_give_the_same_fixpoint_and_proofs(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """By default the engine starts in Python and loads the kernels at its first check
    past COMPILE_AFTER: the same families, proofs and work as the Python loops alone."""
    switched: list[int] = []
    compile_now = BeliefFamilies._compile

    def noted(self: BeliefFamilies) -> None:
        switched.append(self.work)
        compile_now(self)

    monkeypatch.setattr(BeliefFamilies, "_compile", noted)
    midway_runs = 0
    for seed in range(40):
        rng = random.Random(f"antichain-kernels-{seed}")
        game = random_grid_game(rng, sides=(3, 6)) if seed % 2 else random_graph_game(rng)
        spec = parse_spec(random_spec(rng))
        slow = _solved(game, spec, compiled=False)
        threshold = max(1, slow[3] // 2)
        monkeypatch.setattr(families, "COMPILE_AFTER", threshold)
        switched.clear()
        midway = _solved(game, spec, compiled=None)
        assert midway[0] == slow[0] and midway[1:] == slow[1:], (seed, spec.text)
        assert len(switched) <= 1 and all(threshold <= w <= slow[3] for w in switched)
        midway_runs += len(switched)
    assert midway_runs >= 10  # most runs changed loops part way


def test_the_race_takes_the_same_path_with_and_without_the_kernels(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The turns are counted in work: the same path and strategy file either way."""
    game, spec = random_grid_game(random.Random(3), sides=(6, 8)), parse_spec("GF p1")
    first = synthesize(game, spec)
    monkeypatch.setattr(BeliefFamilies, "__init__", _pure_init(BeliefFamilies.__init__))
    second = synthesize(game, spec)
    assert first.path == second.path
    assert first.realizable == second.realizable
    if first.strategy is not None and second.strategy is not None:
        assert first.strategy.to_json() == second.strategy.to_json()


def _pure_init(init):  # type: ignore[no-untyped-def]
    def pure(self, game, check, progress=None, *, compiled=None):  # type: ignore[no-untyped-def]
        init(self, game, check, progress, compiled=False)

    return pure


def test_the_engine_answers_inside_the_first_round(monkeypatch: pytest.MonkeyPatch) -> None:
    """Its turns come at the builders' progress checks, not only between rounds.

    No head start and a unit of refinement's work buying a billion of the engine's:
    with no round to refine after the first, only a turn inside it can answer.
    """
    monkeypatch.setattr(antichain_race, "HEAD_START", 0)
    monkeypatch.setattr(antichain_race, "ANTICHAIN_RATE", 1e9)
    game, spec = load_game(PAPER5X5), parse_spec("GF p1")
    result = synthesize(game, spec, max_rounds=0)
    assert result.path == "antichains"
    assert result.strategy is not None
    assert verify_strategy(game, result.strategy, spec).ok
