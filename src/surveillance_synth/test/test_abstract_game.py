"""The frontier builder builds the same abstract game as the reference builder."""

from __future__ import annotations

import random

import pytest

from surveillance_synth.abstract_game import build_abstract_game, build_abstract_game_reference
from surveillance_synth.abstraction import Partition
from surveillance_synth.spec import parse_spec
from surveillance_synth.synthesis import solve_abstract_game
from synth_testlib import random_graph_game, random_grid_game, random_partition, random_spec


@pytest.mark.parametrize("seed", range(300))
def test_fast_and_reference_builders_agree(seed: int) -> None:
    rng = random.Random(7000 + seed)
    kind = seed % 3
    if kind == 0:
        game = random_graph_game(rng)
    elif kind == 1:
        game = random_grid_game(rng)
    else:
        game = random_grid_game(rng, sides=(4, 6), speeds=(1, 2, 3))
    exact = game.n_target <= 10 and rng.random() < 0.3
    part = Partition.singletons(game.n_target) if exact else random_partition(rng, game.n_target)
    fast = build_abstract_game(game, part)
    ref = build_abstract_game_reference(game, part)
    assert (
        fast.target_states[0]
        == ref.target_states[0]
        == (game.agent_initial, 2 * game.target_initial)
    )
    assert len(fast.target_states) == len(ref.target_states)
    assert len(fast.agent_states) == len(ref.agent_states)
    assert fast.n_edges == ref.n_edges
    assert fast.signature() == ref.signature()
    conc_fast = dict(zip(fast.target_states, fast.concretization, strict=True))
    conc_ref = dict(zip(ref.target_states, ref.concretization, strict=True))
    assert conc_fast == conc_ref
    spec = parse_spec(random_spec(rng))
    assert solve_abstract_game(fast, spec).realizable == solve_abstract_game(ref, spec).realizable


@pytest.mark.parametrize("seed", range(300))
def test_compiled_and_frontier_builders_agree(seed: int) -> None:
    """The compiled explorer builds the reference builder's game too (and so the other)."""
    rng = random.Random(31000 + seed)
    kind = seed % 3
    if kind == 0:
        game = random_graph_game(rng)
    elif kind == 1:
        game = random_grid_game(rng)
    else:
        game = random_grid_game(rng, sides=(4, 6), speeds=(1, 2, 3))
    exact = game.n_target <= 12 and rng.random() < 0.4
    part = Partition.singletons(game.n_target) if exact else random_partition(rng, game.n_target)
    compiled = build_abstract_game(game, part, compiled=True)
    frontier = build_abstract_game(game, part, compiled=False)
    ref = build_abstract_game_reference(game, part)
    assert compiled.target_states[0] == ref.target_states[0]
    assert compiled.n_edges == frontier.n_edges == ref.n_edges
    assert compiled.signature() == frontier.signature() == ref.signature()
    assert dict(zip(compiled.target_states, compiled.concretization, strict=True)) == dict(
        zip(ref.target_states, ref.concretization, strict=True)
    )
