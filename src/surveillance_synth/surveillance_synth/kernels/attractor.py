"""The compiled loops of the GR(1) solver's fixpoints (numba), Section V-C.

The attractor is a backward breadth-first search with one counter per opponent node, one
pass over each edge in all; :mod:`surveillance_synth.solve.gr1` calls these through
:func:`surveillance_synth.kernels.load` on large graphs, and they give exactly its numpy
loops' results (same ranks, same first choices).

Every function is compiled on first use and cached on disk beside this file.
"""
# mypy: disable-error-code="no-any-return"

from __future__ import annotations

import numba
import numpy as np

from surveillance_synth.model.arrays import Index, Mask

jit = numba.njit(cache=True, nogil=True)


@jit
def predecessors(succ_ptr: Index, succ_idx: Index, n: int) -> tuple[Index, Index]:
    """The predecessor CSR, each node's predecessors in increasing order (stable)."""
    counts = np.zeros(n + 1, dtype=np.int64)
    for e in range(succ_idx.size):
        counts[succ_idx[e] + 1] += 1
    pred_ptr = np.cumsum(counts)
    fill = pred_ptr[:-1].copy()
    pred_idx = np.empty_like(succ_idx)
    for u in range(n):
        for e in range(succ_ptr[u], succ_ptr[u + 1]):
            w = succ_idx[e]
            pred_idx[fill[w]] = u
            fill[w] += 1
    return pred_ptr, pred_idx


@jit
def cpre(succ_ptr: Index, succ_idx: Index, owned: Mask, s: Mask) -> Mask:
    """CPre of the player owning ``owned``: some successor in ``s`` there, all elsewhere."""
    n = owned.size
    out = np.empty(n, dtype=np.bool_)
    for u in range(n):
        lo, hi = succ_ptr[u], succ_ptr[u + 1]
        if owned[u]:
            hit = False
            for e in range(lo, hi):
                if s[succ_idx[e]]:
                    hit = True
                    break
        else:
            hit = True
            for e in range(lo, hi):
                if not s[succ_idx[e]]:
                    hit = False
                    break
        out[u] = hit
    return out


@jit
def attractor(  # noqa: PLR0917 (a compiled function takes its arrays by position)
    pred_ptr: Index, pred_idx: Index, outdeg: Index, theirs: Mask, target: Mask, allowed: Mask
) -> tuple[Mask, Index]:
    """μX. target ∨ (allowed ∧ CPre(X)) by a backward BFS: the set and the level of each.

    One byte of state per node (in the set, outside and allowed, not allowed) and 32-bit
    counters and levels: the search is bound by memory latency, so the per-node arrays
    it touches at random are kept small.
    """
    n = target.size
    state = np.empty(n, dtype=np.uint8)  # 0 outside and allowed, 1 in the set, 2 not allowed
    rank = np.full(n, -1, dtype=np.int32)
    count = np.empty(n, dtype=np.int32)
    queue = np.empty(n, dtype=np.int32)
    tail = 0
    for v in range(n):
        count[v] = outdeg[v]
        if target[v]:
            state[v] = 1
            rank[v] = 0
            queue[tail] = v
            tail += 1
        else:
            state[v] = 0 if allowed[v] else 2
    head = 0
    while head < tail:
        v = queue[head]
        head += 1
        r = rank[v] + 1
        for e in range(pred_ptr[v], pred_ptr[v + 1]):
            u = pred_idx[e]
            if state[u]:
                continue
            if theirs[u]:
                count[u] -= 1
                if count[u] > 0:
                    continue
            state[u] = 1
            rank[u] = r
            queue[tail] = u
            tail += 1
    return state == 1, rank


@jit
def attractor_strategy(succ_ptr: Index, succ_idx: Index, mine: Mask, rank: Index) -> Index:
    """The player's attractor strategy for the ranks of :func:`attractor`.

    At each of the player's nodes with rank > 0, its first successor of lower rank; -1
    elsewhere.
    """
    n = mine.size
    out = np.full(n, -1, dtype=np.int64)
    for u in range(n):
        if not mine[u] or rank[u] <= 0:
            continue
        for e in range(succ_ptr[u], succ_ptr[u + 1]):
            w = succ_idx[e]
            if rank[w] != -1 and rank[w] < rank[u]:
                out[u] = w
                break
    return out


@jit
def first_among(succ_ptr: Index, succ_idx: Index, nodes: Index, s: Mask) -> Index:
    """For each of ``nodes``, its first successor in ``s`` (or -1)."""
    out = np.full(nodes.size, -1, dtype=np.int64)
    for k in range(nodes.size):
        u = nodes[k]
        for e in range(succ_ptr[u], succ_ptr[u + 1]):
            if s[succ_idx[e]]:
                out[k] = succ_idx[e]
                break
    return out
