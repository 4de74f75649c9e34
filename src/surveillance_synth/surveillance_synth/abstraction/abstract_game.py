"""The abstract game α_Q(G) of Section III: its reachable part, built three ways.

States of α_Q(G) are ``(a, t)`` (the target seen at ``t``) and ``(a, A)`` with ``A`` a
set of blocks of the partition Q. From a target state the target is seen at some
``t ∈ post(γ(A)) ∩ vis(a)`` or hides, giving ``α(post(γ(A)) \\ vis(a))``; the agent then
moves. With the partition of singletons this is the belief-set game of Section II-B
itself. Only the part reachable from ``(a_init, t_init)`` is built.

:func:`build_abstract_game` explores small games a whole frontier at a time on packed
words (:mod:`surveillance_synth.model.packed`): ``post(γ(A))`` by byte tables once per distinct
belief of the
frontier, the seen and hidden parts by masking with the rows of ``vis``, ``α`` of
the hidden part by byte tables again (nothing to do for singletons), and states
deduplicated in hash sets of keys ``belief * |L_a| + a``; large ones with the compiled
:class:`CompiledExplorer` (one state at a time, resumable).
:func:`build_abstract_game_reference` expands one state at a time in plain Python; the
three give the same game up to the numbering of states (a property test checks it).

Beliefs are numbered: ``0 .. |L_t|-1`` is "seen at t", ``|L_t| + k`` the k-th set of
blocks met (a row of :attr:`AbstractGame.beliefs`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np

from surveillance_synth import inner_loops
from surveillance_synth.abstraction.partition import Partition, at_code, blocks_code
from surveillance_synth.model import bitset, packed
from surveillance_synth.model.belief import UNSEEN, BeliefModel
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.packed import Ints, KeySet, RowSet, Words

log = logging.getLogger(__name__)


class GameTooLargeError(RuntimeError):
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
        if _is_singletons(self.partition):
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


def _is_singletons(partition: Partition) -> bool:
    return len(partition) == partition.n


def csr(rows: list[list[int]]) -> tuple[Ints, Ints]:
    """CSR arrays (ptr, flat) of a list of rows."""
    ptr = np.zeros(len(rows) + 1, dtype=np.int64)
    ptr[1:] = np.cumsum([len(r) for r in rows])
    flat = np.fromiter((x for r in rows for x in r), dtype=np.int64, count=int(ptr[-1]))
    return ptr, flat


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


#: A callback the builder calls between frontiers with the target states so far.
Progress = Callable[[int], None]


class _OutgrownError(Exception):
    """The frontier builder passed the size at which the compiled one takes over."""


def build_abstract_game(
    game: SurveillanceGame,
    partition: Partition,
    limit: int | None = None,
    progress: Progress | None = None,
    compiled: bool | None = None,
) -> AbstractGame:
    """Explore α_Q(G) from ``(a_init, t_init)`` (Section III).

    With ``limit``, stop with :class:`GameTooLargeError` past that many target states;
    ``progress`` is called now and then with the number of target states so far (it
    may raise to stop the exploration). ``compiled`` True explores one state at a time
    in compiled code (:mod:`surveillance_synth.inner_loops`), False a frontier at a time
    in numpy; by default numpy starts, and a game that grows past
    :data:`surveillance_synth.inner_loops.MIN_STATES` target states
    is explored again compiled (numba's start-up is not worth it on small games).
    """
    if compiled is None:
        found = inner_loops.MIN_STATES

        def watch(n: int) -> None:
            if n > found:
                raise _OutgrownError
            if progress is not None:
                progress(n)

        try:
            return _explore_frontiers(game, partition, limit, watch)
        except _OutgrownError:
            if inner_loops.load() is None:
                return _explore_frontiers(game, partition, limit, progress)
    if compiled is False:
        return _explore_frontiers(game, partition, limit, progress)
    return _explore_compiled(game, partition, limit, progress)


def _tables(
    game: SurveillanceGame, partition: Partition
) -> tuple[Words, Words, Words, packed.ByteUnion, packed.ByteUnion | None]:
    """Rows of vis, of ¬vis, of post per location; byte tables of post per block and α."""
    wl, wb = packed.width(game.n_target), packed.width(len(partition))
    vis = packed.pack(game.visible, wl)
    hid = packed.pack([game.all_targets & ~v for v in game.visible], wl)
    post_of_location = packed.pack(game.post_masks(), wl)
    model = BeliefModel(game)
    post_of_blocks = packed.ByteUnion([model.post(b) for b in partition.blocks], wl)
    singletons = _is_singletons(partition)
    alpha = None if singletons else packed.ByteUnion([1 << q for q in partition.block_of], wb)
    return vis, hid, post_of_location, post_of_blocks, alpha


def _moves_csr(game: SurveillanceGame) -> tuple[Ints, Ints]:
    m_ptr = np.zeros(game.n_agent + 1, dtype=np.int64)
    m_ptr[1:] = np.cumsum([len(m) for m in game.agent_moves])
    m_idx = np.asarray([x for m in game.agent_moves for x in m], dtype=np.int64)
    return m_ptr, m_idx


def _explore_compiled(
    game: SurveillanceGame,
    partition: Partition,
    limit: int | None,
    progress: Progress | None,
) -> AbstractGame:
    """Explore α_Q(G) with a :class:`CompiledExplorer` (or raise past ``limit``)."""
    found = CompiledExplorer(game, partition).run(limit, progress)
    if found is None:
        raise GameTooLargeError(f"more than {limit} target states")
    return found


class CompiledExplorer:
    """α_Q(G) explored one state at a time by the compiled explorer.

    The explorer's loops are those of :mod:`surveillance_synth.inner_loops`.

    Target states are expanded in the order they are numbered; a new agent state is
    expanded (its moves) when it is met. The kernel returns every so many states (for
    the limit and progress) and when an array is full (it is then doubled). An
    exploration stopped at a limit keeps what it has built: :meth:`run` with a larger
    limit goes on from there, so racing the exact game with growing budgets costs no
    more than exploring it once.
    """

    def __init__(self, game: SurveillanceGame, partition: Partition) -> None:
        k = inner_loops.load()
        if k is None:
            raise RuntimeError("the compiled explorer needs numba, which is not installed")
        self._k = k
        self.game, self.partition = game, partition
        na, nt = game.n_agent, game.n_target
        wb = packed.width(len(partition))
        vis, hid, post_loc, post_of_blocks, alpha = _tables(game, partition)
        alpha_tab = alpha.table if alpha is not None else np.zeros((1, 256, wb), np.uint64)
        m_ptr, m_idx = _moves_csr(game)
        self._fixed: tuple[Any, ...] = (na, nt, vis, hid, post_loc, post_of_blocks.table)
        self._fixed += (alpha_tab, alpha is None, m_ptr, m_idx)
        self._max_deg = int(np.diff(m_ptr).max())
        self.c = np.zeros(6, dtype=np.int64)
        cap = 1 << 12
        self.arrays: dict[str, Any] = {
            "tkeys": np.zeros(cap, dtype=np.int64),
            "akeys": np.zeros(cap, dtype=np.int64),
            "brows": np.zeros((cap, wb), dtype=np.uint64),
            "t_ptr": np.zeros(cap + 1, dtype=np.int64),
            "a_ptr": np.zeros(cap + 1, dtype=np.int64),
            "t_dst": np.zeros(cap, dtype=np.int32),
            "t_obs": np.zeros(cap, dtype=np.int32),
            "a_dst": np.zeros(cap, dtype=np.int32),
        }
        self.bits = {"t": 13, "a": 13, "b": 13}
        self.slots = {name: np.full(1 << 13, -1, dtype=np.int32) for name in self.bits}
        # states "seen at t" are numbered in a dense table (agent, target states)
        self.dense = np.full((2, nt * na), -1, dtype=np.int32)
        key0 = game.target_initial * na + game.agent_initial
        self.arrays["tkeys"][0] = key0
        self.dense[1, key0] = 0
        self.c[inner_loops.N_TARGET] = 1

    def run(
        self, limit: int | None = None, progress: Progress | None = None
    ) -> AbstractGame | None:
        """Go on exploring: the game when done, None once past ``limit`` target states."""
        arrays, slots, bits, c = self.arrays, self.slots, self.bits, self.c
        chunk = 1 << 17
        while limit is None or c[inner_loops.N_TARGET] <= limit:
            code = self._k["explore"](
                *self._fixed, c,
                arrays["tkeys"], slots["t"], bits["t"],
                arrays["akeys"], slots["a"], bits["a"],
                arrays["brows"], slots["b"], bits["b"],
                arrays["t_ptr"], arrays["t_dst"], arrays["t_obs"],
                arrays["a_ptr"], arrays["a_dst"], self.dense,
                int(c[inner_loops.DONE]) + chunk,
            )  # fmt: skip
            if code == inner_loops.FINISHED:
                return self._game()
            if progress is not None:
                progress(int(c[inner_loops.N_TARGET]))
            if code == inner_loops.FULL:
                self._grow()
        return None

    def _game(self) -> AbstractGame:
        """The finished game; the explorer's arrays are cut to size in place (no copy)."""
        c, arrays, na = self.c, self.arrays, self.game.n_agent
        sizes = {
            "tkeys": int(c[inner_loops.N_TARGET]),
            "akeys": int(c[inner_loops.N_AGENT]),
            "brows": int(c[inner_loops.N_BELIEF]),
            "t_ptr": int(c[inner_loops.N_TARGET]) + 1,
            "a_ptr": int(c[inner_loops.N_AGENT]) + 1,
            "t_dst": int(c[inner_loops.N_T_EDGE]),
            "t_obs": int(c[inner_loops.N_T_EDGE]),
            "a_dst": int(c[inner_loops.N_A_EDGE]),
        }
        self.slots.clear()
        self.dense = np.zeros((2, 0), dtype=np.int32)
        for name, size in sizes.items():
            arrays[name].resize((size, *arrays[name].shape[1:]), refcheck=False)
        t_keys, a_keys = arrays.pop("tkeys"), arrays.pop("akeys")
        return AbstractGame(
            game=self.game,
            partition=self.partition,
            beliefs=arrays.pop("brows"),
            t_agent=t_keys % na,
            t_belief=t_keys // na,
            a_agent=a_keys % na,
            a_belief=a_keys // na,
            t_ptr=arrays.pop("t_ptr"),
            t_dst=arrays.pop("t_dst"),
            t_obs=arrays.pop("t_obs"),
            a_ptr=arrays.pop("a_ptr"),
            a_dst=arrays.pop("a_dst"),
        )

    def _grow(self) -> None:
        """Double every array that lacks room for one more expansion."""
        c, arrays, nt, max_deg = self.c, self.arrays, self.game.n_target, self._max_deg

        def fit(name: str, need: int) -> None:
            old = arrays[name]
            size = old.shape[0]
            if need <= size:
                return
            while size < need:
                size *= 2
            old.resize((size, *old.shape[1:]), refcheck=False)  # in place: no second copy

        need_a = int(c[inner_loops.N_AGENT]) + nt + 1
        need_t = int(c[inner_loops.N_TARGET]) + (nt + 1) * max_deg
        need_b = int(c[inner_loops.N_BELIEF]) + 1
        fit("tkeys", need_t)
        fit("t_ptr", arrays["tkeys"].shape[0] + 1)
        fit("akeys", need_a)
        fit("a_ptr", arrays["akeys"].shape[0] + 1)
        fit("brows", need_b)
        fit("t_dst", int(c[inner_loops.N_T_EDGE]) + nt + 1)
        fit("t_obs", int(c[inner_loops.N_T_EDGE]) + nt + 1)
        fit("a_dst", int(c[inner_loops.N_A_EDGE]) + (nt + 1) * max_deg)
        for name, need, keys, n in (
            ("t", need_t, "tkeys", inner_loops.N_TARGET),
            ("a", need_a, "akeys", inner_loops.N_AGENT),
            ("b", need_b, "brows", inner_loops.N_BELIEF),
        ):
            if 2 * need <= self.slots[name].size:
                continue
            while 2 * need > 1 << self.bits[name]:
                self.bits[name] += 1
            if name == "b":
                self.slots[name] = self._k["rehash_rows"](arrays[keys], int(c[n]), self.bits[name])
            else:
                seen = self.dense.shape[1]
                self.slots[name] = self._k["rehash_keys"](
                    arrays[keys], int(c[n]), self.bits[name], seen
                )


def _explore_frontiers(
    game: SurveillanceGame,
    partition: Partition,
    limit: int | None,
    progress: Progress | None,
) -> AbstractGame:
    """Explore α_Q(G) a frontier at a time in numpy (see the module docstring)."""
    na, nt, nb = game.n_agent, game.n_target, len(partition)
    wl, wb = packed.width(nt), packed.width(nb)
    vis, hid, post_of_location, post_of_blocks, alpha = _tables(game, partition)
    m_ptr, m_idx = _moves_csr(game)
    m_deg = np.diff(m_ptr)

    beliefs = RowSet(wb)
    targets = KeySet()
    agents = KeySet()
    t_parts: list[tuple[Ints, ...]] = []
    a_parts: list[tuple[Ints, ...]] = []
    targets.add_keys(np.asarray([game.target_initial * na + game.agent_initial]))
    t_done = a_done = 0
    while t_done < targets.n or a_done < agents.n:
        if limit is not None and targets.n > limit:
            raise GameTooLargeError(f"more than {limit} target states")
        if progress is not None:
            progress(targets.n)
        if t_done < targets.n:
            lo, hi = t_done, targets.n
            t_done = hi
            keys = targets.keys[lo:hi]
            src = np.arange(lo, hi, dtype=np.int64)
            b, a = keys // na, keys % na
            post = np.empty((hi - lo, wl), dtype=np.uint64)
            at = b < nt
            post[at] = post_of_location[b[at]]
            if not at.all():
                distinct, inv = np.unique(b[~at], return_inverse=True)
                post[~at] = post_of_blocks(beliefs.rows[distinct - nt])[inv]
            hidden = post & hid[a]
            rows = np.flatnonzero(hidden.any(axis=1))
            if rows.size:
                blocks = hidden[rows] if alpha is None else alpha(hidden[rows])
                b2 = beliefs.add(blocks) + nt
                dst = agents.add_keys(b2 * na + a[rows])
                t_parts.append((src[rows], dst, np.full(rows.size, UNSEEN, dtype=np.int64)))
            del hidden
            seen = post & vis[a]
            del post
            rows = np.flatnonzero(seen.any(axis=1))
            r, t = packed.members(seen[rows], nt)
            del seen
            rows = rows[r]
            dst = agents.add_keys(t * na + a[rows])
            t_parts.append((src[rows], dst, t))
            continue
        lo, hi = a_done, agents.n
        a_done = hi
        keys = agents.keys[lo:hi]
        b, a = keys // na, keys % na
        deg = m_deg[a]
        origin = np.repeat(np.arange(hi - lo, dtype=np.int64), deg)
        starts = np.repeat(m_ptr[a] - np.cumsum(deg) + deg, deg)
        dest = m_idx[np.arange(origin.size, dtype=np.int64) + starts]
        dst = targets.add_keys(b[origin] * na + dest)
        a_parts.append((origin + lo, dst))
    t_keys, a_keys = targets.keys, agents.keys
    t_ptr, t_dst, t_obs = _assemble(targets.n, t_parts, 2)
    del t_parts
    a_ptr, a_dst = _assemble(agents.n, a_parts, 1)
    log.debug(
        "abstract game: %d blocks, %d target states, %d agent states, %d beliefs",
        nb,
        targets.n,
        agents.n,
        beliefs.n,
    )
    return AbstractGame(
        game=game,
        partition=partition,
        beliefs=beliefs.rows.copy(),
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


def _intern(
    index: dict[tuple[int, int], int], states: list[tuple[int, int]], key: tuple[int, int]
) -> int:
    """The number of state ``key``, appending it to ``states`` when new."""
    i = index.get(key)
    if i is None:
        i = index[key] = len(states)
        states.append(key)
    return i


def build_abstract_game_reference(
    game: SurveillanceGame, partition: Partition, limit: int | None = None
) -> AbstractGame:
    """Explore α_Q(G) from its initial state ``(a_init, t_init)`` (Section III).

    The reference path: one state at a time, in plain Python, on Python-int bitsets;
    :func:`build_abstract_game` must build the same game. With ``limit``, stop with
    :class:`GameTooLargeError` past that many target states.
    """
    model = BeliefModel(game)
    post_mask = model.post_mask
    block_post = [model.post(block) for block in partition.blocks]
    visible, hidden = model.visible, model.hidden
    agent_moves = game.agent_moves
    nt = game.n_target

    target_index: dict[tuple[int, int], int] = {}
    agent_index: dict[tuple[int, int], int] = {}
    target_states: list[tuple[int, int]] = []
    agent_states: list[tuple[int, int]] = []
    target_succ: list[list[tuple[int, int]]] = []
    agent_succ: list[list[int]] = []
    belief_number: dict[int, int] = {}

    def number(abstract: int) -> int:
        """(a, belief number) keys: "at t" is ``t``, a set of blocks ``nt + k``."""
        k = belief_number.get(abstract)
        if k is None:
            k = belief_number[abstract] = len(belief_number)
        return nt + k

    def target_state(key: tuple[int, int]) -> int:
        return _intern(target_index, target_states, key)

    def agent_state(key: tuple[int, int]) -> int:
        return _intern(agent_index, agent_states, key)

    target_state((game.agent_initial, game.target_initial))
    blocks_of: dict[int, int] = {}
    ut = va = 0
    while ut < len(target_states) or va < len(agent_states):
        while ut < len(target_states):
            if limit is not None and ut >= limit:
                raise GameTooLargeError(f"more than {limit} target states")
            a, b = target_states[ut]
            if b < nt:
                post = post_mask[b]
            else:
                post = 0
                for q in bitset.members(blocks_of[b]):
                    post |= block_post[q]
            succ = []
            unseen = post & hidden[a]
            if unseen:
                abstract_next = partition.alpha(unseen)
                b2 = number(abstract_next)
                blocks_of[b2] = abstract_next
                succ.append((UNSEEN, agent_state((a, b2))))
            succ += [(t, agent_state((a, t))) for t in bitset.members(post & visible[a])]
            target_succ.append(succ)
            ut += 1
        while va < len(agent_states):
            a, b = agent_states[va]
            agent_succ.append([target_state((a2, b)) for a2 in agent_moves[a]])
            va += 1
    t_ptr, t_dst = csr([[v for _, v in row] for row in target_succ])
    _, t_obs = csr([[o for o, _ in row] for row in target_succ])
    a_ptr, a_dst = csr(agent_succ)
    ordered = sorted(belief_number, key=belief_number.__getitem__)
    return AbstractGame(
        game=game,
        partition=partition,
        beliefs=packed.pack(ordered, packed.width(len(partition))),
        t_agent=np.asarray([a for a, _ in target_states], dtype=np.int64),
        t_belief=np.asarray([b for _, b in target_states], dtype=np.int64),
        a_agent=np.asarray([a for a, _ in agent_states], dtype=np.int64),
        a_belief=np.asarray([b for _, b in agent_states], dtype=np.int64),
        t_ptr=t_ptr,
        t_dst=t_dst,
        t_obs=t_obs,
        a_ptr=a_ptr,
        a_dst=a_dst,
    )
