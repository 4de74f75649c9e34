"""The GR(1) fixpoint (Section V) on downward-closed families of beliefs.

``νZ. ∧_j μY. ∨_i νX. (g_j ∧ CPre Z) ∨ CPre Y ∨ (¬a_i ∧ CPre X)``, every set kept as its
maximal beliefs per agent location (:mod:`~surveillance_synth.solve.antichains.families`),
and safety guarantees as the allowance of hidden locations at each location. The
solution keeps each least fixpoint's layers (for the strategy) and each iteration of
``νZ`` (for the target's counterexample): :mod:`~surveillance_synth.solve.antichains.proofs`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from surveillance_synth.errors import Unsuited
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import Atom, Spec
from surveillance_synth.solve.antichains import families
from surveillance_synth.solve.antichains.families import (
    BeliefFamilies,
    Beliefs,
    Family,
    element_count,
)
from surveillance_synth.solve.solved_game import safety_allowance

log = logging.getLogger(__name__)


@dataclass
class Layer:
    """One step ``r`` of a guarantee's least fixpoint.

    ``Y^r``, its ``X^r_i`` and ``CPre(Y^{r-1})`` (the beliefs that move closer).
    """

    y: Family
    xs: tuple[Family, ...]
    closer: Family


@dataclass
class Solution:
    """The GR(1) fixpoint on families.

    The winning family ``z`` (when not ``realizable``, the first iteration of ``νZ``
    without the initial state); per guarantee its ``goal`` (the guarantee with a move
    into ``z``) and its least fixpoint's ``layers``; the ``levels`` the target's
    counterexample is read from (:func:`~.proofs.counterexample_from`).
    """

    z: Family
    goals: list[Family]
    layers: list[list[Layer]]
    realizable: bool
    #: per iteration ``k`` of ``νZ``: ``Z^k`` and each guarantee's ``μY`` computed from it
    levels: list[tuple[Family, list[Family]]] = field(default_factory=list)


class AntichainSolver:
    """GR(1) (Section V) on downward-closed families of beliefs (module docstring).

    ``compiled``: :class:`~.families.BeliefFamilies`' (None: when numba is installed).
    """

    def __init__(
        self,
        game: SurveillanceGame,
        spec: Spec,
        check: Callable[[], None],
        progress: Callable[[int], None] | None = None,
        *,
        compiled: bool | None = None,
    ) -> None:
        self.game, self.spec = game, spec
        self.ops = BeliefFamilies(game, check, progress, compiled=compiled)
        self.guarantees: list[Atom | None] = list(spec.buchi) or [None]
        allowance = safety_allowance(game, spec)
        self.allowance = None if allowance is None else [int(x) for x in allowance]

    def safe_at(self, a: int, beliefs: tuple[int, ...]) -> tuple[int, ...]:
        """The beliefs among ``beliefs`` at ``a`` where every safety guarantee holds."""
        if self.allowance is None:
            return beliefs
        k = self.allowance[a]
        within = self.ops.within
        return () if k < 0 else self.ops.maximal(s for m in beliefs for s in within(k, a, m))

    def cpre(self, z: Family, changed: Iterable[int] | None = None, old: Family = ()) -> Family:
        """The safe controllable predecessor of ``z``.

        At every location, or only at those whose moves reach a ``changed`` one (the
        others kept from ``old``).
        """
        ops, n = self.ops, self.game.n_agent
        if changed is None:
            redo: Iterable[int] = range(n)
            out: list[Beliefs] = [()] * n
        else:
            redo = set().union(*(ops.movers[b] for b in changed))
            out = list(old)
        for a in redo:
            ops.check()
            w, told = ops.moved_into(z, a)
            out[a] = self.safe_at(a, ops.maximal_pre(a, w, told))
        return self._checked(out)

    def _checked(self, f: list[Beliefs]) -> Family:
        self.ops.check()
        most = families.MAX_ELEMENTS
        if sum(map(len, f)) > most:
            raise Unsuited(f"a family outgrew {most} maximal beliefs")
        return tuple(f)

    def solve(
        self, *, whole: bool = False, certify: Callable[[Solution], bool] | None = None
    ) -> Solution:
        """The GR(1) fixpoint (Section V), on families.

        ``νZ. ∧_j μY. ∨_i νX. (g_j ∧ CPre Z) ∨ CPre Y ∨ (¬a_i ∧ CPre X)``. The iterations
        of ``νZ`` only shrink, so they stop as soon as one loses the initial state (the
        spec is unrealizable; :attr:`Solution.z` is then that iteration, not the fixpoint),
        unless ``whole`` (the whole winning region is wanted). ``certify`` is asked of
        each iteration ``Z^{k+1}`` (with the goals and layers of ``Z^k``) whether it
        proves the spec realizable already (a strategy that stays in it:
        :func:`~.proofs.strategy_from`); if it does, that is the solution.
        """
        z = tuple(self.safe_at(a, x) for a, x in enumerate(self.ops.top()))
        levels: list[tuple[Family, list[Family]]] = []
        a0, t0 = self.game.agent_initial, 1 << self.game.target_initial
        while True:
            goals, layers = [], []
            common: Family | None = None
            cz = self.cpre(z)
            for atom in self.guarantees:
                goal = cz if atom is None else self.ops.holding(atom, cz)
                steps = self._least(goal)
                goals.append(goal)
                layers.append(steps)
                common = steps[-1].y if common is None else self.ops.meet(common, steps[-1].y)
            assert common is not None
            levels.append((z, [steps[-1].y for steps in layers]))
            log.info(
                "antichains: Z has %d maximal beliefs, now %d",
                element_count(z),
                element_count(common),
            )
            if common == z:
                break
            if certify is not None and not whole:
                candidate = Solution(common, goals, layers, True, levels)
                if self.ops.covers(common[a0], t0) and certify(candidate):
                    log.info("antichains: Z after %d iterations is won already", len(levels))
                    return candidate
            z = common
            if not whole and not self.ops.covers(z[a0], t0):
                # νZ ⊆ Z: the initial state is lost already. Every state the target's
                # counterexample reaches has a level at most the initial one's, which
                # these levels decide (counterexample_from): the rest is not needed.
                log.info("antichains: the initial state is out of Z after %d", len(levels))
                break
        realizable = self.ops.covers(z[a0], t0)
        return Solution(z, goals, layers, realizable, levels)

    def _least(self, goal: Family) -> list[Layer]:
        """``μY. ∨_i νX. goal ∨ CPre Y ∨ (¬a_i ∧ CPre X)``, step by step."""
        y = self.ops.empty()
        growing = GrowingPredecessor(self)
        cy, start = y, goal
        steps: list[Layer] = []
        while True:
            xs = tuple(self._greatest(start, label) for label in self.spec.assumptions) or (start,)
            nxt = xs[0]
            for x in xs[1:]:
                nxt = self.ops.union(nxt, x)
            steps.append(Layer(nxt, xs, cy))
            if nxt == y:
                return steps
            changed = {a for a in range(self.game.n_agent) if nxt[a] != y[a]}
            y = nxt
            cy, grown = growing.update(y, changed)
            start = tuple(
                self.ops.merge(x, grown[a], antichain=True) if a in grown else x
                for a, x in enumerate(start)
            )

    def _greatest(self, start: Family, label: str) -> Family:
        """``νX. start ∨ (¬a ∧ CPre X)``: stay where assumption ``label`` fails, or start."""
        x = self.ops.top()
        cx = self.cpre(x)
        while True:
            nxt = self.ops.union(start, self.ops.avoiding(label, cx))
            if nxt == x:
                return x
            changed = {a for a in range(self.game.n_agent) if nxt[a] != x[a]}
            x = nxt
            cx = self.cpre(x, changed, cx)


class GrowingPredecessor:
    """``CPre`` of a family that only gains beliefs (a least fixpoint's ``Y``).

    Kept up to date: at a location only the beliefs new among its moves' are taken
    back, unless the locations it can be told about grew (then all are). A location's
    beliefs as of the last update and their union are kept, so the new ones are found
    once per changed location, not once per location moving into it.
    """

    def __init__(self, solver: AntichainSolver) -> None:
        self.solver = solver
        n = solver.game.n_agent
        self.told = [0] * n
        self.done: list[set[int]] = [set() for _ in range(n)]
        self.out: list[tuple[int, ...]] = [()] * n
        self.seen: list[set[int]] = [set() for _ in range(n)]  # z's beliefs at the last update
        self.union = [0] * n  # their union

    def _new(self, z: Family, changed: Iterable[int]) -> dict[int, set[int]]:
        """Per location of ``changed``, the beliefs of ``z`` there new since the last update."""
        new: dict[int, set[int]] = {}
        for b in changed:
            now = set(z[b])
            new[b] = now - self.seen[b]
            self.seen[b] = now
            for m in new[b]:  # the closure grew: the union of its maximal beliefs did too
                self.union[b] |= m
        return new

    def update(self, z: Family, changed: Iterable[int]) -> tuple[Family, dict[int, Beliefs]]:
        """``CPre(z)`` for ``z`` grown at ``changed``; and where it grew, by which beliefs."""
        solver, ops = self.solver, self.solver.ops
        grown: dict[int, Beliefs] = {}
        base: Beliefs
        new = self._new(z, changed)
        for a in set().union(*(ops.movers[b] for b in new)):
            ops.check()
            moves = solver.game.agent_moves[a]
            told = 0
            for b in moves:
                told |= self.union[b]
            if told != self.told[a]:
                w = {m for b in moves for m in z[b]}
                self.told[a], self.done[a], base = told, set(), ()
            else:
                w = set().union(*(new[b] for b in moves if b in new)) - self.done[a]
                base = self.out[a]
            self.done[a] |= w
            taken = solver.safe_at(a, ops.maximal_pre(a, w, told))
            fresh = ops.uncovered(base, taken)
            if fresh:
                self.out[a] = ops.merge(base, tuple(fresh), antichain=True)
                grown[a] = tuple(fresh)
        return solver._checked(self.out), grown
