"""Downward-closed families of beliefs and their operations (Sections II-B, V).

The belief-set game is monotone in the belief. If the agent wins from ``(a, B)`` it wins
from ``(a, B')`` for every non-empty ``B' ⊆ B``: from ``B'`` the target has fewer moves
(``post(B') ⊆ post(B)``, so a sighting of ``B'`` is one of ``B`` and its "not seen"
belief a subset of ``B``'s), the agent answers as it would from ``B``, and the beliefs
of the two runs stay subsets step by step. On the smaller run every ``p_K`` and agent
label holds wherever it held on the larger one, and an assumption ``GF NAME`` (``B``
meets the label) holds at fewer steps, which only makes the implication easier. So
every set of the GR(1) fixpoint (Section V) is, at each agent location, downward closed
in ``B`` and is kept as its antichain: the maximal beliefs (Doyen and Raskin's
antichains for games of imperfect information). Where the explicit game enumerates
millions of belief sets, a family often has a few maximal ones per location.

The controllable predecessor of a family ``Z`` at ``a`` has a closed form. Let ``W``
be the maximal beliefs of ``Z`` over ``a``'s moves and ``S`` their union (the locations
the agent can be told about). Then ``(a, B)`` is in ``CPre(Z)`` iff
``post(B) ⊆ (M \\ vis(a)) ∪ (S ∩ vis(a))`` for some ``M`` in ``W``: "not seen" leads
inside ``M``, each sighting to a location some move covers. The largest such ``B`` is
``pre∀`` of that set, so the maximal beliefs of ``CPre(Z)`` at ``a`` are among those
of one ``pre∀`` per ``M``: :meth:`BeliefFamilies.pre_at`.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable, Sequence
from itertools import combinations
from math import comb

from surveillance_synth import kernels
from surveillance_synth.errors import Unsuited
from surveillance_synth.model.belief import BeliefModel
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import Atom
from surveillance_synth.solve.antichains import rows as compiled_rows
from surveillance_synth.solve.antichains.rows import CompiledBeliefs, order

#: Maximal beliefs (bitsets), largest first.
Beliefs = tuple[int, ...]
#: A downward-closed family of beliefs: per agent location, its maximal beliefs.
Family = tuple[Beliefs, ...]

#: Maximal beliefs a family may hold in all before the engine gives up (:class:`Unsuited`).
MAX_ELEMENTS = 200_000


_order = order


def maximal(beliefs: Iterable[int], ops: BeliefFamilies | None = None) -> tuple[int, ...]:
    """The maximal non-empty sets among ``beliefs`` (largest first, then by value).

    A set is compared only with the larger ones kept (distinct sets of one size never
    contain each other). With ``ops`` the comparisons count as its work, and its check
    is called every 1024 sets.
    """
    larger: list[int] = []  # kept, of a size above the current one
    level: list[int] = []  # kept, of the current size
    size = -1
    for i, b in enumerate(sorted({b for b in beliefs if b}, key=_order)):
        if ops is not None:
            ops.work += (1 + len(larger)) * ops.width
            if not i % 1024:
                ops.check()
        if b.bit_count() != size:
            larger += level
            level, size = [], b.bit_count()
        if all(b & ~m for m in larger):
            level.append(b)
    return (*larger, *level)


def covers(family: Sequence[int], belief: int) -> bool:
    """Whether ``belief`` is in the downward closure of ``family`` (one location's)."""
    return any(not belief & ~m for m in family)


def merge(kept: tuple[int, ...], beliefs: Iterable[int]) -> tuple[int, ...]:
    """The maximal sets of ``kept`` (maximal already) and ``beliefs`` together."""
    new = [b for b in maximal(beliefs) if not covers(kept, b)]
    if not new:
        return kept
    # neither side covers a set of the other: together they are an antichain already
    return tuple(sorted((*(k for k in kept if not covers(new, k)), *new), key=_order))


def union(f: Family, g: Family) -> Family:
    """``f ∪ g``, location by location."""
    return tuple(
        merge(x, y) if len(x) >= len(y) else merge(y, x) for x, y in zip(f, g, strict=True)
    )


def meet(f: Family, g: Family, ops: BeliefFamilies) -> Family:
    """``f ∩ g``, location by location: the maximal intersections (counted as ``ops``' work)."""
    return tuple(maximal((m & n for m in x for n in y), ops) for x, y in zip(f, g, strict=True))


def element_count(f: Family) -> int:
    """The number of maximal beliefs ``f`` holds in all."""
    return sum(len(x) for x in f)


#: What an operation on families costs beyond the bytes it handles, in bytes (a kernel
#: call, its rows, Python's bookkeeping: about 45 us, in which the compiled subset tests
#: handle 27 000 bytes). Measured alone on the bench's maps of sides 10-15 on a quiet
#: machine (bench/synth.md, "Issue 30, third pass", ``bench_liveness.py --rates``):
#: seconds = (bytes + 27 000 x operations) / 600M within 0.77-1.45x on all 31 answered,
#: where bytes alone went from 12M to 643M a second (1.9G on random 15x15 #0, whose
#: subset tests stop at their first word: 3.3x there). Since merges are one kernel call
#: that model gives 0.89-2.07x the seconds measured ("Issue 30, fourth pass").
OPERATION_WORK = 27_000

#: Work (bytes of beliefs handled) done in Python before the compiled loops are loaded:
#: loading numba takes 0.4-0.7 s, about 4M bytes of the Python loops' work, more than
#: the whole of a small game's (the paper's, or a map refinement answers in a tenth of a
#: second); the work counted is the same either way.
COMPILE_AFTER = 4_000_000


class BeliefFamilies:
    """The operations on downward-closed families for one game (module docstring).

    With ``compiled`` (None: when numba is installed) the quadratic loops run on rows of
    words (:mod:`~surveillance_synth.solve.antichains.rows`), with the same results.
    """

    def __init__(
        self,
        game: SurveillanceGame,
        check: Callable[[], None],
        progress: Callable[[int], None] | None = None,
        *,
        compiled: bool | None = None,
    ) -> None:
        self.game = game
        self.model = BeliefModel(game)
        self._check, self._progress = check, progress
        #: the work done so far, in bytes of beliefs handled: ``pre∀`` evaluations and
        #: subset tests of :func:`maximal`, and ``COUNTEREXAMPLE_NODE_WORK`` sets a
        #: counterexample node (:mod:`~surveillance_synth.solve.antichains.proofs`)
        self.work = 0
        #: operations on families and counterexample nodes so far, each of which costs
        #: about :data:`OPERATION_WORK` bytes beyond its own (:meth:`done`)
        self.operations = 0
        self.width = (game.n_target + 7) // 8
        self.full = game.all_targets
        self.visible = game.visible
        self.predecessors = self._predecessors()
        self.fast: CompiledBeliefs | None = None
        #: compile at the first check past :data:`COMPILE_AFTER` (None: no more to do)
        self._compile_at: int | None = None if compiled is False else COMPILE_AFTER
        if compiled:
            self._compile()
            if self.fast is None:
                raise ImportError("the compiled antichain loops need numba")
        #: agent locations whose moves reach each location (whose CPre it affects)
        self.movers: list[set[int]] = [set() for _ in range(game.n_agent)]
        for a, moves in enumerate(game.agent_moves):
            for b in moves:
                self.movers[b].add(a)

    def check(self) -> None:
        """The caller's ``check``, then its ``progress`` with the work done so far."""
        self._check()
        if self._compile_at is not None and self.work >= self._compile_at:
            self._compile()
        if self._progress is not None:
            self._progress(self.done())

    def done(self) -> int:
        """The work done so far in bytes, each operation's cost counted (the race's measure)."""
        return self.work + OPERATION_WORK * self.operations

    def _compile(self) -> None:
        """The compiled loops from now on (the same sets in the same order), if numba is here."""
        self._compile_at = None
        loaded = kernels.load()
        if loaded is not None:
            self.fast = CompiledBeliefs(loaded, self.game.n_target, self.full, self.predecessors)

    def _predecessors(self) -> list[list[int]]:
        """Per byte of a belief and its value, the target locations moving into it."""
        pred = [0] * self.game.n_target
        for t, moves in enumerate(self.game.target_moves):
            for s in moves:
                pred[s] |= 1 << t
        table = []
        for base in range(0, self.game.n_target, 8):
            row = [0] * 256
            for v in range(1, 256):
                low = v & -v
                t = base + low.bit_length() - 1
                row[v] = row[v ^ low] | (pred[t] if t < self.game.n_target else 0)
            table.append(row)
        return table

    def pre_all(self, inside: int) -> int:
        """``pre∀``: the locations all of whose target moves stay in ``inside``."""
        outside, reach = self.full & ~inside, 0
        for k, row in enumerate(self.predecessors):
            byte = outside >> 8 * k & 255
            if byte:
                reach |= row[byte]
        return self.full & ~reach

    def top(self) -> Family:
        """Every belief at every location."""
        return tuple((self.full,) for _ in range(self.game.n_agent))

    def empty(self) -> Family:
        """No belief anywhere."""
        return tuple(() for _ in range(self.game.n_agent))

    def within(self, k: int, a: int, belief: int) -> tuple[int, ...]:
        """The maximal subsets of ``belief`` with at most ``k`` cells hidden from ``a``.

        Cells are ``target.cells`` (CONTRACT §3): a maximal subset keeps every hidden
        location of the ``k`` cells it keeps.
        """
        seen, hidden = belief & self.visible[a], belief & ~self.visible[a]
        counter = self.model.cells
        n = hidden.bit_count() if counter is None else counter.count(hidden)
        if n <= k:
            return (belief,)
        if comb(n, k) > MAX_ELEMENTS:
            raise Unsuited(f"p{k} meets a belief of {n} hidden cells in C({n}, {k}) ways")
        if counter is None:
            cells = [1 << t for t in range(hidden.bit_length()) if hidden >> t & 1]
        else:
            cells = list(counter.cells_of(hidden).values())
        return tuple(seen | sum(c) for c in combinations(cells, k)) if k else (seen,)

    def holding(self, atom: Atom, f: Family) -> Family:
        """The beliefs of ``f`` where a guarantee's atom holds."""
        if atom.k is not None:
            k = atom.k
            return tuple(
                self.maximal(s for m in x for s in self.within(k, a, m)) for a, x in enumerate(f)
            )
        assert atom.label is not None
        inside = self.game.agent_labels[atom.label]
        return tuple(x if (a in inside) != atom.negated else () for a, x in enumerate(f))

    def avoiding(self, label: str, f: Family) -> Family:
        """The beliefs of ``f`` that do not meet target label ``label`` (an assumption fails)."""
        outside = self.full & ~self.game.target_labels[label]
        return tuple(self.maximal(m & outside for m in x) for x in f)

    def moved_into(self, z: Family, a: int) -> tuple[set[int], int]:
        """The beliefs of ``z`` over ``a``'s moves, and their union.

        Not reduced: a smaller belief only adds a smaller predecessor.
        """
        w = {m for b in self.game.agent_moves[a] for m in z[b]}
        told = 0
        for m in w:
            told |= m
        return w, told

    def pre_at(self, a: int, w: Iterable[int], told: int) -> set[int]:
        """The largest beliefs at ``a`` whose every observation is covered.

        "Not seen" by one of ``w``, a sighting by ``told`` (module docstring).
        """
        v = self.visible[a]
        out = {self.pre_all((m & ~v) | (told & v)) for m in w}
        self.work += len(out) * self.width  # a table row per byte
        return out

    def maximal_pre(self, a: int, w: Collection[int], told: int) -> tuple[int, ...]:
        """``maximal(pre_at(a, w, told))``, counted as the two are (one operation)."""
        self.operations += 1
        if self.fast is None or len(w) < compiled_rows.SMALL // 4:
            return self._maximal(self.pre_at(a, w, told), counted=True)
        rows = self.fast.pre_all(w, self.visible[a], told)
        unique = self.fast.sorted_unique(rows)
        self.work += unique[2] * self.width
        return self.fast.maximal_sorted(unique, (self._add_work, self.check))

    def _add_work(self, work: int) -> None:
        self.work += work

    def maximal(self, beliefs: Iterable[int], counted: bool = True) -> tuple[int, ...]:
        """:func:`maximal`, its comparisons counted as work unless not ``counted``."""
        self.operations += 1
        return self._maximal(beliefs, counted)

    def _maximal(self, beliefs: Iterable[int], counted: bool) -> tuple[int, ...]:
        if self.fast is not None:
            beliefs = list(beliefs)
            if len(beliefs) >= compiled_rows.SMALL // 4:
                rows = self.fast.rows(beliefs)
                return self.fast.maximal(rows, (self._add_work, self.check) if counted else None)
        return maximal(beliefs, self if counted else None)

    def covers(self, family: tuple[int, ...], belief: int) -> bool:
        """:func:`covers`."""
        if self.fast is None or len(family) < compiled_rows.SMALL // 4:
            return covers(family, belief)
        return self.fast.covers(family, belief)

    def uncovered(
        self, family: tuple[int, ...], beliefs: Sequence[int], *, keep: bool = True
    ) -> list[int]:
        """The ``beliefs`` outside the downward closure of ``family`` (in their order).

        ``keep``: ``family`` is in use for a while (its rows are kept for reuse).
        """
        self.operations += 1
        return self._uncovered(family, beliefs, keep)

    def _uncovered(self, family: tuple[int, ...], beliefs: Sequence[int], keep: bool) -> list[int]:
        if self.fast is None or len(family) * len(beliefs) < compiled_rows.SMALL or not beliefs:
            return [b for b in beliefs if not covers(family, b)]
        return self.fast.uncovered(family, beliefs, keep=keep)

    def merge(
        self, kept: tuple[int, ...], beliefs: Iterable[int], *, antichain: bool = False
    ) -> tuple[int, ...]:
        """:func:`merge` (``antichain``: ``beliefs`` is a tuple of maximal sets already)."""
        self.operations += 1
        new = beliefs if antichain else self._maximal(beliefs, counted=False)
        assert isinstance(new, tuple)
        if self.fast is not None and len(kept) * len(new) >= compiled_rows.SMALL:
            return self.fast.merge(kept, new)
        fresh = self._uncovered(kept, new, True)
        if not fresh:
            return kept
        old = self._uncovered(tuple(fresh), kept, False)
        return tuple(sorted((*old, *fresh), key=_order))

    def union(self, f: Family, g: Family) -> Family:
        """:func:`union`."""
        return tuple(
            self.merge(x, y, antichain=True)
            if len(x) >= len(y)
            else self.merge(y, x, antichain=True)
            for x, y in zip(f, g, strict=True)
        )

    def meet(self, f: Family, g: Family) -> Family:
        """:func:`meet`."""
        return tuple(self.maximal(m & n for m in x for n in y) for x, y in zip(f, g, strict=True))
