"""The compiled explorer of the abstract game α_Q(G) of Section III (numba).

It expands one state at a time with hash tables of state keys and belief rows, for
:mod:`surveillance_synth.abstraction.compiled_explorer`; its arrays live in Python, and
it returns when one of them is full or every so many states (the return codes and the
counters' slots are in :mod:`surveillance_synth.kernels.constants`).

Every function is compiled on first use and cached on disk beside this file.
"""
# mypy: disable-error-code="no-any-return"

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

from surveillance_synth.kernels.constants import (
    DONE,
    FINISHED,
    FULL,
    N_A_EDGE,
    N_AGENT,
    N_BELIEF,
    N_T_EDGE,
    N_TARGET,
    STOPPED,
)
from surveillance_synth.model.arrays import Index

jit = numba.njit(cache=True, nogil=True)
#: Helpers of the explorer, inlined into it (a call passing arrays costs reference counts).
inline = numba.njit(cache=True, nogil=True, inline="always")
golden = np.uint64(0x9E3779B97F4A7C15)


@inline
def popcount(x: np.uint64) -> int:
    """The number of bits set in a word (SWAR: numba has no popcount of its own here)."""
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return int((x * np.uint64(0x0101010101010101)) >> np.uint64(56))


@inline
def slot_of(h: np.uint64, bits: int) -> np.int64:
    """The home slot of hash ``h`` in a table of ``2**bits`` slots (Fibonacci hashing)."""
    return np.int64((h * golden) >> np.uint64(64 - bits))


@inline
def key_home(key: int, bits: int) -> np.int64:
    """The home slot of a state key ``belief * |L_a| + a``.

    Keys that differ only in their low 6 bits (one belief, nearby agent locations: the
    states one agent move reaches) get neighbouring slots, so an expansion touches few
    cache lines.
    """
    mask = (1 << bits) - 1
    return (slot_of(np.uint64(key >> 6), bits) + (key & 63)) & mask


@inline
def row_hash(row: npt.NDArray[np.uint64]) -> np.uint64:
    """The hash of a row of words."""
    h = np.uint64(0)
    for w in range(row.size):
        h = (h ^ row[w]) * golden
        h ^= h >> np.uint64(31)
    return h


@inline
def find_key(keys: Index, slots: Index, bits: int, key: int) -> np.int64:
    """The slot holding ``key``, or the empty slot where it goes."""
    mask = (1 << bits) - 1
    s = key_home(key, bits)
    while True:
        i = slots[s]
        if i < 0 or keys[i] == key:
            return s
        s = (s + 1) & mask


@inline
def find_row(
    rows: npt.NDArray[np.uint64], slots: Index, bits: int, row: npt.NDArray[np.uint64]
) -> np.int64:
    """The slot holding ``row``, or the empty slot where it goes."""
    mask = (1 << bits) - 1
    s = slot_of(row_hash(row), bits)
    while True:
        i = slots[s]
        if i < 0:
            return s
        same = True
        for w in range(row.size):
            if rows[i, w] != row[w]:
                same = False
                break
        if same:
            return s
        s = (s + 1) & mask


@jit
def rehash_keys(keys: Index, n: int, bits: int, dense: int) -> Index:
    """A table of ``2**bits`` slots holding keys ``0 .. n-1`` (not those below ``dense``)."""
    slots = np.full(1 << bits, -1, dtype=np.int32)
    for i in range(n):
        if keys[i] < dense:
            continue
        slots[find_key(keys, slots, bits, keys[i])] = i
    return slots


@jit
def rehash_rows(rows: npt.NDArray[np.uint64], n: int, bits: int) -> Index:
    """A table of ``2**bits`` slots holding rows ``0 .. n-1``."""
    slots = np.full(1 << bits, -1, dtype=np.int32)
    for i in range(n):
        slots[find_row(rows, slots, bits, rows[i])] = i
    return slots


@inline
def union_by_bytes(
    row: npt.NDArray[np.uint64], table: npt.NDArray[np.uint64], out: npt.NDArray[np.uint64]
) -> None:
    """``out`` = the union of ``table[byte k of row, value of that byte]`` (:class:`.ByteUnion`)."""
    out[:] = 0
    for w in range(row.size):
        x = row[w]
        k = 0
        while x:
            byte = int(x & np.uint64(255))
            if byte:
                entry = table[8 * w + k, byte]
                for j in range(out.size):
                    out[j] |= entry[j]
            x >>= np.uint64(8)
            k += 1


@inline
def agent_state(  # noqa: PLR0917
    key: int,
    b: int,
    a: int,
    na: int,
    c: Index,
    akeys: Index,
    aslots: Index,
    abits: int,
    tkeys: Index,
    tslots: Index,
    tbits: int,
    a_ptr: Index,
    a_dst: Index,
    m_ptr: Index,
    m_idx: Index,
    dense: Index,
) -> int:
    """The agent state ``key``; a new one is expanded at once (its moves).

    States whose belief is "seen at t" (keys below ``dense.shape[1]``) are numbered in
    the dense table ``dense`` (row 0 agent, row 1 target states), the others in the
    hash tables.
    """
    seen = dense.shape[1]
    if key < seen:
        if dense[0, key] >= 0:
            return dense[0, key]
        s = np.int64(-1)
    else:
        s = find_key(akeys, aslots, abits, key)
        if aslots[s] >= 0:
            return aslots[s]
    v = c[N_AGENT]
    c[N_AGENT] += 1
    akeys[v] = key
    if s < 0:
        dense[0, key] = v
    else:
        aslots[s] = v
    e = c[N_A_EDGE]
    a_ptr[v] = e
    for m in range(m_ptr[a], m_ptr[a + 1]):
        tkey = b * na + m_idx[m]
        if tkey < seen:
            u = dense[1, tkey]
            if u < 0:
                u = c[N_TARGET]
                c[N_TARGET] += 1
                tkeys[u] = tkey
                dense[1, tkey] = u
        else:
            ts = find_key(tkeys, tslots, tbits, tkey)
            u = tslots[ts]
            if u < 0:
                u = c[N_TARGET]
                c[N_TARGET] += 1
                tkeys[u] = tkey
                tslots[ts] = u
        a_dst[e] = u
        e += 1
    a_ptr[v + 1] = e
    c[N_A_EDGE] = e
    return v


@jit
def explore(  # noqa: PLR0917
    na: int,
    nt: int,
    vis: npt.NDArray[np.uint64],
    hid: npt.NDArray[np.uint64],
    post_loc: npt.NDArray[np.uint64],
    post_tab: npt.NDArray[np.uint64],
    alpha_tab: npt.NDArray[np.uint64],
    singletons: bool,
    m_ptr: Index,
    m_idx: Index,
    allowance: Index,
    gamma_tab: npt.NDArray[np.uint64],
    folded: bool,
    fold_tab: npt.NDArray[np.uint64],
    c: Index,
    tkeys: Index,
    tslots: Index,
    tbits: int,
    akeys: Index,
    aslots: Index,
    abits: int,
    brows: npt.NDArray[np.uint64],
    bslots: Index,
    bbits: int,
    t_ptr: Index,
    t_dst: Index,
    t_obs: Index,
    a_ptr: Index,
    a_dst: Index,
    dense: Index,
    stop: int,
) -> int:
    """Expand target states from ``c[DONE]`` on, until done, ``stop``, or full.

    ``folded``: the game has ``target.cells`` and p_K counts distinct cells (CONTRACT
    §3): the hidden locations are mapped by ``fold_tab`` (byte tables,
    :class:`~surveillance_synth.model.cells.CellCount`) onto one location per cell
    before counting.

    Long by design: a compiled kernel (exempt from the length rule), kept in one
    function so that its helpers inline and the whole expansion stays in compiled code.
    """
    wl = vis.shape[1]
    wb = brows.shape[1]
    max_deg = 0
    for a in range(na):
        max_deg = max(max_deg, m_ptr[a + 1] - m_ptr[a])
    post = np.zeros(wl, dtype=np.uint64)
    hidden = np.zeros(wl, dtype=np.uint64)
    cells = np.zeros(wl, dtype=np.uint64)
    firsts = np.zeros(wl, dtype=np.uint64)
    blocks = np.zeros(wb, dtype=np.uint64)
    while c[DONE] < c[N_TARGET]:
        if c[DONE] >= stop:
            return STOPPED
        # room for the worst case of one expansion: nt + 1 new agent states
        need_a = c[N_AGENT] + nt + 1
        need_t = c[N_TARGET] + (nt + 1) * max_deg
        if (
            need_a > akeys.size
            or need_a >= a_ptr.size
            or 2 * need_a > aslots.size
            or need_t > tkeys.size
            or need_t >= t_ptr.size
            or 2 * need_t > tslots.size
            or c[N_T_EDGE] + nt + 1 > t_dst.size
            or c[N_A_EDGE] + (nt + 1) * max_deg > a_dst.size
            or c[N_BELIEF] + 1 > brows.shape[0]
            or 2 * (c[N_BELIEF] + 1) > bslots.size
        ):
            return FULL
        u = c[DONE]
        key = tkeys[u]
        b, a = key // na, key % na
        if allowance[a] < nt:
            # a state past a safety guarantee is lost for the agent: kept, not expanded
            unknown = 0
            if b < nt:
                unknown = int(hid[a, b // 64] >> np.uint64(b % 64) & np.uint64(1))
            else:
                if singletons:
                    cells[:] = brows[b - nt]
                else:
                    union_by_bytes(brows[b - nt], gamma_tab, cells)
                if folded:  # distinct cells: each location onto its cell's first one
                    for w in range(wl):
                        cells[w] &= hid[a, w]
                    union_by_bytes(cells, fold_tab, firsts)
                    for w in range(wl):
                        unknown += popcount(firsts[w])
                else:
                    for w in range(wl):
                        unknown += popcount(cells[w] & hid[a, w])
            if unknown > allowance[a]:
                t_ptr[u] = c[N_T_EDGE]
                t_ptr[u + 1] = c[N_T_EDGE]
                c[DONE] = u + 1
                continue
        if b < nt:
            post[:] = post_loc[b]
        else:
            union_by_bytes(brows[b - nt], post_tab, post)
        e = c[N_T_EDGE]
        t_ptr[u] = e
        some = False
        for w in range(wl):
            hidden[w] = post[w] & hid[a, w]
            if hidden[w]:
                some = True
        if some:
            if singletons:
                blocks[:] = hidden
            else:
                union_by_bytes(hidden, alpha_tab, blocks)
            s = find_row(brows, bslots, bbits, blocks)
            k2 = bslots[s]
            if k2 < 0:
                k2 = c[N_BELIEF]
                c[N_BELIEF] += 1
                brows[k2] = blocks
                bslots[s] = k2
            b2 = nt + k2
            v = agent_state(
                b2 * na + a, b2, a, na, c, akeys, aslots, abits,
                tkeys, tslots, tbits, a_ptr, a_dst, m_ptr, m_idx, dense,
            )  # fmt: skip
            t_dst[e] = v
            t_obs[e] = -1
            e += 1
        for w in range(wl):
            x = post[w] & vis[a, w]
            k = 0
            while x:
                byte = int(x & np.uint64(255))
                for bit in range(8):
                    if byte >> bit & 1:
                        t = 64 * w + 8 * k + bit
                        v = dense[0, t * na + a]  # most are met already: no call
                        if v < 0:
                            v = agent_state(
                                t * na + a, t, a, na, c, akeys, aslots, abits,
                                tkeys, tslots, tbits, a_ptr, a_dst, m_ptr, m_idx, dense,
                            )  # fmt: skip
                        t_dst[e] = v
                        t_obs[e] = t
                        e += 1
                x >>= np.uint64(8)
                k += 1
        t_ptr[u + 1] = e
        c[N_T_EDGE] = e
        c[DONE] = u + 1
    return FINISHED
