"""The antichain engine's hot loops on compiled rows of words (Sections II-B, V).

The engine keeps beliefs as Python integers (bitsets); its quadratic loops, the subset
tests of :func:`~surveillance_synth.solve.antichains.families.maximal` and
:func:`~surveillance_synth.solve.antichains.families.covers` and the byte-table lookups
of ``pre∀``, run here on rows of 64-bit words through the numba kernels of
:mod:`surveillance_synth.kernels.antichains`. Every operation gives exactly what the
pure-Python one gives (same sets in the same order, the same work counted and the
caller's check at the same points), so the same input takes the same path and gives the
same strategy file with or without numba; small inputs, where a kernel call costs more
than the loop, stay in Python.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from surveillance_synth.kernels.constants import KEPT, LARGER, WORK
from surveillance_synth.model.arrays import Ints, Words

#: Subset tests below which a loop stays in Python (a kernel call and the conversion of
#: its rows cost about as much as this many tests of Python integers).
SMALL = 64
#: Rows of families kept for reuse, in all (by identity: a family is an immutable tuple;
#: 2M rows of six words are 96 MB).
CACHE = 1 << 21
#: :func:`~.families.maximal` calls its check every this many sets.
CHECK_EVERY = 1024


#: How a kernel's work is counted: the work to add, and the caller's check.
Counted = tuple[Callable[[int], None], Callable[[], None]]


def order(b: int) -> tuple[int, int]:
    """The engine's order of beliefs: largest first, then by value."""
    return -b.bit_count(), b


class CompiledBeliefs:
    """Beliefs of ``n_target`` locations as rows, and the kernels on them.

    ``full`` is every location, ``table`` the byte table of ``pre∀``
    (:meth:`~.families.BeliefFamilies.pre_all`).
    """

    def __init__(
        self,
        kernels: dict[str, Callable[..., Any]],
        n_target: int,
        full: int,
        table: list[list[int]],
    ) -> None:
        self.words = (n_target + 63) // 64
        self.nbytes = 8 * self.words
        self.width = (n_target + 7) // 8
        self._keep = kernels["keep_maximal"]
        self._covered = kernels["covered_rows"]
        self._pre_all = kernels["pre_all_rows"]
        self._sizes = kernels["row_sizes"]
        self._merged = kernels["merged"]
        self.full = self.rows([full])[0]
        empty = np.zeros((0, 256, self.words), dtype=np.uint64)
        self.table = np.stack([self.rows(row) for row in table]) if table else empty
        self._cache: dict[int, tuple[tuple[int, ...], Words]] = {}
        self._cached_rows = 0

    def rows(self, beliefs: Sequence[int]) -> Words:
        """``beliefs`` as rows of words (a writable array)."""
        nb = self.nbytes
        data = bytearray(b"".join([b.to_bytes(nb, "little") for b in beliefs]))
        return np.frombuffer(data, dtype="<u8").reshape(len(beliefs), self.words)

    def ints(self, rows: Words) -> list[int]:
        """Rows back as integers."""
        data, nb = rows.tobytes(), self.nbytes
        return [int.from_bytes(data[i : i + nb], "little") for i in range(0, len(data), nb)]

    def cached(self, family: tuple[int, ...]) -> Words:
        """The rows of ``family``, converted once while it is in use.

        Kept by identity (the cache holds the tuple, so its id is not reused), up to
        :data:`CACHE` rows in all, the least recently used given up first.
        """
        kept = self._kept(family)
        if kept is not None:
            self._cache[id(family)] = self._cache.pop(id(family))  # the newest now
            return kept
        rows = self.rows(family)
        self.remember(family, rows)
        return rows

    def _kept(self, beliefs: Sequence[int]) -> Words | None:
        """The rows kept for ``beliefs`` if it is a family in the cache."""
        hit = self._cache.get(id(beliefs))
        return hit[1] if hit is not None and hit[0] is beliefs else None

    def remember(self, family: tuple[int, ...], rows: Words) -> tuple[int, ...]:
        """``family``, its ``rows`` kept for :meth:`cached` (a tuple made from them)."""
        if len(rows) > CACHE:
            return family
        replaced = self._cache.pop(id(family), None)
        if replaced is not None:
            self._cached_rows -= len(replaced[1])
        while self._cached_rows + len(rows) > CACHE:
            _, dropped = self._cache.pop(next(iter(self._cache)))  # the least recently used
            self._cached_rows -= len(dropped)
        self._cache[id(family)] = (family, rows)
        self._cached_rows += len(rows)
        return family

    def rows_of(self, beliefs: Sequence[int]) -> Words:
        """The rows of ``beliefs``: those kept if it is a family in use, else converted."""
        kept = self._kept(beliefs)
        return kept if kept is not None else self.rows(beliefs)

    def sorted_unique(self, rows: Words) -> tuple[Words, Ints, int]:
        """The distinct rows in :func:`order` (empty last), their sizes, how many are distinct.

        Value order is the integers': the highest word decides first.
        """
        perm, sizes = self._ordered(rows)
        rows, sizes = rows[perm], sizes[perm]
        if len(rows) > 1:
            distinct = np.ones(len(rows), dtype=np.bool_)
            distinct[1:] = np.any(rows[1:] != rows[:-1], axis=1)
            rows, sizes = rows[distinct], sizes[distinct]
        return rows, sizes, len(rows)

    def _ordered(self, rows: Words) -> tuple[Ints, Ints]:
        """The permutation putting ``rows`` in :func:`order`, and their sizes (unpermuted)."""
        sizes = self._sizes(rows)
        return np.lexsort((*(rows[:, w] for w in range(self.words)), -sizes)), sizes

    def maximal(self, rows: Words, counted: Counted | None) -> tuple[int, ...]:
        """The maximal non-empty sets among ``rows`` (as :func:`~.families.maximal`).

        ``counted``: a function adding work and the check, called as the Python loop
        calls them (work first, then the check, every :data:`CHECK_EVERY` sets).
        """
        return self.maximal_sorted(self.sorted_unique(rows), counted)

    def maximal_sorted(
        self, unique: tuple[Words, Ints, int], counted: Counted | None
    ) -> tuple[int, ...]:
        """:meth:`maximal` of rows :meth:`sorted_unique` gave."""
        rows, sizes, _ = unique
        n = len(rows) - int(len(rows) > 0 and sizes[-1] == 0)  # the empty set is not kept
        kept = np.empty(n, dtype=np.int64)
        state = np.array([0, 0, -1, 0], dtype=np.int64)
        if counted is None:
            self._keep(rows, sizes, kept, state, 0, n, self.width)
        else:
            add, check = counted
            for start in range(0, n, CHECK_EVERY):
                first = (1 + int(state[LARGER])) * self.width  # the work before the check
                add(first)
                check()
                state[WORK] = 0
                self._keep(rows, sizes, kept, state, start, min(n, start + CHECK_EVERY), self.width)
                add(int(state[WORK]) - first)
        chosen = rows[kept[: state[KEPT]]]
        return self.remember(tuple(self.ints(chosen)), chosen)

    def uncovered(
        self, family: tuple[int, ...], beliefs: Sequence[int], *, keep: bool = True
    ) -> list[int]:
        """The beliefs not in the downward closure of ``family`` (its rows kept if ``keep``)."""
        rows = self.cached(family) if keep else self.rows_of(family)
        mask = self._covered(rows, self.rows_of(beliefs)).tolist()
        return [b for b, c in zip(beliefs, mask, strict=True) if not c]

    def merge(self, kept: tuple[int, ...], new: tuple[int, ...]) -> tuple[int, ...]:
        """The maximal sets of antichains ``kept`` and ``new`` together, in :func:`order`.

        ``kept`` is in :func:`order` (as every family is): one kernel call finds the new
        sets left uncovered and the kept ones they cover, and puts the rest in order.
        """
        source, rows = self._merged(self.cached(kept), self.rows_of(new))
        if not len(source):
            return kept
        ints = tuple([kept[i] if i >= 0 else new[-1 - i] for i in source.tolist()])
        return self.remember(ints, rows)

    def covers(self, family: tuple[int, ...], belief: int) -> bool:
        """Whether ``belief`` is in the downward closure of ``family``."""
        return bool(self._covered(self.cached(family), self.rows([belief]))[0])

    def pre_all(self, insides: Iterable[int], visible: int, told: int) -> Words:
        """``pre∀((m \\ visible) ∪ (told ∩ visible))`` for each ``m`` of ``insides`` (rows)."""
        w = self.rows(list(insides))
        v, t = self.rows([visible])[0], self.rows([told])[0]
        out: Words = self._pre_all((w & ~v) | (t & v), self.table, self.full)
        return out
