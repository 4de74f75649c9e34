"""α_Q(G) for large games: the compiled explorer, one state at a time and resumable.

The Python side of the explorer kernel of :mod:`surveillance_synth.kernels`: it
owns the arrays the kernel fills (state keys, belief rows, CSR edges, hash tables of
keys and rows, a dense table for the states "seen at t") and doubles them when the
kernel reports one full. :func:`surveillance_synth.abstraction.explore.build_abstract_game`
hands a game to it once the game passes
:data:`surveillance_synth.kernels.constants.MIN_STATES` target states; the refinement loop's
race keeps one to resume the exact game with growing budgets.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from surveillance_synth import kernels
from surveillance_synth.abstraction.abstract_game import (
    AbstractGame,
    GameTooLargeError,
    Progress,
    agent_moves_csr,
    explorer_tables,
)
from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.kernels import constants
from surveillance_synth.model import packed
from surveillance_synth.model.arrays import Ints
from surveillance_synth.model.cells import CellCount
from surveillance_synth.model.game import SurveillanceGame


def explore_compiled(
    game: SurveillanceGame,
    partition: Partition,
    limit: int | None,
    progress: Progress | None,
    allowance: Ints | None = None,
) -> AbstractGame:
    """Explore α_Q(G) with a :class:`CompiledExplorer` (or raise past ``limit``)."""
    found = CompiledExplorer(game, partition, allowance).run(limit, progress)
    if found is None:
        raise GameTooLargeError(f"more than {limit} target states")
    return found


class CompiledExplorer:
    """α_Q(G) explored one state at a time by the compiled explorer.

    The explorer's loops are those of :mod:`surveillance_synth.kernels`.

    Target states are expanded in the order they are numbered; a new agent state is
    expanded (its moves) when it is met. The kernel returns every so many states (for
    the limit and progress) and when an array is full (it is then doubled). An
    exploration stopped at a limit keeps what it has built: :meth:`run` with a larger
    limit goes on from there, so racing the exact game with growing budgets costs no
    more than exploring it once.
    """

    def __init__(
        self, game: SurveillanceGame, partition: Partition, allowance: Ints | None = None
    ) -> None:
        """``allowance``: the safety guarantees' (target states past it are not expanded)."""
        k = kernels.load()
        if k is None:
            raise RuntimeError("the compiled explorer needs numba, which is not installed")
        self._k = k
        self.game, self.partition = game, partition
        na, nt = game.n_agent, game.n_target
        wb = packed.width(len(partition))
        vis, hid, post_loc, post_of_blocks, alpha = explorer_tables(game, partition)
        alpha_tab = alpha.table if alpha is not None else np.zeros((1, 256, wb), np.uint64)
        m_ptr, m_idx = agent_moves_csr(game)
        self._fixed: tuple[Any, ...] = (na, nt, vis, hid, post_loc, post_of_blocks.table)
        self._fixed += (alpha_tab, alpha is None, m_ptr, m_idx)
        wl = packed.width(nt)
        if allowance is None:
            allowance = np.full(na, nt, dtype=np.int64)
        gamma_tab = (
            np.zeros((1, 256, wl), np.uint64)
            if alpha is None
            else packed.ByteUnion(partition.blocks, wl).table
        )
        self._fixed += (np.asarray(allowance, dtype=np.int64), gamma_tab)
        counter = CellCount(game)  # p_K counts distinct cells (CONTRACT §3)
        self._fixed += (not counter.identity, counter.fold_table())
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
        self.c[constants.N_TARGET] = 1

    def run(
        self, limit: int | None = None, progress: Progress | None = None
    ) -> AbstractGame | None:
        """Go on exploring: the game when done, None once past ``limit`` target states."""
        arrays, slots, bits, c = self.arrays, self.slots, self.bits, self.c
        chunk = 1 << 17
        while limit is None or c[constants.N_TARGET] <= limit:
            code = self._k["explore"](
                *self._fixed, c,
                arrays["tkeys"], slots["t"], bits["t"],
                arrays["akeys"], slots["a"], bits["a"],
                arrays["brows"], slots["b"], bits["b"],
                arrays["t_ptr"], arrays["t_dst"], arrays["t_obs"],
                arrays["a_ptr"], arrays["a_dst"], self.dense,
                int(c[constants.DONE]) + chunk,
            )  # fmt: skip
            if code == constants.FINISHED:
                return self._game()
            if progress is not None:
                progress(int(c[constants.N_TARGET]))
            if code == constants.FULL:
                self._grow()
        return None

    def _game(self) -> AbstractGame:
        """The finished game; the explorer's arrays are cut to size in place (no copy)."""
        c, arrays, na = self.c, self.arrays, self.game.n_agent
        sizes = {
            "tkeys": int(c[constants.N_TARGET]),
            "akeys": int(c[constants.N_AGENT]),
            "brows": int(c[constants.N_BELIEF]),
            "t_ptr": int(c[constants.N_TARGET]) + 1,
            "a_ptr": int(c[constants.N_AGENT]) + 1,
            "t_dst": int(c[constants.N_T_EDGE]),
            "t_obs": int(c[constants.N_T_EDGE]),
            "a_dst": int(c[constants.N_A_EDGE]),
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

        need_a = int(c[constants.N_AGENT]) + nt + 1
        need_t = int(c[constants.N_TARGET]) + (nt + 1) * max_deg
        need_b = int(c[constants.N_BELIEF]) + 1
        fit("tkeys", need_t)
        fit("t_ptr", arrays["tkeys"].shape[0] + 1)
        fit("akeys", need_a)
        fit("a_ptr", arrays["akeys"].shape[0] + 1)
        fit("brows", need_b)
        fit("t_dst", int(c[constants.N_T_EDGE]) + nt + 1)
        fit("t_obs", int(c[constants.N_T_EDGE]) + nt + 1)
        fit("a_dst", int(c[constants.N_A_EDGE]) + (nt + 1) * max_deg)
        for name, need, keys, n in (
            ("t", need_t, "tkeys", constants.N_TARGET),
            ("a", need_a, "akeys", constants.N_AGENT),
            ("b", need_b, "brows", constants.N_BELIEF),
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
