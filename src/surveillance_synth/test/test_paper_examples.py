"""The paper's 5x5 examples (Figures 1-5, Examples 1-12) as tests."""

from __future__ import annotations

import pytest

from surveillance_synth.abstraction.explore import build_abstract_game
from surveillance_synth.abstraction.partition import Partition, code_value, is_at
from surveillance_synth.check.verify import verify_counterexample, verify_strategy
from surveillance_synth.model import bitset
from surveillance_synth.model.belief import UNSEEN, BeliefModel
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize
from surveillance_synth.refinement.safety import refine_by
from synth_testlib import Cells, columns_partition, rows_partition


def test_figure_1b_transitions_and_visibility(paper: SurveillanceGame, cells: Cells) -> None:
    a0, t0 = paper.agent_initial, paper.target_initial
    assert (cells.cell[a0], cells.cell[t0]) == (4, 18)
    assert {cells.cell[a] for a in paper.agent_moves[a0]} == {3, 9}
    assert {cells.cell[t] for t in paper.target_moves[t0]} == {17, 19, 23}
    vis = {c: paper.vis(a0, cells.index[c]) for c in (17, 18, 19, 23)}
    assert vis == {17: False, 18: False, 19: True, 23: False}
    # T is the product: six successors of (4, 18)
    succ = {
        (cells.cell[a], cells.cell[t])
        for a in paper.agent_moves[a0]
        for t in paper.target_moves[t0]
    }
    assert succ == {(3, 17), (3, 19), (3, 23), (9, 17), (9, 19), (9, 23)}


def test_figure_2_belief_successors(paper: SurveillanceGame, cells: Cells) -> None:
    model = BeliefModel(paper)
    a0 = paper.agent_initial
    obs = dict(model.observations(a0, cells.mask(18)))
    assert {k if k == UNSEEN else cells.cell[k]: cells.cells(v) for k, v in obs.items()} == {
        19: {19},
        UNSEEN: {17, 23},
    }
    states = {
        (cells.cell[a2], frozenset(cells.cells(b)))
        for b in obs.values()
        for a2 in paper.agent_moves[a0]
    }
    assert states == {
        (3, frozenset({19})),
        (3, frozenset({17, 23})),
        (9, frozenset({19})),
        (9, frozenset({17, 23})),
    }


def test_figure_3_abstract_successors_with_row_partition(
    paper: SurveillanceGame, cells: Cells
) -> None:
    part = rows_partition(paper, cells)
    assert part.alpha(cells.mask(17, 23)) == 0b11000  # {Q4, Q5}
    assert cells.cells(part.gamma(0b11000)) == set(range(15, 25))
    game = build_abstract_game(paper, part)
    root_succ = set()
    for _obs, v in game.target_succ[0]:
        _, code = game.agent_states[v]
        for u in game.agent_succ[v]:
            a2, code2 = game.target_states[u]
            assert code2 == code
            belief = (
                cells.cell[code_value(code)]
                if is_at(code)
                else frozenset(q + 1 for q in range(len(part)) if code_value(code) >> q & 1)
            )
            root_succ.add((cells.cell[a2], belief))
    assert root_succ == {(3, 19), (9, 19), (3, frozenset({4, 5})), (9, frozenset({4, 5}))}


def test_example_6_counterexample_tree_for_g_p1(paper: SurveillanceGame, cells: Cells) -> None:
    """G p1 with the row partition: the target hides at once, and that is real."""
    result = synthesize(paper, parse_spec("G p1"), rows_partition(paper, cells))
    assert not result.realizable
    assert result.iterations == 0
    cex = result.counterexample
    assert cex is not None
    root = cex.initial
    assert cex.observations[root] is None and not cex.violates[root]  # unseen
    children = list(cex.next[root].values())
    assert {cells.cell[cex.agents[c]] for c in children} == {3, 9}
    assert all(
        {cells.cell[t] for t in bitset.members(cex.beliefs[c])} == {17, 23} for c in children
    )
    assert all(cex.violates[c] for c in children)
    assert verify_counterexample(paper, parse_spec("G p1"), cex).ok


def test_example_7_forward_propagation(paper: SurveillanceGame, cells: Cells) -> None:
    """Algorithm 1 annotates v1 with {17, 23} and v3 (agent from 3 to 2) with {16,18,22,24}."""
    model = BeliefModel(paper)
    v1 = dict(model.observations(cells.index[4], cells.mask(18)))[UNSEEN]
    assert cells.cells(v1) == {17, 23}
    v3 = dict(model.observations(cells.index[3], v1))[UNSEEN]
    assert cells.cells(v3) == {16, 18, 22, 24}
    assert model.unknown(cells.index[2], v3) == 4  # satisfies p5: spurious leaf


def test_example_8_split_by_the_leaf_belief(paper: SurveillanceGame, cells: Cells) -> None:
    part = columns_partition(paper, cells)
    both = part.alpha(part.gamma(0b11))
    refined = refine_by(part, [(both, cells.mask(16, 18, 22, 24))])
    assert {frozenset(cells.cells(b)) for b in refined.blocks} == {
        frozenset({16}),
        frozenset(cells.cells(part.blocks[0])) - {16},
        frozenset({18, 22, 24}),
        frozenset(cells.cells(part.blocks[1])) - {18, 22, 24},
    }
    assert refined.refines(part)


PAPER = {
    # spec: realizable, as the paper states (its rounds and blocks are compared in the
    # bench table, bench/synth.md: they depend on choices the paper leaves open)
    "G p5": True,
    "G p2": False,
    "GF p2": True,
}


@pytest.mark.parametrize("start", ["default", "columns"])
@pytest.mark.parametrize("text", list(PAPER))
def test_examples_9_to_12_realizability_by_cegar(
    paper: SurveillanceGame, cells: Cells, text: str, start: str
) -> None:
    spec = parse_spec(text)
    initial = None if start == "default" else columns_partition(paper, cells)
    result = synthesize(paper, spec, initial)
    realizable = PAPER[text]
    assert result.realizable is realizable
    exact = synthesize(paper, spec, Partition.singletons(paper.n_target))
    assert exact.realizable is realizable and exact.iterations == 0
    for before, after in zip(result.rounds, result.rounds[1:], strict=False):
        assert after.partition.refines(before.partition)
        assert len(after.partition) > len(before.partition)
    if realizable:
        assert result.strategy is not None
        verdict = verify_strategy(paper, result.strategy, spec)
        assert verdict.ok, verdict.message
    else:
        assert result.counterexample is not None
        assert verify_counterexample(paper, spec, result.counterexample).ok
    # the abstraction answers before the partition of singletons (the exact game)
    assert len(result.partition) < paper.n_target


def test_exact_game_strategy_is_winning_for_g_p5(paper: SurveillanceGame) -> None:
    from surveillance_synth.solve.solved_game import extract_strategy, solve_abstract_game

    spec = parse_spec("G p5")
    solved = solve_abstract_game(
        build_abstract_game(paper, Partition.singletons(paper.n_target)), spec
    )
    assert solved.realizable
    assert verify_strategy(paper, extract_strategy(solved), spec).ok
