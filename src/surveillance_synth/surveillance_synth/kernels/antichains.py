"""The compiled inner loops of the antichain engine (numba), Sections II-B and V.

Beliefs are rows of 64-bit words (bit ``t`` of a belief is bit ``t % 64`` of word
``t // 64``). :mod:`surveillance_synth.solve.antichains.rows` converts the engine's
integers to rows and back and calls these; they give exactly the pure-Python loops'
results of :mod:`surveillance_synth.solve.antichains.families` (same sets, same order,
same work counted): a property test runs both.

Every function is compiled on first use and cached on disk beside this file.
"""
# mypy: disable-error-code="no-any-return"

from __future__ import annotations

import numba
import numpy as np

from surveillance_synth.kernels.constants import KEPT, LARGER, SIZE, WORK
from surveillance_synth.kernels.explorer import popcount
from surveillance_synth.model.arrays import Ints, Mask, Words

jit = numba.njit(cache=True, nogil=True)


@jit
def _inside(rows: Words, i: int, into: Words, j: int) -> bool:
    """Whether row ``i`` of ``rows`` is a subset of row ``j`` of ``into``."""
    for w in range(rows.shape[1]):  # noqa: SIM110 (a loop numba compiles; no generator)
        if rows[i, w] & ~into[j, w]:
            return False
    return True


@jit
def keep_maximal(  # noqa: PLR0917 (a compiled function takes its arrays by position)
    rows: Words, sizes: Ints, kept: Ints, state: Ints, start: int, stop: int, width: int
) -> None:
    """:func:`~surveillance_synth.solve.antichains.families.maximal` on rows ``start:stop``.

    ``rows`` are distinct, largest first (``sizes`` their sizes); a row is kept (its index
    appended to ``kept``) unless inside a kept row of a larger size. ``state`` carries the
    counts between calls (slots :data:`~surveillance_synth.kernels.constants.KEPT` ...)
    and adds ``(1 + larger) * width`` work a row, ``larger`` as it was before the row (as
    the Python loop counts it).
    """
    n_kept, n_larger, size, work = state[KEPT], state[LARGER], state[SIZE], state[WORK]
    for i in range(start, stop):
        work += (1 + n_larger) * width
        if sizes[i] != size:
            n_larger, size = n_kept, sizes[i]
        free = True
        for k in range(n_larger):
            if _inside(rows, i, rows, kept[k]):
                free = False
                break
        if free:
            kept[n_kept] = i
            n_kept += 1
    state[KEPT], state[LARGER], state[SIZE], state[WORK] = n_kept, n_larger, size, work


@jit
def covered_rows(family: Words, queries: Words) -> Mask:
    """Per query row, whether it is a subset of some row of ``family``."""
    out = np.zeros(queries.shape[0], dtype=np.bool_)
    for i in range(queries.shape[0]):
        for j in range(family.shape[0]):
            if _inside(queries, i, family, j):
                out[i] = True
                break
    return out


@jit
def pre_all_rows(inside: Words, table: Words, full: Words) -> Words:
    """``pre∀`` of each row: the locations all of whose target moves stay inside it.

    ``table[k, v]`` is the row of locations moving into byte ``k`` of value ``v``.
    """
    n, width = inside.shape
    out = np.empty_like(inside)
    reach = np.empty(width, dtype=np.uint64)
    for i in range(n):
        reach[:] = 0
        for k in range(table.shape[0]):
            byte = ((full[k >> 3] & ~inside[i, k >> 3]) >> np.uint64(8 * (k & 7))) & np.uint64(255)
            if byte:
                for w in range(width):
                    reach[w] |= table[k, byte, w]
        for w in range(width):
            out[i, w] = full[w] & ~reach[w]
    return out


@jit
def _size(rows: Words, i: int) -> int:
    """The number of locations in row ``i``."""
    n = 0
    for w in range(rows.shape[1]):
        n += popcount(rows[i, w])
    return n


@jit
def row_sizes(rows: Words) -> Ints:
    """The number of locations in each row (SWAR popcount, word by word)."""
    out = np.zeros(rows.shape[0], dtype=np.int64)
    for i in range(rows.shape[0]):
        out[i] = _size(rows, i)
    return out


@jit
def _before(rows: Words, i: int, other: Words, j: int) -> bool:
    """Whether row ``i`` of ``rows`` comes before row ``j`` of ``other`` in the engine's order.

    Larger first, then the lower value (the highest word decides first).
    """
    size, other_size = _size(rows, i), _size(other, j)
    if size != other_size:
        return size > other_size
    for w in range(rows.shape[1] - 1, -1, -1):
        if rows[i, w] != other[j, w]:
            return rows[i, w] < other[j, w]
    return False


@jit
def merged(kept: Words, new: Words) -> tuple[Ints, Words]:
    """The maximal sets of antichains ``kept`` (in the engine's order) and ``new`` together.

    Per set of the result, in the engine's order, where it comes from: ``i`` for row ``i``
    of ``kept``, ``-1 - j`` for row ``j`` of ``new``; and the result's rows. Nothing (no
    index) when every row of ``new`` is inside one of ``kept``.
    """
    nk, nn = kept.shape[0], new.shape[0]
    fresh = np.empty(nn, dtype=np.int64)
    nf = 0
    for j in range(nn):
        covered = False
        for i in range(nk):
            if _inside(new, j, kept, i):
                covered = True
                break
        if not covered:
            fresh[nf] = j
            nf += 1
    if nf == 0:
        return np.empty(0, dtype=np.int64), np.empty((0, kept.shape[1]), dtype=np.uint64)
    for a in range(1, nf):  # the new sets into order, by insertion (they are few)
        x, b = fresh[a], a - 1
        while b >= 0 and _before(new, x, new, fresh[b]):
            fresh[b + 1] = fresh[b]
            b -= 1
        fresh[b + 1] = x
    source = np.empty(nk + nf, dtype=np.int64)
    rows = np.empty((source.shape[0], kept.shape[1]), dtype=np.uint64)
    n, f = 0, 0
    for i in range(nk):
        while f < nf and _before(new, fresh[f], kept, i):
            source[n], rows[n] = -1 - fresh[f], new[fresh[f]]
            n, f = n + 1, f + 1
        gone = False
        for q in range(nf):
            if _inside(kept, i, new, fresh[q]):
                gone = True
                break
        if not gone:
            source[n], rows[n] = i, kept[i]
            n += 1
    for q in range(f, nf):
        source[n], rows[n] = -1 - fresh[q], new[fresh[q]]
        n += 1
    return source[:n], rows[:n]
