"""The frontier builder builds the same abstract game as the reference builder."""

from __future__ import annotations

import random

import numpy as np
import pytest

from surveillance_synth.abstraction.explore import build_abstract_game
from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.abstraction.reference import build_abstract_game_reference
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.solve.solved_game import encode, safety_allowance, solve_abstract_game
from synth_testlib import random_graph_game, random_grid_game, random_partition, random_spec


def random_case(seed: int) -> tuple[SurveillanceGame, Partition, random.Random]:
    """A seeded random game and partition (singletons for some small games)."""
    rng = random.Random(7000 + seed)
    kind = seed % 3
    if kind == 0:
        game = random_graph_game(rng)
    elif kind == 1:
        game = random_grid_game(rng)
    else:
        game = random_grid_game(rng, sides=(4, 6), speeds=(1, 2, 3))
    exact = game.n_target <= 12 and rng.random() < 0.35
    part = Partition.singletons(game.n_target) if exact else random_partition(rng, game.n_target)
    return game, part, rng


@pytest.mark.parametrize("seed", range(300))
def test_the_three_builders_agree(seed: int) -> None:
    """Frontier (numpy), compiled and reference builders: the same game, and the numpy
    and compiled solvers the same answer as the reference game's."""
    game, part, rng = random_case(seed)
    ref = build_abstract_game_reference(game, part)
    assert ref.target_states[0] == (game.agent_initial, 2 * game.target_initial)
    conc_ref = dict(zip(ref.target_states, ref.concretization, strict=True))
    spec = parse_spec(random_spec(rng))
    answer = solve_abstract_game(ref, spec).realizable
    for compiled in (False, True):
        built = build_abstract_game(game, part, compiled=compiled)
        assert built.target_states[0] == ref.target_states[0]
        assert built.n_target_states == ref.n_target_states
        assert built.n_agent_states == ref.n_agent_states
        assert built.n_edges == ref.n_edges
        assert built.signature() == ref.signature()
        assert dict(zip(built.target_states, built.concretization, strict=True)) == conc_ref
        solved = solve_abstract_game(built, spec, compiled=compiled)
        assert solved.graph.compiled is compiled
        assert solved.realizable == answer


def _pruned(seed: int) -> tuple[int, int]:
    """A random case's game built whole (reference) and not past its safety guarantees
    (both builders): the same answer, a state left unexpanded only where a safety
    guarantee fails; returns both games' target state counts."""
    game, part, rng = random_case(seed)
    spec = parse_spec(random_spec(rng))
    whole = build_abstract_game_reference(game, part)
    answer = solve_abstract_game(whole, spec).realizable
    allowance = safety_allowance(game, spec)
    built = []
    for compiled in (False, True):
        pruned = build_abstract_game(game, part, compiled=compiled, allowance=allowance)
        assert pruned.n_target_states <= whole.n_target_states
        assert solve_abstract_game(pruned, spec, compiled=compiled).realizable == answer
        built.append(pruned)
    assert built[0].signature() == built[1].signature()
    pruned = built[0]
    unsafe = encode(pruned, spec)[1][: pruned.n_target_states]
    stopped = np.diff(pruned.t_ptr) == 0
    assert not (stopped & ~unsafe).any()  # only a state past a safety guarantee stops
    assert allowance is not None or not stopped.any()
    return whole.n_target_states, pruned.n_target_states


@pytest.mark.parametrize("chunk", range(6))
def test_a_game_not_explored_past_its_safety_guarantees_has_the_same_answer(chunk: int) -> None:
    sizes = [_pruned(seed) for seed in range(50 * chunk, 50 * chunk + 50)]
    assert any(pruned < whole for whole, pruned in sizes)  # it does prune


def test_safety_allowance_is_the_least_k_and_minus_one_off_a_safe_label() -> None:
    game = random_grid_game(random.Random(5))
    label = next(iter(game.agent_labels), None)
    assert safety_allowance(game, parse_spec("GF p1")) is None
    allowance = safety_allowance(game, parse_spec("G p4 & G p2 & GF p1"))
    assert allowance is not None and set(allowance.tolist()) == {2}
    if label is not None:
        inside = game.agent_labels[label]
        allowance = safety_allowance(game, parse_spec(f"G p3 & G {label}"))
        assert allowance is not None
        assert all(allowance[a] == (3 if a in inside else -1) for a in range(game.n_agent))
