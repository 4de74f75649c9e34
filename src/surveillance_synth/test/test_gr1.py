"""The GR(1) solver on tiny hand-built game graphs with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from surveillance_synth.solve.gr1 import GameGraph, solve_agent, solve_safety, solve_target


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
    inset, rank = g.attractor(True, mask(4, 3))
    choice = g.attractor_strategy(True, rank)
    assert list(inset) == [False, True, False, True]
    assert list(rank) == [-1, 1, -1, 0]
    assert choice[1] == 3
    inset_t, rank_t = g.attractor(False, mask(4, 2))
    choice_t = g.attractor_strategy(False, rank_t)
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


def random_graph(rng: np.random.Generator, n: int) -> GameGraph:
    """A random game graph: owners and 1-3 successors drawn at random."""
    owner = rng.random(n) < 0.5
    degrees = rng.integers(1, 4, size=n)
    ptr = np.concatenate(([0], np.cumsum(degrees))).astype(np.int64)
    idx = rng.integers(0, n, size=int(ptr[-1])).astype(np.int64)
    return GameGraph(owner, ptr, idx)


@pytest.mark.parametrize("seed", range(200))
def test_agent_and_target_fixpoints_are_complements(seed: int) -> None:
    # solve_abstract_game skips the agent's fixpoint when the target wins the initial
    # node, so the two must agree on every node of every game, not only where checked.
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 40))
    g = random_graph(rng, n)
    guarantees = [rng.random(n) < 0.3 for _ in range(int(rng.integers(1, 3)))]
    assumptions = [rng.random(n) < 0.4 for _ in range(int(rng.integers(0, 3)))]
    assumptions = assumptions or [np.ones(n, dtype=bool)]
    agent = solve_agent(g, guarantees, assumptions)
    target = solve_target(g, guarantees, assumptions)
    assert np.array_equal(target.winning, ~agent.winning)


@pytest.mark.parametrize("seed", range(100))
def test_attractor_choices_descend_and_stay_inside(seed: int) -> None:
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.integers(2, 40))
    g = random_graph(rng, n)
    goal = rng.random(n) < 0.2
    for agent in (True, False):
        inset, rank = g.attractor(agent, goal)
        assert np.array_equal(inset, rank >= 0)
        choice = g.attractor_strategy(agent, rank)
        mine = g.agent_owned if agent else ~g.agent_owned
        for v in range(n):
            succ = g.successors(v)
            if rank[v] > 0 and mine[v]:
                assert choice[v] in succ and 0 <= rank[choice[v]] < rank[v]
            elif rank[v] > 0:
                assert all(0 <= rank[w] < rank[v] for w in succ)
            else:
                assert choice[v] == -1
            if not inset[v] and not goal[v]:
                # outside: the player cannot force entry in one step
                reach = [inset[w] for w in succ]
                assert not (any(reach) if mine[v] else all(reach))


@pytest.mark.parametrize("seed", range(200))
def test_stopping_at_the_initial_node_keeps_its_answer_and_strategy(seed: int) -> None:
    rng = np.random.default_rng(5000 + seed)
    n = int(rng.integers(2, 40))
    g = random_graph(rng, n)
    guarantees = [rng.random(n) < 0.3 for _ in range(int(rng.integers(1, 3)))]
    assumptions = [rng.random(n) < 0.4] if rng.random() < 0.5 else [np.ones(n, dtype=bool)]
    full = solve_agent(g, guarantees, assumptions)
    early = solve_agent(g, guarantees, assumptions, watch=0)
    assert bool(early.winning[0]) == bool(full.winning[0])
    assert early.complete == bool(full.winning[0])
    if full.winning[0]:
        assert np.array_equal(early.winning, full.winning)
        return
    target = solve_target(g, guarantees, assumptions, watch=0)
    assert target.winning[0]
    # The regions won so far are closed: from a won node the target has a winning move
    # that stays in them and every agent move does.
    for v in np.flatnonzero(target.winning):
        if g.agent_owned[v]:
            assert all(target.winning[w] for w in g.successors(v))
        else:
            assert all(target.winning[w] for w, _ in target.moves(int(v), 0))
            assert target.moves(int(v), 0)


@pytest.mark.parametrize("seed", range(300))
def test_compiled_and_numpy_loops_give_the_same_solutions(seed: int) -> None:
    """Same predecessors, CPre, attractor ranks, choices and strategies, both ways."""
    rng = np.random.default_rng(9000 + seed)
    n = int(rng.integers(2, 60))
    g = random_graph(rng, n)
    fast = GameGraph(g.agent_owned, g.succ_ptr, g.succ_idx, compiled=True)
    slow = GameGraph(g.agent_owned, g.succ_ptr, g.succ_idx, compiled=False)
    assert fast.compiled and not slow.compiled
    assert np.array_equal(fast.pred_ptr, slow.pred_ptr)
    assert np.array_equal(fast.pred_idx, slow.pred_idx)
    s = rng.random(n) < 0.4
    nodes = np.flatnonzero(rng.random(n) < 0.5)
    assert np.array_equal(
        fast.first_successor_among(nodes, s), slow.first_successor_among(nodes, s)
    )
    for agent in (True, False):
        assert np.array_equal(fast.cpre(agent, s), slow.cpre(agent, s))
        within = rng.random(n) < 0.8
        a_fast, a_slow = fast.attractor(agent, s, within), slow.attractor(agent, s, within)
        assert np.array_equal(a_fast[0], a_slow[0]) and np.array_equal(a_fast[1], a_slow[1])
        assert np.array_equal(
            fast.attractor_strategy(agent, a_fast[1]), slow.attractor_strategy(agent, a_slow[1])
        )
    guarantees = [rng.random(n) < 0.3 for _ in range(int(rng.integers(1, 3)))]
    assumptions = [rng.random(n) < 0.4 for _ in range(int(rng.integers(0, 3)))]
    assumptions = assumptions or [np.ones(n, dtype=bool)]
    ag_fast, ag_slow = (solve_agent(x, guarantees, assumptions) for x in (fast, slow))
    assert np.array_equal(ag_fast.winning, ag_slow.winning)
    for c_fast, c_slow in zip(ag_fast.choice, ag_slow.choice, strict=True):
        assert np.array_equal(c_fast, c_slow)
    t_fast, t_slow = (solve_target(x, guarantees, assumptions) for x in (fast, slow))
    assert np.array_equal(t_fast.winning, t_slow.winning)
    assert np.array_equal(t_fast.region, t_slow.region)
    for v in np.flatnonzero(t_fast.winning & ~g.agent_owned):
        assert t_fast.moves(int(v), 0) == t_slow.moves(int(v), 0)


@pytest.mark.parametrize("seed", range(200))
def test_safety_shortcut_is_the_gr1_fixpoint(seed: int) -> None:
    """One attractor gives the region GR(1) gives for "always safe" on a game that
    alternates between the players, as abstract games do (violations absorbing)."""
    rng = np.random.default_rng(12000 + seed)
    n = int(rng.integers(2, 40))
    owner = np.arange(n) % 2 == 1
    unsafe = (rng.random(n) < 0.2) & ~owner
    rows = [
        [v] if unsafe[v] else rng.choice(np.flatnonzero(owner != owner[v]), rng.integers(1, 4))
        for v in range(n)
    ]
    ptr = np.concatenate(([0], np.cumsum([len(r) for r in rows]))).astype(np.int64)
    idx = np.asarray([w for r in rows for w in r], dtype=np.int64)
    h = GameGraph(owner, ptr, idx)
    safety = solve_safety(h, unsafe)
    full = solve_agent(h, [~owner & ~unsafe], [np.ones(n, dtype=bool)])
    assert np.array_equal(safety.winning, full.winning)
    for v in np.flatnonzero(safety.winning & owner):
        assert safety.winning[safety.choice[0][v]] and safety.choice[0][v] in h.successors(v)
