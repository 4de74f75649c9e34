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
def row_sizes(rows: Words) -> Ints:
    """The number of locations in each row (SWAR popcount, word by word)."""
    out = np.zeros(rows.shape[0], dtype=np.int64)
    for i in range(rows.shape[0]):
        n = 0
        for w in range(rows.shape[1]):
            n += popcount(rows[i, w])
        out[i] = n
    return out
