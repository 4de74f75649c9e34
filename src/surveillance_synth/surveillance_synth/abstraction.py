"""Belief set abstraction (Section III): partitions, α, γ and the abstract game.

An abstraction partition Q = {Q_1..Q_n} of L_t gives abstract beliefs: sets of blocks,
kept as bitsets over block indices. ``α(L)`` is the set of blocks meeting ``L`` and
``γ(A)`` the union of the blocks in ``A`` (so ``γ(α(B)) ⊇ B``). The abstract game
α_Q(G) of Section III has states ``(a, t)`` (the target seen at ``t``) and ``(a, A)``;
from ``(a, A)`` the target is seen at some ``t ∈ post(γ(A)) ∩ vis(a)`` or hides, giving
``α(post(γ(A)) \\ vis(a))``; then the agent moves. Only the part reachable from
``(a_init, t_init)`` is built, and a successor costs one OR per block of ``A`` thanks to
per-block successor masks.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
import numpy.typing as npt

from surveillance_synth import bitset
from surveillance_synth.belief import UNSEEN, BeliefModel
from surveillance_synth.errors import PartitionError
from surveillance_synth.game import SurveillanceGame

log = logging.getLogger(__name__)

Ints = npt.NDArray[np.int64]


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


class _Rows(Sequence[list[Any]]):
    """A read-only view of CSR rows as lists (``pairs``: rows of (obs, dst) tuples)."""

    def __init__(self, ptr: Ints, dst: Ints, obs: Ints | None = None) -> None:
        self._ptr, self._dst, self._obs = ptr, dst, obs

    def __len__(self) -> int:
        return int(self._ptr.shape[0]) - 1

    @overload
    def __getitem__(self, i: int) -> list[Any]: ...
    @overload
    def __getitem__(self, i: slice) -> list[list[Any]]: ...
    def __getitem__(self, i: int | slice) -> list[Any] | list[list[Any]]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        lo, hi = int(self._ptr[i]), int(self._ptr[i + 1])
        dst: list[int] = self._dst[lo:hi].tolist()
        if self._obs is None:
            return dst
        return list(zip(self._obs[lo:hi].tolist(), dst, strict=True))


@dataclass
class AbstractGame:
    """The reachable part of α_Q(G) (Section III) as a two-player game graph.

    Target states (the target moves) are belief states ``(a, A)``, numbered from 0 (the
    initial state); agent states are ``(a, A')``: the agent at ``a`` knows the new
    belief ``A'`` and chooses ``a'``, reaching the target state ``(a', A')``. Edges are
    kept in CSR form: target state ``u`` has edges ``t_ptr[u] .. t_ptr[u+1]`` to agent
    states ``t_dst`` with observations ``t_obs`` (a location when seen, :data:`UNSEEN`);
    agent state ``v`` has edges to target states ``a_dst`` in the order of
    ``agent.moves[a]``. ``target_succ[u]`` and ``agent_succ[v]`` show them as lists.
    """

    game: SurveillanceGame
    partition: Partition
    target_states: list[tuple[int, int]]
    agent_states: list[tuple[int, int]]
    concretization: list[int]
    t_ptr: Ints
    t_dst: Ints
    t_obs: Ints
    a_ptr: Ints
    a_dst: Ints

    @property
    def target_succ(self) -> _Rows:
        """Per target state, its ``(observation, agent state)`` edges."""
        return _Rows(self.t_ptr, self.t_dst, self.t_obs)

    @property
    def agent_succ(self) -> _Rows:
        """Per agent state, the target states its moves reach."""
        return _Rows(self.a_ptr, self.a_dst)

    @property
    def n_edges(self) -> int:
        """Edges of the game graph (target moves plus agent moves)."""
        return int(self.t_dst.shape[0] + self.a_dst.shape[0])

    def gamma_of_code(self, code: int) -> int:
        """γ of a belief code."""
        return 1 << code_value(code) if is_at(code) else self.partition.gamma(code_value(code))

    def signature(self) -> tuple[Any, ...]:
        """The game up to the numbering of states (for comparing two builders)."""
        ts, ag = self.target_states, self.agent_states
        tedges = sorted(
            (ts[u], obs, ag[v]) for u in range(len(ts)) for obs, v in self.target_succ[u]
        )
        aedges = sorted((ag[v], ts[w]) for v in range(len(ag)) for w in self.agent_succ[v])
        return (sorted(ts), sorted(ag), tedges, aedges)


def csr(rows: list[list[int]]) -> tuple[Ints, Ints]:
    """CSR arrays (ptr, flat) of a list of rows."""
    ptr = np.zeros(len(rows) + 1, dtype=np.int64)
    ptr[1:] = np.cumsum([len(r) for r in rows])
    flat = np.fromiter((x for r in rows for x in r), dtype=np.int64, count=int(ptr[-1]))
    return ptr, flat


def _intern(
    index: dict[tuple[int, int], int], states: list[tuple[int, int]], key: tuple[int, int]
) -> int:
    """The number of state ``key``, appending it to ``states`` when new."""
    i = index.get(key)
    if i is None:
        i = index[key] = len(states)
        states.append(key)
    return i


class GameTooLargeError(RuntimeError):
    """The abstract game has more target states than the exploration budget allows."""


def build_abstract_game_reference(
    game: SurveillanceGame, partition: Partition, limit: int | None = None
) -> AbstractGame:
    """Explore α_Q(G) from its initial state ``(a_init, t_init)`` (Section III).

    The reference path: one state at a time, in plain Python; the fast path
    (:mod:`.fast_abstraction`) must build the same game. With ``limit``, stop with
    :class:`GameTooLargeError` past that many target states.
    """
    model = BeliefModel(game)
    post_mask = model.post_mask
    block_post = [model.post(block) for block in partition.blocks]
    visible, hidden = model.visible, model.hidden
    agent_moves = game.agent_moves

    target_index: dict[tuple[int, int], int] = {}
    agent_index: dict[tuple[int, int], int] = {}
    target_states: list[tuple[int, int]] = []
    agent_states: list[tuple[int, int]] = []
    target_succ: list[list[tuple[int, int]]] = []
    agent_succ: list[list[int]] = []
    concretization: list[int] = []
    alpha_cache: dict[int, int] = {}
    gamma_cache: dict[int, int] = {}

    def target_state(key: tuple[int, int]) -> int:
        return _intern(target_index, target_states, key)

    def agent_state(key: tuple[int, int]) -> int:
        return _intern(agent_index, agent_states, key)

    target_state((game.agent_initial, at_code(game.target_initial)))
    ut = va = 0
    while ut < len(target_states) or va < len(agent_states):
        while ut < len(target_states):
            if limit is not None and ut >= limit:
                raise GameTooLargeError(f"more than {limit} target states")
            a, code = target_states[ut]
            if is_at(code):
                t = code_value(code)
                conc = 1 << t
                post = post_mask[t]
            else:
                abstract = code_value(code)
                conc = gamma_cache.get(abstract, -1)
                if conc < 0:
                    conc = gamma_cache[abstract] = partition.gamma(abstract)
                post = 0
                for q in bitset.members(abstract):
                    post |= block_post[q]
            concretization.append(conc)
            succ = [(t, agent_state((a, at_code(t)))) for t in bitset.members(post & visible[a])]
            unseen = post & hidden[a]
            if unseen:
                abstract_next = alpha_cache.get(unseen, -1)
                if abstract_next < 0:
                    abstract_next = alpha_cache[unseen] = partition.alpha(unseen)
                succ.append((UNSEEN, agent_state((a, blocks_code(abstract_next)))))
            target_succ.append(succ)
            ut += 1
        while va < len(agent_states):
            a, code = agent_states[va]
            agent_succ.append([target_state((a2, code)) for a2 in agent_moves[a]])
            va += 1
    log.debug(
        "abstract game: %d blocks, %d target states, %d agent states",
        len(partition),
        len(target_states),
        len(agent_states),
    )
    t_ptr, t_dst = csr([[v for _, v in row] for row in target_succ])
    _, t_obs = csr([[o for o, _ in row] for row in target_succ])
    a_ptr, a_dst = csr(agent_succ)
    return AbstractGame(
        game=game,
        partition=partition,
        target_states=target_states,
        agent_states=agent_states,
        concretization=concretization,
        t_ptr=t_ptr,
        t_dst=t_dst,
        t_obs=t_obs,
        a_ptr=a_ptr,
        a_dst=a_dst,
    )
