"""Abstract counterexamples: the target's winning strategy in α_Q(G) (Sections IV-A, V-A).

For a safety objective the counterexample is a tree (Section IV-A): the target's move at each state
and every agent reply, down to states that violate the objective; for general objectives a graph
that may contain cycles (Section V-A). Here it is the target's winning strategy of
:mod:`surveillance_synth.solve.gr1` seen in the terms of the abstract game: at a target state ``u``
with memory ``i``, the moves the strategy allows, each an observation with the agent state it leads
to. Forward propagation (:mod:`.refinement.propagation`) unfolds it from the initial state, taking
at each node the first allowed move the concrete target can make, so the unfolded graph is both the
abstract counterexample and its annotation D.
"""

from __future__ import annotations

from dataclasses import dataclass

from surveillance_synth.solve.gr1 import TargetSolution
from surveillance_synth.solve.solved_game import SolvedGame


@dataclass(frozen=True)
class Move:
    """A target move of the counterexample: observation, agent state, new memory."""

    observation: int
    agent_state: int
    memory: int


class AbstractCounterexample:
    """The target's winning strategy in a solved abstract game that the agent loses."""

    def __init__(self, solved: SolvedGame) -> None:
        if solved.target is None:
            raise ValueError("the target does not win this abstract game")
        self.solved = solved
        self.target: TargetSolution = solved.target
        abstract = solved.abstract
        self._nt = len(abstract.target_states)
        self._observation: dict[int, dict[int, int]] = {}

    def is_leaf(self, u: int) -> bool:
        """Whether target state ``u`` violates a safety guarantee (a leaf, Section IV-A)."""
        return bool(self.solved.unsafe[u])

    def moves(self, u: int, memory: int) -> list[Move]:
        """The moves the strategy allows at target state ``u``, best first."""
        seen = self._observation.get(u)
        if seen is None:
            seen = self._observation[u] = {v: obs for obs, v in self.solved.abstract.target_succ[u]}
        out = []
        for node, m in self.target.moves(u, memory):
            v = node - self._nt
            out.append(Move(seen[v], v, m))
        return out

    def replies(self, agent_state: int) -> list[int]:
        """The target states the agent can move to from ``agent_state``."""
        return self.solved.abstract.agent_succ[agent_state]
