"""The belief-set game structure G_belief of Section II-B (CONTRACT §3), on bitsets.

A belief state is ``(a, B)`` with ``B`` a non-empty set of target locations. From it the
target moves first: with ``P = post(B)`` it either shows itself at some ``t`` in
``P ∩ vis(a)`` (the belief becomes ``{t}``) or stays hidden, when ``P \\ vis(a)`` is not
empty (the belief becomes that set). The agent then moves to some ``a'`` in
``agent.moves[a]``. ``(a, B) ⊨ p_K`` iff at most K cells of ``B`` are out of sight from
``a``. Atoms of the spec and assumptions are evaluated at belief states.
"""

from __future__ import annotations

from collections.abc import Iterator

from surveillance_synth.model import bitset
from surveillance_synth.model.cells import CellCount
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import Atom

#: The observation "target not seen" (a seen observation is the target's location).
UNSEEN = -1


def observation_key(obs: int) -> str:
    """The strategy file's key of an observation (CONTRACT §4): ``seen:<t>`` or ``unseen``."""
    return "unseen" if obs == UNSEEN else f"seen:{obs}"


class BeliefModel:
    """Successor and predicate computations of G_belief for one game."""

    def __init__(self, game: SurveillanceGame) -> None:
        self.game = game
        self.post_mask = game.post_masks()
        self.visible = game.visible
        self.hidden = tuple(game.all_targets & ~v for v in game.visible)
        counter = CellCount(game)
        #: the cell count of ``target.cells`` (CONTRACT §3); None: one cell per location
        self.cells: CellCount | None = None if counter.identity else counter

    def post(self, belief: int) -> int:
        """succ_t(B): every location the target can move to from a location in ``B``."""
        out = 0
        post_mask = self.post_mask
        for t in bitset.members(belief):
            out |= post_mask[t]
        return out

    def observations(self, a: int, belief: int) -> Iterator[tuple[int, int]]:
        """The target's moves from ``(a, B)`` as ``(observation, B')`` (Section II-B)."""
        p = self.post(belief)
        for t in bitset.members(p & self.visible[a]):
            yield t, 1 << t
        unseen = p & self.hidden[a]
        if unseen:
            yield UNSEEN, unseen

    def successor(self, belief: int, a: int, seen: int | None) -> int:
        """The belief after the target moves and the agent at ``a`` observes (Section II-B).

        ``seen`` is the target's location when in sight, None when not. The answer is 0
        when the evidence is impossible from ``belief`` (a sighting out of reach or out
        of sight, or "not seen" with every reachable location in sight).
        """
        p = self.post(belief)
        if seen is None:
            return p & self.hidden[a]
        return 1 << seen if p >> seen & self.visible[a] >> seen & 1 else 0

    def unknown(self, a: int, belief: int) -> int:
        """|{cells[t] : t ∈ B, not vis(a, t)}|, the quantity p_K bounds (CONTRACT §3)."""
        if self.cells is None:
            return (belief & self.hidden[a]).bit_count()
        return self.cells.count(belief & self.hidden[a])

    def holds(self, atom: Atom, a: int, belief: int) -> bool:
        """``(a, B) ⊨ atom`` for a guarantee atom (p_K or an agent label)."""
        if atom.k is not None:
            return self.unknown(a, belief) <= atom.k
        assert atom.label is not None
        inside = a in self.game.agent_labels[atom.label]
        return inside != atom.negated

    def assumption_holds(self, label: str, belief: int) -> bool:
        """``GF label`` assumption at ``(a, B)``: ``B`` meets the target label."""
        return bool(belief & self.game.target_labels[label])
