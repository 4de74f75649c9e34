"""The GR(1) solver on tiny hand-built game graphs with known answers."""

from __future__ import annotations

import numpy as np

from surveillance_synth.gr1 import GameGraph, solve_agent, solve_target


def graph(owner: str, edges: dict[int, list[int]]) -> GameGraph:
    """``owner[v]`` is 'a' (agent) or 't' (target); ``edges[v]`` the successors."""
    n = len(owner)
    ptr = np.concatenate(([0], np.cumsum([len(edges[v]) for v in range(n)]))).astype(np.int64)
    idx = np.asarray([w for v in range(n) for w in edges[v]], dtype=np.int64)
    return GameGraph(np.asarray([c == "a" for c in owner]), ptr, idx)


def mask(n: int, *nodes: int) -> np.ndarray:
    out = np.zeros(n, dtype=bool)
    out[list(nodes)] = True
    return out


def test_attractor_ranks_and_choices() -> None:
    # 0(t) -> 1, 2 ; 1(a) -> 3, 0 ; 2(a) -> 2 ; 3(t) -> 3
    g = graph("taat", {0: [1, 2], 1: [3, 0], 2: [2], 3: [3]})
    inset, rank, choice = g.attractor(True, mask(4, 3))
    assert list(inset) == [False, True, False, True]
    assert list(rank) == [-1, 1, -1, 0]
    assert choice[1] == 3
    inset_t, _, choice_t = g.attractor(False, mask(4, 2))
    assert list(inset_t) == [True, False, True, False]
    assert choice_t[0] == 2


def test_buchi_game_oracle() -> None:
    # The agent at 1 may go to the good node 3 or to 2, from which the target can trap it.
    # 0(t) -> 1 ; 1(a) -> 2, 3 ; 2(t) -> 4, 1 ; 3(t) -> 1 ; 4(a) -> 4
    g = graph("tatta", {0: [1], 1: [2, 3], 2: [4, 1], 3: [1], 4: [4]})
    good = [mask(5, 3)]
    trivial = [np.ones(5, dtype=bool)]
    agent = solve_agent(g, good, trivial)
    assert list(agent.winning) == [True, True, False, True, False]
    assert agent.choice[0][1] == 3
    target = solve_target(g, good, trivial)
    assert np.array_equal(target.winning, ~agent.winning)
    assert target.move(2, 0)[0] == 4


def test_an_assumption_the_target_cannot_keep_excuses_the_agent() -> None:
    # The target loops 0 <-> 1 forever, never visiting G (node 2) unless it wants;
    # assumption A = node 2 too: if the target never goes there, the agent wins anyway.
    # 0(t) -> 1, 2 ; 1(a) -> 0 ; 2(t) -> 3 ; 3(a) -> 0
    g = graph("tata", {0: [1, 2], 1: [0], 2: [3], 3: [0]})
    agent = solve_agent(g, [mask(4, 2)], [mask(4, 2)])
    assert agent.winning.all()
    agent_no_assumption = solve_agent(g, [mask(4, 2)], [np.ones(4, dtype=bool)])
    assert not agent_no_assumption.winning[0]
    target = solve_target(g, [mask(4, 2)], [np.ones(4, dtype=bool)])
    assert target.winning[0]
    assert target.move(0, 0)[0] == 1


def test_two_guarantees_need_memory() -> None:
    # The agent at hub 1 alternates between 2 (G_0) and 3 (G_1): memory picks the next.
    # 0(t) -> 1 ; 1(a) -> 2, 3 ; 2(t) -> 1 ; 3(t) -> 1
    g = graph("tatt", {0: [1], 1: [2, 3], 2: [1], 3: [1]})
    agent = solve_agent(g, [mask(4, 2), mask(4, 3)], [np.ones(4, dtype=bool)])
    assert agent.winning.all()
    assert agent.choice[0][1] == 2
    assert agent.choice[1][1] == 3
