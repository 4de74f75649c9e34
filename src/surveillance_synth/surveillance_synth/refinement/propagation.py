"""Forward belief-set propagation over an abstract counterexample (Algorithms 1 and 3).

Each node of the abstract counterexample is annotated with the concrete belief the
agent really has when the target follows it: the graph D has nodes ``(u, i, B)`` (an
abstract target state, the target's memory, a concrete belief ``B ⊆ γ(A_u)``).
Following the belief-set game (CONTRACT §3, DESIGN): a seen move to ``t`` gives ``{t}``
if ``t ∈ post(B)``, an unseen move gives ``post(B) \\ vis(a)``; if that is empty, the
concrete target cannot make the move. Where the abstract strategy allows several
moves, the first one the concrete target can make is taken; when it can make none, the
node is recorded as impossible. On a tree this is Algorithm 1's annotation; on a graph,
nodes met again are merged, which is Algorithm 3's construction of D.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from surveillance_synth.model.belief import UNSEEN, BeliefModel
from surveillance_synth.refinement.abstract_counterexample import AbstractCounterexample, Move

#: Nodes of D expanded between two calls of the caller's check (the first at none).
CHECK_EVERY = 4096


class PropagationGraph:
    """The graph D, built breadth-first and on demand (:meth:`expand`).

    Per node ``d``: ``state[d]`` (abstract target state), ``memory[d]``, ``belief[d]``;
    once expanded, ``move[d]`` (the target's move, None for a leaf or an impossible
    node) and ``succ[d]`` (one node per agent move). ``parent[d]`` is the BFS tree, so
    root paths are shortest; ``impossible`` lists nodes where no allowed move is
    concretely possible.
    """

    def __init__(self, cex: AbstractCounterexample, model: BeliefModel) -> None:
        self.cex = cex
        self.model = model
        self.state: list[int] = []
        self.memory: list[int] = []
        self.belief: list[int] = []
        self.parent: list[int] = []
        self.move: list[Move | None] = []
        self.succ: list[list[int]] = []
        self.impossible: list[int] = []
        self.expanded = 0
        self._index: dict[tuple[int, int, int], int] = {}
        abstract = cex.solved.abstract
        self._states = abstract.target_states
        self._abstract = abstract
        self._node(0, 0, 1 << model.game.target_initial, -1)

    def __len__(self) -> int:
        return len(self.state)

    @property
    def complete(self) -> bool:
        """Whether every node of D has been expanded."""
        return self.expanded == len(self.state)

    def _node(self, u: int, i: int, b: int, parent: int) -> int:
        key = (u, i, b)
        d = self._index.get(key)
        if d is None:
            d = self._index[key] = len(self.state)
            self.state.append(u)
            self.memory.append(i)
            self.belief.append(b)
            self.parent.append(parent)
            self.move.append(None)
            self.succ.append([])
        return d

    def expand(self, until: int, check: Callable[[], None] | None = None) -> None:
        """Expand nodes in BFS order until ``until`` are expanded or D is complete."""
        cex, model = self.cex, self.model
        while self.expanded < min(until, len(self.state)):
            if check is not None and not self.expanded % CHECK_EVERY:
                check()
            k = self.expanded
            self.expanded += 1
            u, b = self.state[k], self.belief[k]
            if cex.is_leaf(u):
                continue
            a = self._states[u][0]
            post = model.post(b)
            hidden = post & model.hidden[a]
            for mv in cex.moves(u, self.memory[k]):
                b_next = hidden if mv.observation == UNSEEN else post & (1 << mv.observation)
                if b_next:
                    self.move[k] = mv
                    self.succ[k] = [
                        self._node(w, mv.memory, b_next, k) for w in cex.replies(mv.agent_state)
                    ]
                    break
            else:
                self.impossible.append(k)

    def path_to(self, d: int) -> list[int]:
        """The BFS path from the root to ``d``."""
        path = [d]
        while self.parent[path[-1]] >= 0:
            path.append(self.parent[path[-1]])
        return path[::-1]

    def agent(self, d: int) -> int:
        """The agent's location at D node ``d``."""
        return self._states[self.state[d]][0]

    def code(self, d: int) -> int:
        """The abstract belief code at D node ``d``."""
        return self._states[self.state[d]][1]

    def abstract_region(self, d: int) -> int:
        """γ of the abstract belief at D node ``d``."""
        return self._abstract.gamma_of_code(self.code(d))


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
