"""The abstract game α_Q(G) of Section III: its reachable part, as arrays.

States of α_Q(G) are ``(a, t)`` (the target seen at ``t``) and ``(a, A)`` with ``A`` a
set of blocks of the partition Q. From a target state the target is seen at some
``t ∈ post(γ(A)) ∩ vis(a)`` or hides, giving ``α(post(γ(A)) \\ vis(a))``; the agent then
moves. With the partition of singletons this is the belief-set game of Section II-B
itself. Only the part reachable from ``(a_init, t_init)`` is built, three ways that
give the same game up to the numbering of states (a property test checks it):

- :func:`surveillance_synth.abstraction.explore.build_abstract_game`, the entry point:
  small games a whole frontier at a time in numpy (:mod:`.explore`), large ones one
  state at a time, compiled and resumable (:mod:`.compiled_explorer`);
- :func:`surveillance_synth.abstraction.reference.build_abstract_game_reference`, one
  state at a time in plain Python, the reference the others are tested against.

Beliefs are numbered: ``0 .. |L_t|-1`` is "seen at t", ``|L_t| + k`` the k-th set of
blocks met (a row of :attr:`AbstractGame.beliefs`). This module also holds what both
explorers start from: the tables of :func:`explorer_tables` and :func:`agent_moves_csr`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np

from surveillance_synth.abstraction.partition import Partition, at_code, blocks_code
from surveillance_synth.errors import LimitReached
from surveillance_synth.model import packed
from surveillance_synth.model.arrays import Ints
from surveillance_synth.model.belief import BeliefModel
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.packed import Words


class GameTooLargeError(LimitReached, RuntimeError):
    """The abstract game has more target states than the exploration budget allows."""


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


class _States(Sequence[tuple[int, int]]):
    """States ``(a, code)`` (codes of :mod:`.partition`) as a read-only sequence."""

    def __init__(self, game: AbstractGame, agent: Ints, belief: Ints) -> None:
        self._game, self._agent, self._belief = game, agent, belief

    def __len__(self) -> int:
        return int(self._agent.shape[0])

    @overload
    def __getitem__(self, i: int) -> tuple[int, int]: ...
    @overload
    def __getitem__(self, i: slice) -> list[tuple[int, int]]: ...
    def __getitem__(self, i: int | slice) -> tuple[int, int] | list[tuple[int, int]]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        return int(self._agent[i]), self._game.belief_code(int(self._belief[i]))

    def __iter__(self) -> Iterator[tuple[int, int]]:
        for a, b in zip(self._agent.tolist(), self._belief.tolist(), strict=True):
            yield a, self._game.belief_code(b)


class _Concretization(Sequence[int]):
    """γ of each target state's belief, as a Python-int set of locations."""

    def __init__(self, game: AbstractGame) -> None:
        self._game = game

    def __len__(self) -> int:
        return int(self._game.t_agent.shape[0])

    @overload
    def __getitem__(self, i: int) -> int: ...
    @overload
    def __getitem__(self, i: slice) -> list[int]: ...
    def __getitem__(self, i: int | slice) -> int | list[int]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        return self._game.belief_gamma(int(self._game.t_belief[i]))


@dataclass
class AbstractGame:
    """The reachable part of α_Q(G) (Section III) as a two-player game graph.

    Target states (the target moves) are belief states ``(a, A)``, numbered from 0 (the
    initial state); agent states are ``(a, A')``: the agent at ``a`` knows the new
    belief ``A'`` and chooses ``a'``, reaching the target state ``(a', A')``. A state is
    its agent location (``t_agent``, ``a_agent``) and belief number (``t_belief``,
    ``a_belief``; see the module docstring). Edges are in CSR form: target state ``u``
    has edges ``t_ptr[u] .. t_ptr[u+1]`` to agent states ``t_dst`` with observations
    ``t_obs`` (a location when seen, :data:`UNSEEN`): the unseen one first (among
    equally good moves the target's strategy takes the first, and hiding is the one a
    concrete target can most often make), then the seen ones by location; agent state
    ``v`` has edges to target states ``a_dst`` in the order of ``agent.moves[a]``.
    """

    game: SurveillanceGame
    partition: Partition
    beliefs: Words
    t_agent: Ints
    t_belief: Ints
    a_agent: Ints
    a_belief: Ints
    t_ptr: Ints
    t_dst: Ints
    t_obs: Ints
    a_ptr: Ints
    a_dst: Ints
    _gamma: dict[int, int] = field(default_factory=dict, repr=False)

    @property
    def n_target_states(self) -> int:
        """Target (belief) states."""
        return int(self.t_agent.shape[0])

    @property
    def n_agent_states(self) -> int:
        """Agent states."""
        return int(self.a_agent.shape[0])

    @property
    def target_states(self) -> _States:
        """Target states as ``(a, code)`` pairs."""
        return _States(self, self.t_agent, self.t_belief)

    @property
    def agent_states(self) -> _States:
        """Agent states as ``(a, code)`` pairs."""
        return _States(self, self.a_agent, self.a_belief)

    @property
    def concretization(self) -> _Concretization:
        """γ of each target state's belief (a set of locations)."""
        return _Concretization(self)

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

    def belief_code(self, b: int) -> int:
        """The code (:mod:`.partition`) of belief number ``b``."""
        nt = self.game.n_target
        if b < nt:
            return at_code(b)
        return blocks_code(packed.unpack(self.beliefs[b - nt]))

    def belief_gamma(self, b: int) -> int:
        """γ of belief number ``b``, a set of locations."""
        nt = self.game.n_target
        if b < nt:
            return 1 << b
        out = self._gamma.get(b)
        if out is None:
            out = self._gamma[b] = self.partition.gamma(packed.unpack(self.beliefs[b - nt]))
        return out

    def gamma_of_code(self, code: int) -> int:
        """γ of a belief code."""
        if not code & 1:
            return 1 << (code >> 1)
        return self.partition.gamma(code >> 1)

    def gamma_rows(self) -> Words:
        """γ of every belief number, as rows of location words."""
        nt = self.game.n_target
        w = packed.width(nt)
        unit = packed.pack([1 << t for t in range(nt)], w)
        if is_singletons(self.partition):
            blocks = self.beliefs
        else:
            blocks = packed.ByteUnion(self.partition.blocks, w)(self.beliefs)
        return np.concatenate((unit, blocks.reshape(-1, w)))

    def signature(self) -> tuple[Any, ...]:
        """The game up to the numbering of states (for comparing two builders)."""
        ts, ag = list(self.target_states), list(self.agent_states)
        tedges = sorted(
            (ts[u], obs, ag[v]) for u in range(len(ts)) for obs, v in self.target_succ[u]
        )
        aedges = sorted((ag[v], ts[w]) for v in range(len(ag)) for w in self.agent_succ[v])
        return (sorted(ts), sorted(ag), tedges, aedges)


def is_singletons(partition: Partition) -> bool:
    """Whether ``partition`` is the partition of singletons (the exact belief-set game)."""
    return len(partition) == partition.n


#: A callback the explorers call now and then with the number of target states so far.
Progress = Callable[[int], None]


def explorer_tables(
    game: SurveillanceGame, partition: Partition
) -> tuple[Words, Words, Words, packed.ByteUnion, packed.ByteUnion | None]:
    """Rows of vis, of ¬vis, of post per location; byte tables of post per block and α."""
    wl, wb = packed.width(game.n_target), packed.width(len(partition))
    vis = packed.pack(game.visible, wl)
    hid = packed.pack([game.all_targets & ~v for v in game.visible], wl)
    post_of_location = packed.pack(game.post_masks(), wl)
    model = BeliefModel(game)
    post_of_blocks = packed.ByteUnion([model.post(b) for b in partition.blocks], wl)
    singletons = is_singletons(partition)
    alpha = None if singletons else packed.ByteUnion([1 << q for q in partition.block_of], wb)
    return vis, hid, post_of_location, post_of_blocks, alpha


def agent_moves_csr(game: SurveillanceGame) -> tuple[Ints, Ints]:
    """The agent's moves per location in CSR form (ptr, destinations)."""
    m_ptr = np.zeros(game.n_agent + 1, dtype=np.int64)
    m_ptr[1:] = np.cumsum([len(m) for m in game.agent_moves])
    m_idx = np.asarray([x for m in game.agent_moves for x in m], dtype=np.int64)
    return m_ptr, m_idx
