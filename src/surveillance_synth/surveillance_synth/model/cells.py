"""Counting the distinct cells of a set of target locations: what ``p_K`` bounds (CONTRACT §3).

``(a, B) ⊨ p_K`` iff ``|{cells[t] : t ∈ B, t ∉ vis(a)}| <= K`` (Section II-C's
predicate, read over the map cells ``target.cells`` the locations stand for). Without
``target.cells`` every location is its own cell and the count is ``int.bit_count``. A
world whose detector may miss (``sensor: {misses: m}``, :mod:`.misses`) has ``m + 1``
copies of each cell; :class:`CellCount` folds a set onto the first copy of each of its
cells (one representative location per cell) and counts that.

Three layouts, found once per game: the identity (no folding), the world's layers
(location ``j * n + i`` is cell ``i`` after ``j`` misses: the ``n``-bit slices OR-ed
together), and any other map (each location mapped to the first location of its cell).
"""

from __future__ import annotations

import logging
from functools import cached_property

import numpy as np

from surveillance_synth.model import bitset, packed
from surveillance_synth.model.arrays import Ints
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.packed import Words

log = logging.getLogger(__name__)


class CellCount:
    """How many distinct cells a set of target locations meets, for one game.

    ``representative[t]`` is the first location standing for ``t``'s cell; ``n_cells``
    the number of distinct cells. :meth:`count` and :meth:`fold` take Python-int
    bitsets, :meth:`count_rows` packed rows (:mod:`.packed`).
    """

    def __init__(self, game: SurveillanceGame) -> None:
        n = game.n_target
        cells = game.target_cells
        first: dict[int, int] = {}
        rep = [first.setdefault(c, t) for t, c in enumerate(cells)] if cells else list(range(n))
        self.n = n
        self.representative: tuple[int, ...] = tuple(rep)
        self.n_cells = len(first) if cells else n
        self.identity = self.n_cells == n
        #: the layer width ``n_cells`` when location ``j * n_cells + i`` stands for cell ``i``
        self.layer: int | None = None
        if not self.identity and n % self.n_cells == 0:
            w = self.n_cells
            if all(rep[t] == t % w for t in range(n)):
                self.layer = w

    def fold(self, s: int) -> int:
        """``s`` with each location replaced by its cell's representative location."""
        if self.identity:
            return s
        if self.layer is not None:
            w = self.layer
            mask = (1 << w) - 1
            out = 0
            while s:
                out |= s & mask
                s >>= w
            return out
        rep = self.representative
        out = 0
        for t in bitset.members(s):
            out |= 1 << rep[t]
        return out

    def count(self, s: int) -> int:
        """``|{cells[t] : t ∈ s}|``."""
        if self.identity:
            return s.bit_count()
        return self.fold(s).bit_count()

    def cells_of(self, s: int) -> dict[int, int]:
        """The locations of ``s`` grouped by cell: representative location -> locations."""
        rep = self.representative
        out: dict[int, int] = {}
        for t in bitset.members(s):
            out[rep[t]] = out.get(rep[t], 0) | 1 << t
        return out

    @cached_property
    def fold_union(self) -> packed.ByteUnion | None:
        """:meth:`fold` for packed rows as byte tables (None for the identity)."""
        if self.identity:
            return None
        w = packed.width(self.n)
        return packed.ByteUnion([1 << r for r in self.representative], w)

    def fold_table(self) -> Words:
        """The byte tables of :attr:`fold_union` for the compiled explorer (a dummy when none)."""
        union = self.fold_union
        if union is None:
            return np.zeros((1, 256, packed.width(self.n)), np.uint64)
        return union.table

    def count_rows(self, rows: Words) -> Ints:
        """:meth:`count` of each packed row."""
        union = self.fold_union
        return packed.count(rows if union is None else union(rows))


def cell_count(game: SurveillanceGame) -> CellCount:
    """The :class:`CellCount` of ``game`` (built once per call: keep it)."""
    return CellCount(game)
