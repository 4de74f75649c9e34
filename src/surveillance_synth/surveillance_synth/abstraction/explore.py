"""Building α_Q(G): :func:`build_abstract_game` and the frontier explorer for small games.

The frontier explorer expands a whole frontier at a time on packed words
(:mod:`surveillance_synth.model.packed`): ``post(γ(A))`` by byte tables once per
distinct belief of the frontier, the seen and hidden parts by masking with the rows of
``vis``, ``α`` of the hidden part by byte tables again (nothing to do for singletons),
and states deduplicated in hash sets of keys ``belief * |L_a| + a``. Large games go to
the compiled explorer (:mod:`surveillance_synth.abstraction.compiled_explorer`).

Both builders take an ``allowance`` (:func:`surveillance_synth.solve.solved_game.safety_allowance`):
a target state that violates a safety guarantee is kept but not expanded, since the
agent has lost there and the solver makes it absorbing. For ``G pK`` that keeps the
exploration to beliefs with at most K unknown locations: on many maps a small part of
the whole game.
"""

from __future__ import annotations

import logging

import numpy as np

from surveillance_synth import kernels
from surveillance_synth.abstraction.abstract_game import (
    AbstractGame,
    GameTooLargeError,
    Progress,
    agent_moves_csr,
    explorer_tables,
    is_singletons,
)
from surveillance_synth.abstraction.compiled_explorer import explore_compiled
from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.kernels import constants
from surveillance_synth.model import packed
from surveillance_synth.model.arrays import Ints
from surveillance_synth.model.belief import UNSEEN
from surveillance_synth.model.cells import CellCount
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.packed import KeySet, RowSet

log = logging.getLogger(__name__)


class _OutgrownError(Exception):
    """The frontier explorer passed the size at which the compiled one takes over."""


def build_abstract_game(
    game: SurveillanceGame,
    partition: Partition,
    limit: int | None = None,
    progress: Progress | None = None,
    compiled: bool | None = None,
    *,
    allowance: Ints | None = None,
) -> AbstractGame:
    """Explore α_Q(G) from ``(a_init, t_init)`` (Section III).

    With ``allowance`` (per agent location, the most unknown locations the safety
    guarantees allow), the target states beyond it are not expanded (module docstring).

    With ``limit``, stop with :class:`GameTooLargeError` past that many target states;
    ``progress`` is called now and then with the number of target states so far (it
    may raise to stop the exploration). ``compiled`` True explores one state at a time
    in compiled code (:mod:`surveillance_synth.kernels`), False a frontier at a time
    in numpy; by default numpy starts, and a game that grows past
    :data:`surveillance_synth.kernels.constants.MIN_STATES` target states
    is explored again compiled (numba's start-up is not worth it on small games).
    """
    if compiled is None:
        switch_at = constants.MIN_STATES

        def watch(n: int) -> None:
            if n > switch_at:
                raise _OutgrownError
            if progress is not None:
                progress(n)

        try:
            return _FrontierExplorer(game, partition, allowance).run(limit, watch)
        except _OutgrownError:
            if kernels.load() is None:
                return _FrontierExplorer(game, partition, allowance).run(limit, progress)
    if compiled is False:
        return _FrontierExplorer(game, partition, allowance).run(limit, progress)
    return explore_compiled(game, partition, limit, progress, allowance)


def _assemble(n: int, parts: list[tuple[Ints, ...]], columns: int) -> tuple[Ints, ...]:
    """Global CSR ``(ptr, column, ...)`` from batches of ``(src, column, ...)``.

    Each source is in one batch or in consecutive ones; a stable sort keeps its order.
    """
    if not parts:
        empty = [np.zeros(0, dtype=np.int64) for _ in range(columns)]
        return (np.zeros(n + 1, dtype=np.int64), *empty)
    src = np.concatenate([p[0] for p in parts])
    order = np.argsort(src, kind="stable")
    counts = np.bincount(src, minlength=n)
    del src
    ptr = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
    return (ptr, *(np.concatenate([p[k] for p in parts])[order] for k in range(1, columns + 1)))


class _FrontierExplorer:
    """α_Q(G) explored a frontier at a time in numpy (see the module docstring).

    Target and agent states are numbered in :class:`~.packed.KeySet` s of their keys,
    beliefs (sets of blocks) in a :class:`~.packed.RowSet`; each expansion adds a batch
    of edges ``(source, destination[, observation])``, assembled into CSR at the end.
    """

    def __init__(
        self, game: SurveillanceGame, partition: Partition, allowance: Ints | None = None
    ) -> None:
        self.game, self.partition = game, partition
        self.allowance = allowance
        wl = packed.width(game.n_target)
        self.gamma = None if is_singletons(partition) else packed.ByteUnion(partition.blocks, wl)
        self.na, self.nt = game.n_agent, game.n_target
        self.vis, self.hid, self.post_of_location, self.post_of_blocks, self.alpha = (
            explorer_tables(game, partition)
        )
        self.m_ptr, self.m_idx = agent_moves_csr(game)
        self.cells = CellCount(game)  # p_K counts distinct cells (CONTRACT §3)
        self.m_deg = np.diff(self.m_ptr)
        self.beliefs = RowSet(packed.width(len(partition)))
        self.targets = KeySet()
        self.agents = KeySet()
        self.t_parts: list[tuple[Ints, ...]] = []
        self.a_parts: list[tuple[Ints, ...]] = []
        self.targets.add_keys(np.asarray([game.target_initial * self.na + game.agent_initial]))

    def run(self, limit: int | None, progress: Progress | None) -> AbstractGame:
        """Expand target and agent frontiers in turn until no state is new."""
        targets, agents = self.targets, self.agents
        t_done = a_done = 0
        while t_done < targets.n or a_done < agents.n:
            if limit is not None and targets.n > limit:
                raise GameTooLargeError(f"more than {limit} target states")
            if progress is not None:
                progress(targets.n)
            if t_done < targets.n:
                lo, t_done = t_done, targets.n
                self._expand_targets(lo, t_done)
            else:
                lo, a_done = a_done, agents.n
                self._expand_agents(lo, a_done)
        return self._game()

    def _expand_targets(self, lo: int, hi: int) -> None:
        """The target's moves from target states ``lo .. hi-1``: hiding, then each sighting."""
        na, nt, alpha = self.na, self.nt, self.alpha
        keys = self.targets.keys[lo:hi]
        src = np.arange(lo, hi, dtype=np.int64)
        b, a = keys // na, keys % na
        if self.allowance is not None:  # a state past a safety guarantee: lost, not expanded
            keep = self._unknown(b, a) <= self.allowance[a]
            src, b, a = src[keep], b[keep], a[keep]
        post = np.empty((src.size, packed.width(nt)), dtype=np.uint64)
        at = b < nt
        post[at] = self.post_of_location[b[at]]
        if not at.all():
            distinct, inv = np.unique(b[~at], return_inverse=True)
            post[~at] = self.post_of_blocks(self.beliefs.rows[distinct - nt])[inv]
        hidden = post & self.hid[a]
        rows = np.flatnonzero(hidden.any(axis=1))
        if rows.size:
            blocks = hidden[rows] if alpha is None else alpha(hidden[rows])
            b2 = self.beliefs.add(blocks) + nt
            dst = self.agents.add_keys(b2 * na + a[rows])
            self.t_parts.append((src[rows], dst, np.full(rows.size, UNSEEN, dtype=np.int64)))
        del hidden
        seen = post & self.vis[a]
        del post
        rows = np.flatnonzero(seen.any(axis=1))
        r, t = packed.members(seen[rows], nt)
        del seen
        rows = rows[r]
        dst = self.agents.add_keys(t * na + a[rows])
        self.t_parts.append((src[rows], dst, t))

    def _unknown(self, b: Ints, a: Ints) -> Ints:
        """The cells of γ(A) \\ vis(a) of the target states ``(a, A)``, belief numbers ``b``."""
        nt = self.nt
        out = np.zeros(b.size, dtype=np.int64)
        at = b < nt
        out[at] = (self.hid[a[at], b[at] // 64] >> (b[at] % 64).astype(np.uint64)) & np.uint64(1)
        if not at.all():
            rows = self.beliefs.rows[b[~at] - nt]
            gamma = rows if self.gamma is None else self.gamma(rows)
            out[~at] = self.cells.count_rows(gamma & self.hid[a[~at]])
        return out

    def _expand_agents(self, lo: int, hi: int) -> None:
        """The agent's moves from agent states ``lo .. hi-1``."""
        na = self.na
        keys = self.agents.keys[lo:hi]
        b, a = keys // na, keys % na
        deg = self.m_deg[a]
        origin = np.repeat(np.arange(hi - lo, dtype=np.int64), deg)
        starts = np.repeat(self.m_ptr[a] - np.cumsum(deg) + deg, deg)
        dest = self.m_idx[np.arange(origin.size, dtype=np.int64) + starts]
        dst = self.targets.add_keys(b[origin] * na + dest)
        self.a_parts.append((origin + lo, dst))

    def _game(self) -> AbstractGame:
        """The explored game, its edge batches assembled into CSR."""
        na, targets, agents = self.na, self.targets, self.agents
        t_keys, a_keys = targets.keys, agents.keys
        t_ptr, t_dst, t_obs = _assemble(targets.n, self.t_parts, 2)
        self.t_parts.clear()
        a_ptr, a_dst = _assemble(agents.n, self.a_parts, 1)
        log.debug(
            "abstract game: %d blocks, %d target states, %d agent states, %d beliefs",
            len(self.partition),
            targets.n,
            agents.n,
            self.beliefs.n,
        )
        return AbstractGame(
            game=self.game,
            partition=self.partition,
            beliefs=self.beliefs.rows.copy(),
            t_agent=t_keys % na,
            t_belief=t_keys // na,
            a_agent=a_keys % na,
            a_belief=a_keys // na,
            t_ptr=t_ptr,
            t_dst=t_dst,
            t_obs=t_obs,
            a_ptr=a_ptr,
            a_dst=a_dst,
        )
