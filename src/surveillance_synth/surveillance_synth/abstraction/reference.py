"""The reference builder of α_Q(G): one state at a time, in plain Python.

:func:`build_abstract_game_reference` works on Python-int bitsets and dictionaries,
with none of the explorers' tables or hash sets, so that
:func:`surveillance_synth.abstraction.explore.build_abstract_game` can be tested
against it (the two must build the same game up to the numbering of states).
"""

from __future__ import annotations

from typing import Generic, TypeVar

import numpy as np

from surveillance_synth.abstraction.abstract_game import AbstractGame, GameTooLargeError
from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.model import bitset, packed
from surveillance_synth.model.arrays import Ints
from surveillance_synth.model.belief import UNSEEN, BeliefModel
from surveillance_synth.model.game import SurveillanceGame

Key = TypeVar("Key")


class _Numbering(Generic[Key]):
    """Keys numbered in the order they are first met: ``keys[i]`` has number ``i``."""

    def __init__(self) -> None:
        self.index: dict[Key, int] = {}
        self.keys: list[Key] = []

    def __len__(self) -> int:
        return len(self.keys)

    def number(self, key: Key) -> int:
        """The number of ``key``, a new one when it is met for the first time."""
        i = self.index.get(key)
        if i is None:
            i = self.index[key] = len(self.keys)
            self.keys.append(key)
        return i


def csr(rows: list[list[int]]) -> tuple[Ints, Ints]:
    """CSR arrays (ptr, flat) of a list of rows."""
    ptr = np.zeros(len(rows) + 1, dtype=np.int64)
    ptr[1:] = np.cumsum([len(r) for r in rows])
    flat = np.fromiter((x for r in rows for x in r), dtype=np.int64, count=int(ptr[-1]))
    return ptr, flat


def build_abstract_game_reference(
    game: SurveillanceGame, partition: Partition, limit: int | None = None
) -> AbstractGame:
    """Explore α_Q(G) from its initial state ``(a_init, t_init)`` (Section III).

    The reference path: one state at a time, in plain Python, on Python-int bitsets;
    :func:`~surveillance_synth.abstraction.explore.build_abstract_game` must build the
    same game. With ``limit``, stop with :class:`GameTooLargeError` past that many
    target states. States are ``(a, belief number)``: "seen at t" is ``t``, the k-th
    set of blocks met ``|L_t| + k``.
    """
    model = BeliefModel(game)
    block_post = [model.post(block) for block in partition.blocks]
    nt = game.n_target
    targets: _Numbering[tuple[int, int]] = _Numbering()
    agents: _Numbering[tuple[int, int]] = _Numbering()
    block_sets: _Numbering[int] = _Numbering()  # the sets of blocks met, as bitsets
    target_succ: list[list[tuple[int, int]]] = []
    agent_succ: list[list[int]] = []
    targets.number((game.agent_initial, game.target_initial))
    ut = va = 0
    while ut < len(targets) or va < len(agents):
        while ut < len(targets):
            if limit is not None and ut >= limit:
                raise GameTooLargeError(f"more than {limit} target states")
            a, b = targets.keys[ut]
            if b < nt:
                post = model.post_mask[b]
            else:
                post = 0
                for q in bitset.members(block_sets.keys[b - nt]):
                    post |= block_post[q]
            succ = []
            unseen = post & model.hidden[a]
            if unseen:
                b2 = nt + block_sets.number(partition.alpha(unseen))
                succ.append((UNSEEN, agents.number((a, b2))))
            succ += [(t, agents.number((a, t))) for t in bitset.members(post & model.visible[a])]
            target_succ.append(succ)
            ut += 1
        while va < len(agents):
            a, b = agents.keys[va]
            agent_succ.append([targets.number((a2, b)) for a2 in game.agent_moves[a]])
            va += 1
    t_ptr, t_dst = csr([[v for _, v in row] for row in target_succ])
    _, t_obs = csr([[o for o, _ in row] for row in target_succ])
    a_ptr, a_dst = csr(agent_succ)
    return AbstractGame(
        game=game,
        partition=partition,
        beliefs=packed.pack(block_sets.keys, packed.width(len(partition))),
        t_agent=np.asarray([a for a, _ in targets.keys], dtype=np.int64),
        t_belief=np.asarray([b for _, b in targets.keys], dtype=np.int64),
        a_agent=np.asarray([a for a, _ in agents.keys], dtype=np.int64),
        a_belief=np.asarray([b for _, b in agents.keys], dtype=np.int64),
        t_ptr=t_ptr,
        t_dst=t_dst,
        t_obs=t_obs,
        a_ptr=a_ptr,
        a_dst=a_dst,
    )
