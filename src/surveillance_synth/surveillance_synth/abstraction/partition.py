"""Belief set abstraction (Section III): partitions, α and γ.

An abstraction partition Q = {Q_1..Q_n} of L_t gives abstract beliefs: sets of blocks,
kept as bitsets over block indices. ``α(L)`` is the set of blocks meeting ``L`` and
``γ(A)`` the union of the blocks in ``A`` (so ``γ(α(B)) ⊇ B``). The abstract game
α_Q(G) of Section III has states ``(a, t)`` (the target seen at ``t``) and ``(a, A)``;
from ``(a, A)`` the target is seen at some ``t ∈ post(γ(A)) ∩ vis(a)`` or hides, giving
``α(post(γ(A)) \\ vis(a))``; then the agent moves. That game is built in
:mod:`surveillance_synth.abstraction.abstract_game`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from surveillance_synth.formats.errors import PartitionError
from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame


class Partition:
    """An abstraction partition of the target locations ``0 .. n-1`` (Section III).

    Blocks are bitsets, ordered by their smallest location, so equal partitions have
    equal block numbers.
    """

    def __init__(self, blocks: Iterable[int], n: int) -> None:
        ordered = sorted((b for b in blocks if b), key=lambda b: (b & -b).bit_length())
        block_of = [-1] * n
        for q, block in enumerate(ordered):
            for t in bitset.members(block):
                block_of[t] = q
        self.n = n
        self.blocks: tuple[int, ...] = tuple(ordered)
        self.block_of: tuple[int, ...] = tuple(block_of)

    @classmethod
    def from_lists(
        cls, blocks: Sequence[Sequence[int]], n: int, where: str = "partition"
    ) -> Partition:
        """Validate blocks given as lists of locations: disjoint, non-empty, covering."""
        seen: dict[int, int] = {}
        masks = []
        if not isinstance(blocks, list):
            raise PartitionError(f"{where}: expected a list of blocks")
        for q, block in enumerate(blocks):
            if not isinstance(block, list) or not block:
                raise PartitionError(f"{where}[{q}]: expected a non-empty list of locations")
            mask = 0
            for t in block:
                if not isinstance(t, int) or isinstance(t, bool) or not 0 <= t < n:
                    raise PartitionError(f"{where}[{q}]: {t!r} is not a target location 0..{n - 1}")
                if t in seen:
                    raise PartitionError(
                        f"{where}[{q}]: location {t} is also in block {seen[t]} (blocks overlap)"
                    )
                seen[t] = q
                mask |= 1 << t
            masks.append(mask)
        missing = [t for t in range(n) if t not in seen]
        if missing:
            shown = ", ".join(map(str, missing[:10])) + (" ..." if len(missing) > 10 else "")
            raise PartitionError(f"{where}: does not cover target locations {shown}")
        return cls(masks, n)

    @classmethod
    def singletons(cls, n: int) -> Partition:
        """The finest partition: α_Q(G) is then the belief-set game itself."""
        return cls((1 << t for t in range(n)), n)

    @classmethod
    def respecting_labels(cls, game: SurveillanceGame) -> Partition:
        """The coarsest partition whose blocks agree on every target label (Section III)."""
        groups: dict[tuple[bool, ...], int] = {}
        labels = list(game.target_labels.values())
        for t in range(game.n_target):
            key = tuple(bool(mask >> t & 1) for mask in labels)
            groups[key] = groups.get(key, 0) | 1 << t
        return cls(groups.values(), game.n_target)

    def __len__(self) -> int:
        return len(self.blocks)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Partition) and self.blocks == other.blocks

    def __hash__(self) -> int:
        return hash(self.blocks)

    def __repr__(self) -> str:
        return f"Partition({self.to_lists()})"

    def alpha(self, locations: int) -> int:
        """α_Q(L): the set of blocks meeting the location set ``L`` (a bitset of blocks)."""
        out = 0
        block_of = self.block_of
        for t in bitset.members(locations):
            out |= 1 << block_of[t]
        return out

    def gamma(self, abstract: int) -> int:
        """γ(A): the union of the blocks in the abstract belief ``A``."""
        out = 0
        blocks = self.blocks
        for q in bitset.members(abstract):
            out |= blocks[q]
        return out

    def refines(self, other: Partition) -> bool:
        """Q ⪯ other: every block of this partition lies inside a block of ``other``."""
        return self.n == other.n and all(
            (block & ~other.blocks[other.block_of[(block & -block).bit_length() - 1]]) == 0
            for block in self.blocks
        )

    def meet(self, other: Partition) -> Partition:
        """The coarsest common refinement of two partitions of the same locations."""
        groups: dict[tuple[int, int], int] = {}
        for t in range(self.n):
            key = (self.block_of[t], other.block_of[t])
            groups[key] = groups.get(key, 0) | 1 << t
        return Partition(groups.values(), self.n)

    def respects(self, mask: int) -> bool:
        """Whether every block lies inside ``mask`` or outside it."""
        return all(block & mask in (0, block) for block in self.blocks)

    def to_lists(self) -> list[list[int]]:
        """The blocks as sorted lists of locations."""
        return [bitset.to_list(b) for b in self.blocks]


# Abstract beliefs of states are coded as ints: ``2*t`` for "seen at t" and
# ``2*A + 1`` for the set of blocks A.


def at_code(t: int) -> int:
    """The code of the abstract belief "target at t"."""
    return t << 1


def blocks_code(abstract: int) -> int:
    """The code of the abstract belief "one of the blocks in A"."""
    return abstract << 1 | 1


def is_at(code: int) -> bool:
    """Whether a belief code is "target at t"."""
    return not code & 1


def code_value(code: int) -> int:
    """The location of an "at" code, or the block set of a blocks code."""
    return code >> 1
