"""The fast path builds the same abstract game as the reference path."""

from __future__ import annotations

import random

import pytest

from surveillance_synth.abstraction import Partition, build_abstract_game_reference
from surveillance_synth.fast_abstraction import build_abstract_game
from surveillance_synth.gridworld import GridWorld
from surveillance_synth.spec import parse_spec
from surveillance_synth.synthesis import solve_abstract_game
from synth_testlib import random_graph_game, random_grid_game, random_partition, random_spec


def bigger_world(rng: random.Random) -> GridWorld:
    rows, cols = rng.randint(4, 6), rng.randint(4, 6)
    obstacles = frozenset(c for c in range(rows * cols) if rng.random() < 0.2)
    free = [c for c in range(rows * cols) if c not in obstacles]
    agent, target = rng.sample(free, 2)
    return GridWorld(
        rows=rows,
        cols=cols,
        obstacles=obstacles,
        agent_start=agent,
        target_start=target,
        agent_speed=rng.choice([1, 2, 3]),
        agent_may_stay=rng.random() < 0.5,
        target_may_stay=rng.random() < 0.5,
        sensor_range=rng.choice([None, 2.0, 3.5]),
        agent_labels={"goal": frozenset(rng.sample(free, 1))},
        target_labels={"den": frozenset(rng.sample(free, 2))},
    )


@pytest.mark.parametrize("seed", range(300))
def test_fast_and_reference_builders_agree(seed: int) -> None:
    rng = random.Random(7000 + seed)
    kind = seed % 3
    if kind == 0:
        game = random_graph_game(rng)
    elif kind == 1:
        game = random_grid_game(rng)
    else:
        game = bigger_world(rng).to_game()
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
