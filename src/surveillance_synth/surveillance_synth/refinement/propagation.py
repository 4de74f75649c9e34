"""Forward belief-set propagation over an abstract counterexample (Algorithms 1 and 3).

Each node of C_abstract is annotated with the concrete belief the agent really has when
the target follows the counterexample: the graph D has nodes ``(c, B)``, ``B ⊆ γ(A_c)``.
Following the belief-set game (CONTRACT §3, DESIGN): a seen move to ``t`` gives ``{t}``
if ``t ∈ post(B)``, an unseen move gives ``post(B) \\ vis(a)``; an empty result means the
concrete target cannot make the counterexample's move at all. On a tree this is
Algorithm 1's annotation; on a graph, nodes ``(c, B)`` met again are merged, which is
Algorithm 3's construction of D.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from surveillance_synth.belief import UNSEEN, BeliefModel
from surveillance_synth.counterexample import CounterexampleGraph


class PropagationLimitError(RuntimeError):
    """D grew past the node limit."""


@dataclass
class PropagationGraph:
    """The graph D: ``cnode[d]`` (a node of C_abstract), ``belief[d]`` (a concrete B).

    ``parent[d]`` is the BFS tree (so root paths are shortest); ``succ[d]`` lists D
    nodes per agent move; ``impossible`` lists nodes whose counterexample move the
    concrete target cannot make.
    """

    cex: CounterexampleGraph
    cnode: list[int] = field(default_factory=list)
    belief: list[int] = field(default_factory=list)
    parent: list[int] = field(default_factory=list)
    succ: list[list[int]] = field(default_factory=list)
    impossible: list[int] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.cnode)

    def path_to(self, d: int) -> list[int]:
        """The BFS path from the root to ``d``."""
        path = [d]
        while self.parent[path[-1]] >= 0:
            path.append(self.parent[path[-1]])
        return path[::-1]

    def agent(self, d: int) -> int:
        """The agent's location at D node ``d``."""
        return self.cex.solved.abstract.target_states[self.cex.state[self.cnode[d]]][0]


def propagate(
    cex: CounterexampleGraph, model: BeliefModel, limit: int = 2_000_000
) -> PropagationGraph:
    """Build D from the root ``(c_0, {t_init})``."""
    game = model.game
    d_graph = PropagationGraph(cex=cex)
    index: dict[tuple[int, int], int] = {}

    def node(c: int, b: int, parent: int) -> int:
        key = (c, b)
        d = index.get(key)
        if d is None:
            d = index[key] = len(d_graph.cnode)
            if d >= limit:
                raise PropagationLimitError(f"forward propagation exceeded {limit} nodes")
            d_graph.cnode.append(c)
            d_graph.belief.append(b)
            d_graph.parent.append(parent)
            d_graph.succ.append([])
        return d

    node(0, 1 << game.target_initial, -1)
    states = cex.solved.abstract.target_states
    k = 0
    while k < len(d_graph.cnode):
        c, b = d_graph.cnode[k], d_graph.belief[k]
        if not cex.leaf[c]:
            a = states[cex.state[c]][0]
            obs = cex.observation[c]
            post = model.post(b)
            b_next = post & (model.hidden[a] if obs == UNSEEN else 1 << obs)
            if b_next == 0:
                d_graph.impossible.append(k)
            else:
                d_graph.succ[k] = [node(child, b_next, k) for child in cex.children[c]]
        k += 1
    return d_graph


@dataclass
class Witness:
    """A path of D on which the agent does better than the counterexample claims.

    ``positions`` are D nodes from the root; ``loop_to`` (a lasso) is the position the
    last one moves back to. ``constraints[x]`` is a set ``S ⊇ B_x`` of target locations
    the abstract belief at position ``x`` must be confined to for the agent to win.
    """

    kind: str
    positions: list[int]
    constraints: dict[int, int]
    loop_to: int | None = None

    @property
    def size(self) -> int:
        """Number of positions on the path (prefix and cycle)."""
        return len(self.positions)
