"""Sets of locations and blocks as rows of packed 64-bit words, and sets of such rows.

The abstract game is explored a whole frontier at a time
(:mod:`surveillance_synth.abstraction.explore`), so its beliefs are kept as rows of
``uint64`` words (bit ``i`` of word ``i // 64``): a frontier is a matrix, a union over
the members of a set is a few table lookups per byte of the row (:class:`ByteUnion`),
and the states met so far are a hash set of rows that takes and answers a whole batch
at once (:class:`RowSet`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from surveillance_synth.model.arrays import Ints

Words = npt.NDArray[np.uint64]

_MIX = np.uint64(0x9E3779B97F4A7C15)
_MIX2 = np.uint64(0xBF58476D1CE4E5B9)


def width(n: int) -> int:
    """Words needed for a set over ``0 .. n-1`` (at least one)."""
    return max(1, (n + 63) // 64)


def pack(masks: Sequence[int], w: int) -> Words:
    """Python-int bitsets as a ``(len(masks), w)`` matrix of words."""
    raw = b"".join(m.to_bytes(8 * w, "little") for m in masks)
    return np.frombuffer(raw, dtype=np.uint64).reshape(len(masks), w).copy()


def unpack(row: Words) -> int:
    """One row of words as a Python-int bitset."""
    return int.from_bytes(np.ascontiguousarray(row, dtype=np.uint64).tobytes(), "little")


def members(rows: Words, n: int) -> tuple[Ints, Ints]:
    """The set bits of a matrix of rows: ``(row, bit)`` pairs, row-major, bits below ``n``."""
    bits = np.unpackbits(np.ascontiguousarray(rows).view(np.uint8), axis=1, bitorder="little")
    r, b = np.nonzero(bits[:, :n])
    return r.astype(np.int64), b.astype(np.int64)


def count(rows: Words) -> Ints:
    """The size of each row's set."""
    out: Ints = np.bitwise_count(rows).sum(axis=1, dtype=np.int64)
    return out


class ByteUnion:
    """``∪_{i ∈ S} image[i]`` for sets ``S`` given as rows, by one table per byte of S.

    ``image`` lists, for each element ``i`` of the domain, a Python-int bitset over the
    codomain. For byte ``k`` of a row the table holds the union of the images of the
    elements that byte selects, so a row of ``8 w`` bytes costs ``8 w`` lookups.
    """

    def __init__(self, image: Sequence[int], w_out: int) -> None:
        n = len(image)
        self.w_in = width(n)
        self.w_out = w_out
        n_bytes = 8 * self.w_in
        rows = pack(list(image) + [0] * (n_bytes * 8 - n), w_out)
        table = np.zeros((n_bytes, 256, w_out), dtype=np.uint64)
        for bit in range(8):
            has = (np.arange(256) >> bit & 1).astype(bool)
            table[:, has, :] |= rows[bit::8][:, None, :]
        # Skip bytes whose elements have empty images (and bytes past the domain).
        self.live = [k for k in range(n_bytes) if table[k].any()]
        self.table = table

    def __call__(self, rows: Words) -> Words:
        """The union of images of each row of ``rows`` (shape ``(N, w_in)``)."""
        out = np.zeros((rows.shape[0], self.w_out), dtype=np.uint64)
        as_bytes = np.ascontiguousarray(rows).view(np.uint8)
        for k in self.live:
            out |= self.table[k][as_bytes[:, k]]
        return out


class RowSet:
    """Distinct rows of ``w`` words numbered in the order they were first added.

    Open addressing with linear probing, all rows of a batch probed together: a row
    finding an empty slot claims it (one claimant of each slot wins, the others probe
    on and meet the winner's row there, so equal rows of one batch get one number).
    """

    def __init__(self, w: int, capacity: int = 1 << 12) -> None:
        self.w = w
        self.n = 0
        self._rows = np.zeros((capacity, w), dtype=np.uint64)
        self._bits = max(4, (2 * capacity - 1).bit_length())
        self._slots = np.full(1 << self._bits, -1, dtype=np.int64)

    def __len__(self) -> int:
        return self.n

    @property
    def rows(self) -> Words:
        """The rows, by number."""
        return self._rows[: self.n]

    def _hash(self, rows: Words) -> npt.NDArray[np.uint64]:
        h = rows[:, 0] * _MIX
        for j in range(1, self.w):
            h = (h ^ (h >> np.uint64(31)) ^ rows[:, j]) * _MIX2
        h ^= h >> np.uint64(29)
        return (h * _MIX) >> np.uint64(64 - self._bits)

    def _grow(self, need: int) -> None:
        if need > self._rows.shape[0]:
            cap = self._rows.shape[0]
            while cap < need:
                cap *= 2
            grown = np.zeros((cap, self.w), dtype=np.uint64)
            grown[: self.n] = self._rows[: self.n]
            self._rows = grown
        if 2 * need > self._slots.shape[0]:
            while 2 * need > (1 << self._bits):
                self._bits += 1
            self._slots = np.full(1 << self._bits, -1, dtype=np.int64)
            if self.n:
                self._place(self._rows[: self.n], np.arange(self.n, dtype=np.int64))

    def _place(self, rows: Words, ids: Ints) -> None:
        """Rehash distinct rows with known numbers."""
        mask = np.int64((1 << self._bits) - 1)
        slot = self._hash(rows).astype(np.int64)
        pending = np.arange(ids.size, dtype=np.int64)
        while pending.size:
            s = slot[pending]
            free = self._slots[s] < 0
            cand = pending[free]
            self._slots[s[free]] = ids[cand]
            won = self._slots[s[free]] == ids[cand]
            lost = np.concatenate((pending[~free], cand[~won]))
            slot[lost] = (slot[lost] + 1) & mask
            pending = lost

    def add(self, rows: Words) -> Ints:
        """The number of each row, adding the new ones; new numbers are ``n_before .. n``."""
        rows = np.ascontiguousarray(rows, dtype=np.uint64).reshape(-1, self.w)
        size = rows.shape[0]
        self._grow(self.n + size)
        mask = np.int64((1 << self._bits) - 1)
        slot = self._hash(rows).astype(np.int64)
        ids = np.full(size, -1, dtype=np.int64)
        pending = np.arange(size, dtype=np.int64)
        stored = self._rows
        while pending.size:
            s = slot[pending]
            cur = self._slots[s]
            occupied = cur >= 0
            p_occ, c_occ = pending[occupied], cur[occupied]
            same = (stored[c_occ] == rows[p_occ]).all(axis=1)
            ids[p_occ[same]] = c_occ[same]
            moving = p_occ[~same]
            slot[moving] = (slot[moving] + 1) & mask
            cand, s_free = pending[~occupied], s[~occupied]
            if cand.size:
                marker = -2 - cand
                self._slots[s_free] = marker
                won = self._slots[s_free] == marker
                winners = cand[won]
                new = np.arange(self.n, self.n + winners.size, dtype=np.int64)
                self.n += int(winners.size)
                stored[new] = rows[winners]
                self._slots[s_free[won]] = new
                ids[winners] = new
                # losers stay on their slot: next time they compare with the winner
                moving = np.concatenate((moving, cand[~won]))
            pending = moving
        return ids


class KeySet(RowSet):
    """A :class:`RowSet` of single non-negative integer keys."""

    def __init__(self, capacity: int = 1 << 12) -> None:
        super().__init__(1, capacity)

    def add_keys(self, keys: Ints) -> Ints:
        """The number of each key, adding the new ones."""
        return self.add(keys.astype(np.uint64).reshape(-1, 1))

    @property
    def keys(self) -> Ints:
        """The keys, by number."""
        return self.rows[:, 0].astype(np.int64)
