"""Properties over random small games, specs and partitions (grids and graphs).

The structural properties and the CEGAR loop's agreement with the exact game run under
Hypothesis (synth_testlib's strategies, deterministic settings): a failing game shrinks
to a small one. A fixed corpus of 300 seeded cases, solved once for the module, checks
the same agreement and that the cases reach both answers and refinement.
"""

from __future__ import annotations

import random
from collections import deque
from dataclasses import dataclass

import pytest
from hypothesis import given
from hypothesis import strategies as st

from surveillance_synth.abstraction.explore import build_abstract_game
from surveillance_synth.abstraction.partition import Partition, code_value, is_at
from surveillance_synth.check.verify import verify_counterexample, verify_strategy
from surveillance_synth.model.belief import BeliefModel
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import Result, synthesize
from synth_testlib import (
    HYPOTHESIS_SETTINGS,
    games,
    partitions,
    random_graph_game,
    random_grid_game,
    random_partition,
    random_spec,
    specs,
)

CORPUS = range(300)


@HYPOTHESIS_SETTINGS
@given(data=st.data(), n=st.integers(1, 8))
def test_gamma_of_alpha_covers(data: st.DataObject, n: int) -> None:
    part = data.draw(partitions(n))
    for b in data.draw(st.lists(st.integers(1, (1 << n) - 1), min_size=1, max_size=20)):
        covered = part.gamma(part.alpha(b))
        assert covered & b == b
        assert (covered == b) == all(blk & b in (0, blk) for blk in part.blocks)


@HYPOTHESIS_SETTINGS
@given(data=st.data(), game=games())
def test_abstract_successors_overapproximate_concrete_ones(
    data: st.DataObject, game: SurveillanceGame
) -> None:
    """Every concrete belief run is matched step by step by an abstract run covering it."""
    part = data.draw(partitions(game.n_target))
    abstract = build_abstract_game(game, part)
    model = BeliefModel(game)
    index = {s: i for i, s in enumerate(abstract.target_states)}
    start = (game.agent_initial, 1 << game.target_initial, 0)
    seen = {start}
    queue = deque([start])
    while queue:
        a, b, u = queue.popleft()
        assert abstract.target_states[u][0] == a
        assert b & ~abstract.concretization[u] == 0
        succ = dict(abstract.target_succ[u])
        for obs, b2 in model.observations(a, b):
            assert obs in succ, (
                f"abstract game lacks observation {obs} at {abstract.target_states[u]}"
            )
            _, code = abstract.agent_states[succ[obs]]
            for a2 in game.agent_moves[a]:
                nxt = (a2, b2, index[(a2, code)])
                if nxt not in seen:
                    seen.add(nxt)
                    queue.append(nxt)


def check_cegar_answer(game: SurveillanceGame, text: str, result: Result, exact: Result) -> None:
    """The refinement loop's answer is the exact game's, its partitions refine round by
    round, and its strategy or counterexample checks out on the concrete game."""
    spec = parse_spec(text)
    assert exact.iterations == 0
    assert result.realizable == exact.realizable, (text, result.to_json()["rounds"])
    for before, after in zip(result.rounds, result.rounds[1:], strict=False):
        assert after.partition.refines(before.partition)
        assert len(after.partition) > len(before.partition)
    if result.realizable:
        assert result.strategy is not None
        verdict = verify_strategy(game, result.strategy, spec)
    else:
        assert result.counterexample is not None
        verdict = verify_counterexample(game, spec, result.counterexample)
    assert verdict.ok, (text, verdict.kind, verdict.message)


@HYPOTHESIS_SETTINGS
@given(data=st.data(), game=games(), text=specs())
def test_cegar_agrees_with_the_exact_game_on_random_small_games(
    data: st.DataObject, game: SurveillanceGame, text: str
) -> None:
    start = data.draw(st.none() | partitions(game.n_target))
    spec = parse_spec(text)
    result = synthesize(game, spec, start)
    check_cegar_answer(
        game, text, result, synthesize(game, spec, Partition.singletons(game.n_target))
    )


@dataclass
class Case:
    """A seeded case of the corpus, solved by refinement and exactly."""

    game: SurveillanceGame
    spec: str
    start: Partition | None
    result: Result
    exact: Result


def _case(seed: int) -> tuple[SurveillanceGame, str, Partition | None]:
    rng = random.Random(3000 + seed)
    game = random_grid_game(rng) if seed % 2 else random_graph_game(rng)
    spec = random_spec(rng)
    start = random_partition(rng, game.n_target) if rng.random() < 0.5 else None
    return game, spec, start


@pytest.fixture(scope="module")
def corpus() -> dict[int, Case]:
    """The seeded cases, each solved once for every test that reads them."""
    cases = {}
    for seed in CORPUS:
        game, text, start = _case(seed)
        spec = parse_spec(text)
        exact = synthesize(game, spec, Partition.singletons(game.n_target))
        cases[seed] = Case(game, text, start, synthesize(game, spec, start), exact)
    return cases


@pytest.mark.parametrize("seed", CORPUS)
def test_cegar_agrees_with_the_exact_game_and_its_answers_check_out(
    corpus: dict[int, Case], seed: int
) -> None:
    case = corpus[seed]
    check_cegar_answer(case.game, case.spec, case.result, case.exact)


def test_the_random_cases_cover_both_answers_and_refinement(corpus: dict[int, Case]) -> None:
    assert {case.result.realizable for case in corpus.values()} == {True, False}
    assert sum(case.result.iterations > 0 for case in corpus.values()) >= 30


@pytest.mark.parametrize("seed", range(40))
def test_same_input_same_strategy_file(corpus: dict[int, Case], seed: int) -> None:
    """A second solve of a corpus case gives the same strategy file and counterexample."""
    case = corpus[seed]
    again = synthesize(case.game, parse_spec(case.spec), case.start)
    assert (again.strategy is None) == (case.result.strategy is None)
    if again.strategy is not None and case.result.strategy is not None:
        assert again.strategy.to_json() == case.result.strategy.to_json()
    assert again.counterexample == case.result.counterexample


@HYPOTHESIS_SETTINGS
@given(game=games())
def test_beliefs_only_hold_target_locations(game: SurveillanceGame) -> None:
    abstract = build_abstract_game(game, Partition.respecting_labels(game))
    for (_, code), conc in zip(abstract.target_states, abstract.concretization, strict=True):
        assert conc >> game.n_target == 0
        if is_at(code):
            assert conc == 1 << code_value(code)


@HYPOTHESIS_SETTINGS
@given(game=games())
def test_default_partition_is_the_coarsest_that_respects_the_target_labels(
    game: SurveillanceGame,
) -> None:
    part = Partition.respecting_labels(game)
    assert all(part.respects(mask) for mask in game.target_labels.values())
    signatures = {
        tuple(bool(mask >> t & 1) for mask in game.target_labels.values())
        for t in range(game.n_target)
    }
    assert len(part) == len(signatures)
