"""Properties over hundreds of seeded random games and specs (grids and graphs)."""

from __future__ import annotations

import random
from collections import deque

import pytest

from surveillance_synth.abstraction.explore import build_abstract_game
from surveillance_synth.abstraction.partition import Partition, code_value, is_at
from surveillance_synth.check.verify import verify_counterexample, verify_strategy
from surveillance_synth.model.belief import BeliefModel
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize
from synth_testlib import random_graph_game, random_grid_game, random_partition, random_spec

SEEDS = range(150)


def make_game(seed: int) -> SurveillanceGame:
    rng = random.Random(seed)
    return random_grid_game(rng) if seed % 2 else random_graph_game(rng)


@pytest.mark.parametrize("seed", SEEDS)
def test_gamma_of_alpha_covers(seed: int) -> None:
    rng = random.Random(1000 + seed)
    game = make_game(seed)
    n = game.n_target
    part = random_partition(rng, n)
    for _ in range(20):
        b = rng.getrandbits(n) or 1
        covered = part.gamma(part.alpha(b))
        assert covered & b == b
        assert (covered == b) == all(blk & b in (0, blk) for blk in part.blocks)


@pytest.mark.parametrize("seed", SEEDS)
def test_abstract_successors_overapproximate_concrete_ones(seed: int) -> None:
    """Every concrete belief run is matched step by step by an abstract run covering it."""
    rng = random.Random(2000 + seed)
    game = make_game(seed)
    part = random_partition(rng, game.n_target)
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


def _case(seed: int) -> tuple[SurveillanceGame, str, Partition | None]:
    rng = random.Random(3000 + seed)
    game = make_game(seed)
    spec = random_spec(rng)
    start = random_partition(rng, game.n_target) if rng.random() < 0.5 else None
    return game, spec, start


@pytest.mark.parametrize("seed", range(300))
def test_cegar_agrees_with_the_exact_game_and_its_answers_check_out(seed: int) -> None:
    game, text, start = _case(seed)
    spec = parse_spec(text)
    result = synthesize(game, spec, start)
    exact = synthesize(game, spec, Partition.singletons(game.n_target))
    assert exact.iterations == 0
    assert result.realizable == exact.realizable, (text, result.to_json()["rounds"])
    for before, after in zip(result.rounds, result.rounds[1:], strict=False):
        assert after.partition.refines(before.partition)
        assert len(after.partition) > len(before.partition)
    if result.realizable:
        assert result.strategy is not None
        verdict = verify_strategy(game, result.strategy, spec)
        assert verdict.ok, (text, verdict.kind, verdict.message)
    else:
        assert result.counterexample is not None
        verdict = verify_counterexample(game, spec, result.counterexample)
        assert verdict.ok, (text, verdict.kind, verdict.message)


def test_the_random_cases_cover_both_answers_and_refinement() -> None:
    answers = set()
    refined = 0
    for seed in range(300):
        game, text, start = _case(seed)
        result = synthesize(game, parse_spec(text), start)
        answers.add(result.realizable)
        refined += result.iterations > 0
    assert answers == {True, False}
    assert refined >= 30


def test_same_input_same_strategy_file() -> None:
    game, text, start = _case(7)
    for seed in range(40):
        game, text, start = _case(seed)
        a = synthesize(game, parse_spec(text), start)
        b = synthesize(game, parse_spec(text), start)
        assert (a.strategy is None) == (b.strategy is None)
        if a.strategy is not None and b.strategy is not None:
            assert a.strategy.to_json() == b.strategy.to_json()
        assert a.counterexample == b.counterexample


def test_beliefs_only_hold_target_locations() -> None:
    for seed in range(50):
        game = make_game(seed)
        abstract = build_abstract_game(game, Partition.respecting_labels(game))
        for (_, code), conc in zip(abstract.target_states, abstract.concretization, strict=True):
            assert conc >> game.n_target == 0
            if is_at(code):
                assert conc == 1 << code_value(code)


@pytest.mark.parametrize("seed", range(40))
def test_default_partition_is_the_coarsest_that_respects_the_target_labels(seed: int) -> None:
    game = make_game(seed)
    part = Partition.respecting_labels(game)
    assert all(part.respects(mask) for mask in game.target_labels.values())
    signatures = {
        tuple(bool(mask >> t & 1) for mask in game.target_labels.values())
        for t in range(game.n_target)
    }
    assert len(part) == len(signatures)
