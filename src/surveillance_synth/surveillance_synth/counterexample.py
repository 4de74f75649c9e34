"""Abstract counterexamples: the target's winning strategy in α_Q(G) (Sections IV-A, V-A).

For a safety objective the counterexample is a tree (Section IV-A): the target's move
at each state and every agent reply, down to states violating the objective. For
general objectives it is a graph that may contain cycles (Section V-A). Both are
built here as the same finite graph: nodes are target states paired with the target's
memory (the assumption it pursues), each with the target's chosen observation and one
successor per agent move; leaves are abstract states that violate a safety guarantee.
"""

from __future__ import annotations

from dataclasses import dataclass

from surveillance_synth.synthesis import SolvedGame


@dataclass
class CounterexampleGraph:
    """C_abstract, the target's strategy unfolded from the initial state.

    ``state[c]`` is a target state of α_Q(G) and ``leaf[c]`` whether it violates safety;
    inner nodes have the chosen ``observation[c]``, the ``agent_state[c]`` it leads to and
    ``children[c]``, one per agent move in the order of ``agent.moves``.
    """

    solved: SolvedGame
    state: list[int]
    memory: list[int]
    leaf: list[bool]
    observation: list[int]
    agent_state: list[int]
    children: list[list[int]]

    def __len__(self) -> int:
        return len(self.state)


def extract_counterexample(solved: SolvedGame) -> CounterexampleGraph:
    """The target's winning strategy from the initial state, unfolded into C_abstract."""
    target = solved.target
    if target is None:
        raise ValueError("the target does not win this abstract game")
    abstract = solved.abstract
    nt = len(abstract.target_states)
    index = {(0, 0): 0}
    order = [(0, 0)]
    leaf: list[bool] = []
    observation: list[int] = []
    agent_state: list[int] = []
    children: list[list[int]] = []
    k = 0
    while k < len(order):
        u, i = order[k]
        k += 1
        if solved.unsafe[u]:
            leaf.append(True)
            observation.append(0)
            agent_state.append(-1)
            children.append([])
            continue
        v_node, i_next = target.move(u, i)
        v = v_node - nt
        obs = next(o for o, w in abstract.target_succ[u] if w == v)
        kids = []
        for w in abstract.agent_succ[v]:
            key = (w, i_next)
            if key not in index:
                index[key] = len(order)
                order.append(key)
            kids.append(index[key])
        leaf.append(False)
        observation.append(obs)
        agent_state.append(v)
        children.append(kids)
    return CounterexampleGraph(
        solved=solved,
        state=[u for u, _ in order],
        memory=[i for _, i in order],
        leaf=leaf,
        observation=observation,
        agent_state=agent_state,
        children=children,
    )
