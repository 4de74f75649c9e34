"""The abstract game α_Q(G) built code by code with numpy: the fast path.

The reference builder (:func:`.abstraction.build_abstract_game_reference`) expands one
state at a time. Here all states that share an abstract belief ("code") are expanded
together: the target's successor set ``post(γ(A))`` is computed once per code, the
seen successors of every agent position at once as ``vis & post``, the hidden ones as
``¬vis & post`` and their abstractions by one boolean matrix product with the block
indicator, and the agent's moves by gathering a CSR of the move relation. Both builders
explore exactly the reachable part, and give the same game up to the numbering of
states (tested on random worlds); this one numbers states in the order codes are met.
"""

from __future__ import annotations

import logging
from collections import deque

import numpy as np
import numpy.typing as npt

from surveillance_synth import bitset
from surveillance_synth.abstraction import (
    AbstractGame,
    GameTooLargeError,
    Ints,
    Partition,
)
from surveillance_synth.belief import UNSEEN
from surveillance_synth.game import SurveillanceGame

log = logging.getLogger(__name__)

Bools = npt.NDArray[np.bool_]


def _matrix(masks: tuple[int, ...] | list[int], width: int) -> Bools:
    """Rows of bitsets as a boolean matrix."""
    out = np.zeros((len(masks), width), dtype=bool)
    for i, mask in enumerate(masks):
        out[i, bitset.to_list(mask)] = True
    return out


def _gather(ptr: Ints, idx: Ints, labels: Ints, rows: Ints) -> tuple[Ints, Ints]:
    """The CSR entries of ``rows`` in order: (entries, the label of the row of each)."""
    starts = ptr[rows]
    lens = ptr[rows + 1] - starts
    total = int(lens.sum())
    offs = np.repeat(starts - (np.cumsum(lens) - lens), lens)
    return idx[np.arange(total, dtype=np.int64) + offs], np.repeat(labels, lens)


class _States:
    """States ``(a, code)`` numbered in creation order.

    "Seen at t" states of all ``t`` share one ``(t, a)`` table, so a batch of them is
    looked up and created at once; each set-of-blocks code has its own table.
    """

    def __init__(self, n_agent: int, n_target: int) -> None:
        self.n_agent = n_agent
        self.a: list[Ints] = []
        self.codes: list[list[int]] = []
        self.count = 0
        self.at = np.full((n_target, n_agent), -1, dtype=np.int64)
        self.index: dict[int, Ints] = {}

    def table(self, code: int) -> Ints:
        t = self.index.get(code)
        if t is None:
            t = self.index[code] = np.full(self.n_agent, -1, dtype=np.int64)
        return t

    def _create(self, a: Ints, codes: list[int]) -> Ints:
        ids = np.arange(self.count, self.count + a.size, dtype=np.int64)
        self.count += int(a.size)
        self.a.append(a)
        self.codes.append(codes)
        return ids

    def ids(self, code: int, positions: Ints) -> tuple[Ints, Ints]:
        """Ids of ``(a, code)`` for a blocks code, creating missing ones: (ids, new)."""
        t = self.table(code)
        fresh = np.unique(positions[t[positions] < 0])
        if fresh.size:
            t[fresh] = self._create(fresh, [code] * int(fresh.size))
        return t[positions], fresh

    def ids_at(self, ts: Ints, positions: Ints) -> tuple[Ints, Ints, Ints]:
        """Ids of ``(a, seen at t)`` pairs, creating missing ones: (ids, new t, new a)."""
        missing = self.at[ts, positions] < 0
        if missing.any():
            key = np.unique(ts[missing] * self.n_agent + positions[missing])
            nt_, na_ = key // self.n_agent, key % self.n_agent
            self.at[nt_, na_] = self._create(na_, (2 * nt_).tolist())
        else:
            nt_ = na_ = np.zeros(0, dtype=np.int64)
        return self.at[ts, positions], nt_, na_

    def pairs(self) -> list[tuple[int, int]]:
        if not self.a:
            return []
        return list(
            zip(
                np.concatenate(self.a).tolist(),
                [c for chunk in self.codes for c in chunk],
                strict=True,
            )
        )


def _assemble(n: int, parts: list[tuple[Ints, Ints, Ints]]) -> tuple[Ints, Ints, Ints]:
    """Global CSR from batches of (src, dst, obs), each src in exactly one batch."""
    if not parts:
        empty = np.zeros(0, dtype=np.int64)
        return np.zeros(n + 1, dtype=np.int64), empty, empty
    src = np.concatenate([p[0] for p in parts])
    dst = np.concatenate([p[1] for p in parts])
    obs = np.concatenate([p[2] for p in parts])
    order = np.argsort(src, kind="stable")
    counts = np.bincount(src, minlength=n)
    ptr = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
    return ptr, dst[order], obs[order]


def build_abstract_game(
    game: SurveillanceGame, partition: Partition, limit: int | None = None
) -> AbstractGame:
    """Explore α_Q(G) from ``(a_init, t_init)`` (Section III), code by code."""
    na, nt, nb = game.n_agent, game.n_target, len(partition)
    vis = _matrix(game.visible, nt)
    succ_t = _matrix(game.post_masks(), nt)
    block_of = np.asarray(partition.block_of, dtype=np.int64)
    indicator = np.zeros((nt, nb), dtype=np.float32)
    indicator[np.arange(nt), block_of] = 1.0
    block_post = np.zeros((nb, nt), dtype=bool)
    for q in range(nb):
        block_post[q] = succ_t[block_of == q].any(axis=0)
    m_ptr = np.zeros(na + 1, dtype=np.int64)
    m_ptr[1:] = np.cumsum([len(m) for m in game.agent_moves])
    m_idx = np.asarray([x for m in game.agent_moves for x in m], dtype=np.int64)

    targets = _States(na, nt)
    agents = _States(na, nt)
    t_parts: list[tuple[Ints, Ints, Ints]] = []
    a_parts: list[tuple[Ints, Ints, Ints]] = []
    gamma_of: dict[int, int] = {}
    # pending work: "seen" states as (t, a) arrays, blocks codes with their new positions
    pend_t_at: list[tuple[Ints, Ints]] = []
    pend_t: deque[tuple[int, Ints]] = deque()
    pend_a_at: list[tuple[Ints, Ints]] = []
    pend_a: deque[tuple[int, Ints]] = deque()
    weights = np.asarray([1 << q for q in range(nb)], dtype=np.int64) if nb <= 62 else None

    def block_codes(touched: Bools) -> list[int]:
        """The blocks code of each row of a (rows x blocks) boolean matrix."""
        if weights is not None:
            return (2 * (touched.astype(np.int64) @ weights) + 1).tolist()  # type: ignore[no-any-return]
        packed = np.packbits(touched, axis=1, bitorder="little")
        return [2 * int.from_bytes(row.tobytes(), "little") + 1 for row in packed]

    def expand(src_ids: Ints, pos: Ints, post: Bools) -> None:
        """Target moves of target states ``src_ids`` at ``pos`` with successor rows ``post``."""
        seen = vis[pos] & post
        rows, ts = np.nonzero(seen)
        dst_seen, new_t, new_a = agents.ids_at(ts, pos[rows])
        if new_t.size:
            pend_a_at.append((new_t, new_a))
        srcs, dsts, obss, slots = [src_ids[rows]], [dst_seen], [ts], [ts]
        hidden = ~vis[pos] & post
        hrows = np.flatnonzero(hidden.any(axis=1))
        if hrows.size:
            touched = (hidden[hrows].astype(np.float32) @ indicator) > 0
            groups: dict[int, list[int]] = {}
            for k, c2 in enumerate(block_codes(touched)):
                groups.setdefault(c2, []).append(k)
            dst_hidden = np.empty(hrows.shape[0], dtype=np.int64)
            for c2, ks in sorted(groups.items()):
                sel = np.asarray(ks, dtype=np.int64)
                ids, new = agents.ids(c2, pos[hrows[sel]])
                dst_hidden[sel] = ids
                if new.size:
                    pend_a.append((c2, new))
            srcs.append(src_ids[hrows])
            dsts.append(dst_hidden)
            obss.append(np.full(hrows.shape[0], UNSEEN, dtype=np.int64))
            slots.append(np.full(hrows.shape[0], nt, dtype=np.int64))
        src = np.concatenate(srcs)
        order = np.lexsort((np.concatenate(slots), src))
        t_parts.append((src[order], np.concatenate(dsts)[order], np.concatenate(obss)[order]))

    _, t0, a0 = targets.ids_at(np.asarray([game.target_initial]), np.asarray([game.agent_initial]))
    pend_t_at.append((t0, a0))
    while pend_t_at or pend_t or pend_a_at or pend_a:
        if limit is not None and targets.count > limit:
            raise GameTooLargeError(f"more than {limit} target states")
        if pend_t_at:
            ts = np.concatenate([p[0] for p in pend_t_at])
            pos = np.concatenate([p[1] for p in pend_t_at])
            pend_t_at.clear()
            expand(targets.at[ts, pos], pos, succ_t[ts])
            for t in np.unique(ts).tolist():
                gamma_of.setdefault(2 * t, 1 << t)
            continue
        if pend_t:
            code, pos = pend_t.popleft()
            if code not in gamma_of:
                gamma_of[code] = partition.gamma(code >> 1)
            qs = bitset.to_list(code >> 1)
            post = np.asarray(block_post[qs].any(axis=0), dtype=bool)
            expand(targets.table(code)[pos], pos, np.broadcast_to(post, (pos.size, nt)))
            continue
        if pend_a_at:
            ts = np.concatenate([p[0] for p in pend_a_at])
            pos = np.concatenate([p[1] for p in pend_a_at])
            pend_a_at.clear()
            src_ids = agents.at[ts, pos]
            dest, origin = _gather(m_ptr, m_idx, np.arange(pos.size, dtype=np.int64), pos)
            ids, new_t, new_a = targets.ids_at(ts[origin], dest)
            if new_t.size:
                pend_t_at.append((new_t, new_a))
            a_parts.append((src_ids[origin], ids, np.zeros(ids.shape[0], dtype=np.int64)))
            continue
        code, pos = pend_a.popleft()
        src_ids = agents.table(code)[pos]
        dest, origin = _gather(m_ptr, m_idx, np.arange(pos.size, dtype=np.int64), pos)
        ids, new = targets.ids(code, dest)
        if new.size:
            pend_t.append((code, new))
        a_parts.append((src_ids[origin], ids, np.zeros(ids.shape[0], dtype=np.int64)))
    target_states = targets.pairs()
    t_ptr, t_dst, t_obs = _assemble(targets.count, t_parts)
    a_ptr, a_dst, _ = _assemble(agents.count, a_parts)
    log.debug("abstract game (fast): %d blocks, %d target states", nb, targets.count)
    return AbstractGame(
        game=game,
        partition=partition,
        target_states=target_states,
        agent_states=agents.pairs(),
        concretization=[gamma_of[c] for _, c in target_states],
        t_ptr=t_ptr,
        t_dst=t_dst,
        t_obs=t_obs,
        a_ptr=a_ptr,
        a_dst=a_dst,
    )
