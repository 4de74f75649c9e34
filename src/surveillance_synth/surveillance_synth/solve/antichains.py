"""The belief-set game solved on downward-closed families of beliefs (Sections II-B, V).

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
of one ``pre∀`` per ``M``.

A strategy is read off the fixpoint's layers with the classic GR(1) ranks. Its nodes
carry maximal beliefs (a node's belief covers the true one: CONTRACT §4 asks no more),
over the finest partition; they are few, since the antichains are.

When the agent loses a spec without assumptions, the target's counterexample is read
off the same fixpoint's iterations (:func:`counterexample_from`): at each state the
target makes one observation, so the graph is what one target strategy reaches under
every agent move, not the whole game.

A spec whose ``p_K`` atoms meet large beliefs in too many ways (``G p10`` over a belief
of fifty hidden locations has C(50, 10) maximal subsets) is not for this engine:
:class:`Unsuited` says so, and the caller solves the explicit game instead.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from itertools import combinations
from math import comb
from typing import Any

from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.errors import Unsuited
from surveillance_synth.model.belief import UNSEEN, BeliefModel, observation_key
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import Atom, Spec
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.solve.encoding import safety_allowance
from surveillance_synth.solve.strategy import Strategy

log = logging.getLogger(__name__)

#: Maximal beliefs (bitsets), largest first.
Beliefs = tuple[int, ...]
#: A downward-closed family of beliefs: per agent location, its maximal beliefs.
Family = tuple[Beliefs, ...]

#: Maximal beliefs a family may hold in all before the engine gives up (:class:`Unsuited`).
MAX_ELEMENTS = 200_000
#: Nodes :func:`counterexample_from` may reach before the engine gives up (:class:`Unsuited`).
MAX_COUNTEREXAMPLE_NODES = 200_000
#: A node of the counterexample counts as this many sets handled (:attr:`BeliefFamilies.work`;
#: measured: about 5 000 nodes a second against 400 000 sets on a 57-cell map).
COUNTEREXAMPLE_NODE_WORK = 80


def _order(b: int) -> tuple[int, int]:
    return -b.bit_count(), b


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


def _union(f: Family, g: Family) -> Family:
    return tuple(
        merge(x, y) if len(x) >= len(y) else merge(y, x) for x, y in zip(f, g, strict=True)
    )


def _meet(f: Family, g: Family, ops: BeliefFamilies) -> Family:
    return tuple(maximal((m & n for m in x for n in y), ops) for x, y in zip(f, g, strict=True))


def _size(f: Family) -> int:
    return sum(len(x) for x in f)


class BeliefFamilies:
    """The operations on downward-closed families for one game (module docstring)."""

    def __init__(
        self,
        game: SurveillanceGame,
        check: Callable[[], None],
        progress: Callable[[int], None] | None = None,
    ) -> None:
        self.game = game
        self.model = BeliefModel(game)
        self._check, self._progress = check, progress
        #: the work done so far, in bytes of beliefs handled: ``pre∀`` evaluations and
        #: subset tests of :func:`maximal`, and :data:`COUNTEREXAMPLE_NODE_WORK` sets a
        #: counterexample node (measured: their times are about proportional to it)
        self.work = 0
        self.width = (game.n_target + 7) // 8
        self.full = game.all_targets
        self.visible = game.visible
        self.predecessors = self._predecessors()
        #: agent locations whose moves reach each location (whose CPre it affects)
        self.movers: list[set[int]] = [set() for _ in range(game.n_agent)]
        for a, moves in enumerate(game.agent_moves):
            for b in moves:
                self.movers[b].add(a)

    def check(self) -> None:
        """The caller's ``check``, then its ``progress`` with the work done so far."""
        self._check()
        if self._progress is not None:
            self._progress(self.work)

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
        """The maximal subsets of ``belief`` with at most ``k`` locations hidden from ``a``."""
        seen, hidden = belief & self.visible[a], belief & ~self.visible[a]
        n = hidden.bit_count()
        if n <= k:
            return (belief,)
        if comb(n, k) > MAX_ELEMENTS:
            raise Unsuited(f"p{k} meets a belief of {n} hidden locations in C({n}, {k}) ways")
        cells = [1 << t for t in range(hidden.bit_length()) if hidden >> t & 1]
        return tuple(seen | sum(c) for c in combinations(cells, k)) if k else (seen,)

    def holding(self, atom: Atom, f: Family) -> Family:
        """The beliefs of ``f`` where a guarantee's atom holds."""
        if atom.k is not None:
            k = atom.k
            return tuple(
                maximal((s for m in x for s in self.within(k, a, m)), self) for a, x in enumerate(f)
            )
        assert atom.label is not None
        inside = self.game.agent_labels[atom.label]
        return tuple(x if (a in inside) != atom.negated else () for a, x in enumerate(f))

    def avoiding(self, label: str, f: Family) -> Family:
        """The beliefs of ``f`` that do not meet target label ``label`` (an assumption fails)."""
        outside = self.full & ~self.game.target_labels[label]
        return tuple(maximal((m & outside for m in x), self) for x in f)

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

    The winning family ``z``; per guarantee its ``goal`` (the guarantee with a move
    into ``z``) and its least fixpoint's ``layers``; the ``levels`` the target's
    counterexample is read from (:func:`counterexample_from`).
    """

    z: Family
    goals: list[Family]
    layers: list[list[Layer]]
    realizable: bool
    #: per iteration ``k`` of ``νZ``: ``Z^k`` and each guarantee's ``μY`` computed from it
    levels: list[tuple[Family, list[Family]]] = field(default_factory=list)


class AntichainSolver:
    """GR(1) (Section V) on downward-closed families of beliefs (module docstring)."""

    def __init__(
        self,
        game: SurveillanceGame,
        spec: Spec,
        check: Callable[[], None],
        progress: Callable[[int], None] | None = None,
    ) -> None:
        self.game, self.spec = game, spec
        self.ops = BeliefFamilies(game, check, progress)
        self.guarantees: list[Atom | None] = list(spec.buchi) or [None]
        allowance = safety_allowance(game, spec)
        self.allowance = None if allowance is None else [int(x) for x in allowance]

    def safe_at(self, a: int, beliefs: tuple[int, ...]) -> tuple[int, ...]:
        """The beliefs among ``beliefs`` at ``a`` where every safety guarantee holds."""
        if self.allowance is None:
            return beliefs
        k = self.allowance[a]
        within = self.ops.within
        return () if k < 0 else maximal((s for m in beliefs for s in within(k, a, m)), self.ops)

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
            out[a] = self.safe_at(a, maximal(ops.pre_at(a, w, told), ops))
        return self._checked(out)

    def _checked(self, f: list[Beliefs]) -> Family:
        self.ops.check()
        if sum(map(len, f)) > MAX_ELEMENTS:
            raise Unsuited(f"a family outgrew {MAX_ELEMENTS} maximal beliefs")
        return tuple(f)

    def solve(self) -> Solution:
        """The GR(1) fixpoint (Section V), on families.

        ``νZ. ∧_j μY. ∨_i νX. (g_j ∧ CPre Z) ∨ CPre Y ∨ (¬a_i ∧ CPre X)``.
        """
        z = tuple(self.safe_at(a, x) for a, x in enumerate(self.ops.top()))
        levels: list[tuple[Family, list[Family]]] = []
        while True:
            goals, layers = [], []
            meet: Family | None = None
            cz = self.cpre(z)
            for atom in self.guarantees:
                goal = cz if atom is None else self.ops.holding(atom, cz)
                steps = self._least(goal)
                goals.append(goal)
                layers.append(steps)
                meet = steps[-1].y if meet is None else _meet(meet, steps[-1].y, self.ops)
            assert meet is not None
            levels.append((z, [steps[-1].y for steps in layers]))
            log.info("antichains: Z has %d maximal beliefs, now %d", _size(z), _size(meet))
            if meet == z:
                break
            z = meet
        t0 = 1 << self.game.target_initial
        realizable = covers(z[self.game.agent_initial], t0)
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
                nxt = _union(nxt, x)
            steps.append(Layer(nxt, xs, cy))
            if nxt == y:
                return steps
            changed = {a for a in range(self.game.n_agent) if nxt[a] != y[a]}
            y = nxt
            cy, grown = growing.update(y, changed)
            start = tuple(merge(x, grown[a]) if a in grown else x for a, x in enumerate(start))

    def _greatest(self, start: Family, label: str) -> Family:
        """``νX. start ∨ (¬a ∧ CPre X)``: stay where assumption ``label`` fails, or start."""
        x = self.ops.top()
        cx = self.cpre(x)
        while True:
            nxt = _union(start, self.ops.avoiding(label, cx))
            if nxt == x:
                return x
            changed = {a for a in range(self.game.n_agent) if nxt[a] != x[a]}
            x = nxt
            cx = self.cpre(x, changed, cx)


class GrowingPredecessor:
    """``CPre`` of a family that only gains beliefs (a least fixpoint's ``Y``).

    Kept up to date: at a location only the beliefs new among its moves' are taken
    back, unless the locations it can be told about grew (then all are).
    """

    def __init__(self, solver: AntichainSolver) -> None:
        self.solver = solver
        n = solver.game.n_agent
        self.told = [0] * n
        self.done: list[set[int]] = [set() for _ in range(n)]
        self.out: list[tuple[int, ...]] = [()] * n

    def update(self, z: Family, changed: Iterable[int]) -> tuple[Family, dict[int, Beliefs]]:
        """``CPre(z)`` for ``z`` grown at ``changed``; and where it grew, by which beliefs."""
        solver, ops = self.solver, self.solver.ops
        grown: dict[int, Beliefs] = {}
        base: Beliefs
        for a in set().union(*(ops.movers[b] for b in changed)):
            ops.check()
            w, told = ops.moved_into(z, a)
            if told != self.told[a]:
                self.told[a], self.done[a], base = told, set(), ()
            else:
                w -= self.done[a]
                base = self.out[a]
            self.done[a] |= w
            taken = solver.safe_at(a, maximal(ops.pre_at(a, w, told), ops))
            fresh = [b for b in taken if not covers(base, b)]
            if fresh:
                self.out[a] = merge(base, fresh)
                grown[a] = tuple(fresh)
        return solver._checked(self.out), grown


def strategy_from(solution: Solution, solver: AntichainSolver) -> Strategy:
    """A finite-state controller from the fixpoint's layers (the GR(1) ranks, Section V).

    Memory is the guarantee pursued. At ``(a, M, j)``: with ``M`` in guarantee ``j``'s
    goal, move into ``Z`` and pursue ``j + 1``; else at ``M``'s least rank ``r``, move
    into ``Y^{r-1}`` when possible, else stay in the first ``X^r_i`` holding ``M`` (where
    assumption ``i`` fails). Each "not seen" belief is raised to a maximal belief of the
    family moved into, so the nodes are the antichains' elements.
    """
    game, model = solver.game, solver.ops.model
    index: dict[tuple[int, int, bool, int], int] = {}
    agents: list[int] = []
    beliefs: list[tuple[str, Any]] = []
    memories: list[int] = []
    nxt: list[dict[str, int]] = []
    todo: deque[tuple[int, int, bool, int]] = deque()

    def node(key: tuple[int, int, bool, int]) -> int:
        if key not in index:
            index[key] = len(agents)
            a, belief, known, j = key
            agents.append(a)
            beliefs.append(("at", belief.bit_length() - 1) if known else ("blocks", _cells(belief)))
            memories.append(j)
            nxt.append({})
            todo.append(key)
        return index[key]

    initial = node((game.agent_initial, 1 << game.target_initial, True, 0))
    done = 0
    while todo:
        key = todo.popleft()
        done += 1
        if done % 256 == 0:
            solver.ops.check()
        a, belief, _, j = key
        into, j_next = _aim(solution, solver, a, belief, j)
        row = nxt[index[key]]
        for obs, after in model.observations(a, belief):
            move = next(b for b in game.agent_moves[a] if covers(into[b], after))
            if obs == UNSEEN:
                raised = next(m for m in into[move] if not after & ~m)
                row[observation_key(obs)] = node((move, raised, False, j_next))
            else:
                row[observation_key(obs)] = node((move, after, True, j_next))
    return Strategy(
        spec=solver.spec.text,
        game=game,
        partition=Partition.singletons(game.n_target),
        initial=initial,
        agents=agents,
        beliefs=beliefs,
        memories=memories,
        next=nxt,
    )


def _cells(belief: int) -> tuple[int, ...]:
    return tuple(t for t in range(belief.bit_length()) if belief >> t & 1)


def _aim(
    solution: Solution, solver: AntichainSolver, a: int, belief: int, j: int
) -> tuple[Family, int]:
    """The family the agent moves into from ``(a, belief)`` pursuing guarantee ``j``.

    And the guarantee it pursues next.
    """
    if covers(solution.goals[j][a], belief):
        return solution.z, (j + 1) % len(solver.guarantees)
    layers = solution.layers[j]
    r = next(r for r, step in enumerate(layers) if covers(step.y[a], belief))
    if covers(layers[r].closer[a], belief):
        return layers[r - 1].y, j
    return next(x for x in layers[r].xs if covers(x[a], belief)), j


def _smallest_first(observation: tuple[int, int]) -> tuple[int, int]:
    """Observations by the size of the belief they leave (sightings first), then location."""
    obs, after = observation
    return after.bit_count(), obs


def counterexample_from(
    solution: Solution,
    solver: AntichainSolver,
    limit: int = MAX_COUNTEREXAMPLE_NODES,
) -> ConcreteCounterexample:
    """The target's winning strategy read off the levels of ``νZ`` (specs without assumptions).

    A state's level is the last ``Z^k`` holding it (it is not in ``Z^{k+1}``, so some
    guarantee ``j`` has ``s ∉ Y_j(Z^k)``; take the first). Where ``j``'s atom holds,
    ``s ∉ CPre(Z^k)``: the target makes an observation after which every agent move
    leaves ``Z^k`` (the level drops). Elsewhere ``s ∉ CPre(Y_j(Z^k))``: every agent move
    stays outside ``Y_j(Z^k) ⊇ Z^{k+1}``, so the level stays or drops, and where it stays
    the first such guarantee is ``j`` or an earlier one. So along any cycle the level and
    ``j`` are constant and ``j``'s atom never holds (the level would drop): the target
    wins every play, or it ends at a state outside ``Z^0`` (a safety guarantee
    violated). No memory is needed: a node is a belief state. The graph holds what that
    strategy reaches under every agent move, the observation leaving the smallest belief
    preferred (a sighting keeps the graph small). Raises :class:`Unsuited` past
    ``limit`` nodes.
    """
    if solver.spec.assumptions:
        raise ValueError("counterexample_from reads specs without assumptions")
    game, model, levels = solver.game, solver.ops.model, solution.levels
    cex = ConcreteCounterexample(target_initial=game.target_initial)
    index: dict[tuple[int, int], int] = {}
    todo: deque[tuple[int, int]] = deque()

    def node(a: int, belief: int) -> int:
        key = (a, belief)
        if key not in index:
            if len(index) >= limit:
                raise Unsuited(f"the target's counterexample outgrew {limit} nodes")
            violates = not covers(levels[0][0][a], belief)  # outside Z^0: a leaf
            index[key] = cex.add(a, belief, violates=violates)
            if not violates:
                todo.append(key)
        return index[key]

    cex.initial = node(game.agent_initial, 1 << game.target_initial)
    expanded = 0
    while todo:
        a, belief = key = todo.popleft()
        solver.ops.work += COUNTEREXAMPLE_NODE_WORK * solver.ops.width
        expanded += 1
        if expanded % 64 == 0:
            solver.ops.check()
        z, ys = next((z, ys) for z, ys in reversed(levels) if covers(z[a], belief))
        j = next(i for i, y in enumerate(ys) if not covers(y[a], belief))
        atom = solver.guarantees[j]
        away = z if atom is None or model.holds(atom, a, belief) else ys[j]
        obs, after = next(
            (o, b)
            for o, b in sorted(model.observations(a, belief), key=_smallest_first)
            if not any(covers(away[a2], b) for a2 in game.agent_moves[a])
        )
        d = index[key]
        cex.observations[d] = None if obs == UNSEEN else obs
        cex.next[d] = {a2: node(a2, after) for a2 in game.agent_moves[a]}
    return cex


def within_seconds(check: Callable[[], None], seconds: float | None) -> Callable[[], None]:
    """``check``, and :class:`Unsuited` once ``seconds`` have passed (None: never)."""
    if seconds is None:
        return check
    deadline = time.perf_counter() + seconds

    def checked() -> None:
        check()
        if time.perf_counter() > deadline:
            raise Unsuited(f"no answer within its {seconds:.3g} s")

    return checked


def solve_by_antichains(
    game: SurveillanceGame,
    spec: Spec,
    check: Callable[[], None],
    seconds: float | None = None,
    progress: Callable[[int], None] | None = None,
) -> tuple[Solution, Strategy | ConcreteCounterexample | None]:
    """Decide ``spec`` on the belief-set game by antichains, with its proof.

    The proof is the agent's strategy when realizable, the target's counterexample when
    not and the spec has no assumptions (:func:`counterexample_from`), else None.
    Raises :class:`Unsuited` when a family grows past :data:`MAX_ELEMENTS` maximal
    beliefs or the solve takes more than ``seconds`` (the caller then solves the
    explicit game), and whatever ``check`` raises. ``progress`` is told the engine's
    work now and then (:attr:`BeliefFamilies.work`).
    """
    solver = AntichainSolver(game, spec, within_seconds(check, seconds), progress)
    solution = solver.solve()
    if solution.realizable:
        return solution, strategy_from(solution, solver)
    if spec.assumptions:
        return solution, None
    return solution, counterexample_from(solution, solver)
