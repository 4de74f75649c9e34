"""The antichains' answers: the agent's strategy and the target's counterexample (Section V).

A strategy is read off the fixpoint's layers with the classic GR(1) ranks. Its nodes
carry maximal beliefs (a node's belief covers the true one: CONTRACT §4 asks no more),
over the finest partition; they are few, since the antichains are.

When the agent loses a spec without assumptions, the target's counterexample is read
off the same fixpoint's iterations (:func:`counterexample_from`): at each state the
target makes one observation, so the graph is what one target strategy reaches under
every agent move, not the whole game.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from itertools import combinations, dropwhile
from math import comb
from typing import Any, TypeVar

import numpy as np

from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.errors import Unsuited
from surveillance_synth.model.belief import UNSEEN, observation_key
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.solve.antichains.families import Beliefs, Family
from surveillance_synth.solve.antichains.fixpoint import AntichainSolver, Solution
from surveillance_synth.solve.strategy import Strategy

_T = TypeVar("_T")

#: Nodes :func:`counterexample_from` may reach before the engine gives up (:class:`Unsuited`).
MAX_COUNTEREXAMPLE_NODES = 200_000
#: A node of the counterexample counts as this many sets handled
#: (:attr:`~.families.BeliefFamilies.work`; measured: about 5 000 nodes a second against
#: 400 000 sets on a 57-cell map).
COUNTEREXAMPLE_NODE_WORK = 80
#: Sets of one size tried at once for a node's least belief (:func:`_least_outside`).
PART_BATCH = 4096


class NotWinning(Unsuited):
    """A state the strategy reaches is in none of the families it must be in.

    Never so on the greatest fixpoint; on an iteration of ``νZ`` before it
    (:meth:`~.fixpoint.AntichainSolver.solve`'s ``certify``) it means that iteration
    proves nothing yet. Were it raised on the fixpoint, the race would go on without the
    antichains (an :class:`Unsuited`), not take a strategy that may lose.
    """


def _first(items: Iterable[_T]) -> _T:
    """The first of ``items`` (:class:`NotWinning` if there is none)."""
    for item in items:
        return item
    raise NotWinning


def strategy_from(solution: Solution, solver: AntichainSolver) -> Strategy:
    """A finite-state controller from the fixpoint's layers (the GR(1) ranks, Section V).

    Memory is the guarantee pursued. At ``(a, M, j)``: with ``M`` in guarantee ``j``'s
    goal, move into ``Z`` and pursue ``j + 1``; else at ``M``'s least rank ``r``, move
    into ``Y^{r-1}`` when possible, else stay in the first ``X^r_i`` holding ``M`` (where
    assumption ``i`` fails). Each "not seen" belief is raised to a maximal belief of the
    family moved into, so the nodes are the antichains' elements.

    ``solution`` may also be an iteration ``Z^{k+1}`` of ``νZ`` before the fixpoint, with
    the goals and layers computed from ``Z^k``: the goals then move into ``Z^{k+1}``
    (``Z^{k+1}`` is within every guarantee's ``Y``, where the ranks are), and if every
    state reached has such moves the strategy wins (the GR(1) argument with ``Z^{k+1}``
    for ``νZ``); else :class:`NotWinning`.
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
            move = _first(b for b in game.agent_moves[a] if solver.ops.covers(into[b], after))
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
    cells = []
    while belief:
        low = belief & -belief
        cells.append(low.bit_length() - 1)
        belief ^= low
    return tuple(cells)


def _aim(
    solution: Solution, solver: AntichainSolver, a: int, belief: int, j: int
) -> tuple[Family, int]:
    """The family the agent moves into from ``(a, belief)`` pursuing guarantee ``j``.

    And the guarantee it pursues next.
    """
    covers = solver.ops.covers
    if covers(solution.goals[j][a], belief):
        return solution.z, (j + 1) % len(solver.guarantees)
    layers = solution.layers[j]
    r = _first(r for r, step in enumerate(layers) if covers(step.y[a], belief))
    if covers(layers[r].closer[a], belief):
        return layers[r - 1].y, j
    return _first(x for x in layers[r].xs if covers(x[a], belief)), j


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
    preferred (a sighting keeps the graph small), and each successor's belief cut down
    to a smallest part still outside the family it must stay out of, or outside ``Z^0``
    if it is (a leaf stays a leaf) (:func:`_least_outside`;
    ``verify_counterexample`` checks a node's belief is within the true one). Raises
    :class:`Unsuited` past ``limit`` nodes.
    """
    if solver.spec.assumptions:
        raise ValueError("counterexample_from reads specs without assumptions")
    game, levels = solver.game, solution.levels
    covers = _CellIndex(game.n_target)
    cex = ConcreteCounterexample(target_initial=game.target_initial)
    index: dict[tuple[int, int], int] = {}
    todo: deque[tuple[int, int]] = deque()

    def node(a: int, belief: int, violates: bool) -> int:
        key = (a, belief)
        if key not in index:
            if len(index) >= limit:
                raise Unsuited(f"the target's counterexample outgrew {limit} nodes")
            index[key] = cex.add(a, belief, violates=violates)
            if not violates:
                todo.append(key)
        return index[key]

    known: dict[tuple[int, int, int], int] = {}  # (a, id of what a avoids, belief) -> node

    def successor(a: int, away: Family, belief: int) -> int:
        # a leaf (outside Z^0: a play's end) stays a leaf; else it stays outside what it
        # must avoid (and inside Z^0, which is downward closed)
        key = (a, id(away[a]), belief)  # the families live as long as the solution
        if key not in known:
            leaf = not covers(levels[0][0][a], belief)
            # a part already in the graph, where one of the least size will do: the graph
            # closes sooner (city 15x15 #1 GF p1: 12 930 nodes, 67 217 with the first part)
            part = _least_outside(
                covers, levels[0][0][a] if leaf else away[a], belief, lambda p: (a, p) in index
            )
            known[key] = node(a, part, leaf)
        return known[key]

    first = 1 << game.target_initial
    cex.initial = node(
        game.agent_initial, first, not covers(levels[0][0][game.agent_initial], first)
    )
    expanded = 0
    while todo:
        a, belief = key = todo.popleft()
        solver.ops.work += COUNTEREXAMPLE_NODE_WORK * solver.ops.width
        solver.ops.operations += 1  # a node costs about what an operation on families does
        expanded += 1
        if expanded % 64 == 0:
            solver.ops.check()
        away, obs, after = _target_move(solver, levels, covers, a, belief)
        d = index[key]
        cex.observations[d] = None if obs == UNSEEN else obs
        cex.next[d] = {a2: successor(a2, away, after) for a2 in game.agent_moves[a]}
    return cex


def _target_move(
    solver: AntichainSolver,
    levels: list[tuple[Family, list[Family]]],
    covers: _CellIndex,
    a: int,
    belief: int,
) -> tuple[Family, int, int]:
    """What the target does at ``(a, belief)`` (:func:`counterexample_from`).

    The family every agent move must then stay out of (``Z^k`` where guarantee ``j``'s
    atom holds, else ``Y_j(Z^k)``), and the observation made with the belief it leaves.
    """
    game, model = solver.game, solver.ops.model
    z, ys = _level(levels, covers, a, belief)
    j = next(i for i, y in enumerate(ys) if not covers(y[a], belief))
    atom = solver.guarantees[j]
    away = z if atom is None or model.holds(atom, a, belief) else ys[j]
    obs, after = next(
        (o, b)
        for o, b in sorted(model.observations(a, belief), key=_smallest_first)
        if not any(covers(away[a2], b) for a2 in game.agent_moves[a])
    )
    return away, obs, after


def _level(
    levels: list[tuple[Family, list[Family]]], covers: _CellIndex, a: int, belief: int
) -> tuple[Family, list[Family]]:
    """The last ``(Z^k, Y(Z^k))`` whose ``Z^k`` holds ``(a, belief)`` (it is in ``Z^0``).

    The ``Z^k`` only shrink, so a binary search.
    """
    low, high = 0, len(levels) - 1  # covers(levels[low][0][a], belief) holds
    while low < high:
        mid = (low + high + 1) // 2
        if covers(levels[mid][0][a], belief):
            low = mid
        else:
            high = mid - 1
    return levels[low]


class _CellIndex:
    """Subset tests of small beliefs against a family, by the family's elements per cell.

    For each cell, the set of the family's elements holding it (an integer of one bit per
    element): a belief is under some element iff the sets of its cells meet. The
    counterexample's beliefs are a few cells, so a test is a few ``&`` of integers
    whatever the family's size; each family is indexed once (numpy), kept by identity
    (the families live as long as the solution).
    """

    def __init__(self, n_cells: int) -> None:
        self.nbytes = max(1, (n_cells + 7) // 8)
        self._index: dict[int, tuple[Beliefs, int, list[int]]] = {}

    def _cells_of(self, family: Beliefs) -> tuple[int, list[int]]:
        hit = self._index.get(id(family))
        if hit is not None and hit[0] is family:
            return hit[1], hit[2]
        every = (1 << len(family)) - 1
        data = b"".join(m.to_bytes(self.nbytes, "little") for m in family)
        bits = np.unpackbits(
            np.frombuffer(data, dtype=np.uint8).reshape(len(family), self.nbytes),
            axis=1, bitorder="little",
        )  # fmt: skip
        packed = np.packbits(bits.T, axis=1, bitorder="little")
        per_cell = [int.from_bytes(row.tobytes(), "little") for row in packed]
        self._index[id(family)] = (family, every, per_cell)
        return every, per_cell

    def __call__(self, family: Beliefs, belief: int) -> bool:
        """Whether ``belief`` is in the downward closure of ``family``."""
        if not family:
            return False
        meet, per_cell = self._cells_of(family)
        while belief and meet:
            low = belief & -belief
            meet &= per_cell[low.bit_length() - 1]
            belief ^= low
        return bool(meet)

    def cells_of(self, family: Beliefs) -> tuple[int, list[int]]:
        """All the family's elements (one bit each), and for each cell those holding it."""
        return self._cells_of(family)


def _least_outside(
    index: _CellIndex,
    family: Beliefs,
    belief: int,
    prefer: Callable[[int], bool] | None = None,
) -> int:
    """A smallest part of ``belief`` still outside the downward-closed ``family`` (at a).

    The target commits to being in that part: the agent's true belief holds it, and a
    part loses wherever the whole does (the belief-set game is monotone, Section II-B),
    so the nodes are the losing beliefs' least elements, not every belief the agent may
    hold. Parts of one cell, then two, ... are tried (the first outside, in the order of
    :func:`itertools.combinations`, or the first of that size that ``prefer`` takes: a
    node already in the graph) while there are at most :data:`PART_BATCH` of a size;
    then cells are dropped one by one, highest first.
    """
    cells = _cells(belief)
    if not family:
        return 1 << cells[0]
    every, per_cell = index.cells_of(family)
    rows = [per_cell[t] for t in cells]
    for size in range(1, len(cells)):
        if comb(len(cells), size) > PART_BATCH:
            break
        found = _first_disjoint(rows, size, 0, every)
        if found is not None:
            first = sum(1 << cells[i] for i in found)
            if prefer is None or prefer(first):
                return first
            return _preferred_part(rows, cells, found, every, prefer) or first
    else:
        return belief
    for t in reversed(cells):
        smaller = belief & ~(1 << t)
        if smaller and not index(family, smaller):
            belief = smaller
    return belief


def _preferred_part(
    rows: list[int],
    cells: tuple[int, ...],
    found: list[int],
    every: int,
    prefer: Callable[[int], bool],
) -> int:
    """The first part outside the family after ``found`` that ``prefer`` takes (0: none).

    Parts of ``found``'s size, in the order of :func:`itertools.combinations`: those
    before ``found`` are inside the family, and ``found`` itself was refused.
    """
    after = dropwhile(lambda c: list(c) != found, combinations(range(len(cells)), len(found)))
    next(after)  # found
    for combo in after:
        meet = every
        for i in combo:
            meet &= rows[i]
            if not meet:
                break
        if not meet:
            part = sum(1 << cells[i] for i in combo)
            if prefer(part):
                return part
    return 0


def _first_disjoint(rows: list[int], size: int, start: int, meet: int) -> list[int] | None:
    """The first ``size`` indices from ``start`` whose rows and ``meet`` share no bit."""
    for i in range(start, len(rows) - size + 1):
        inner = meet & rows[i]
        if size == 1:
            if not inner:
                return [i]
        elif inner:
            rest = _first_disjoint(rows, size - 1, i + 1, inner)
            if rest is not None:
                return [i, *rest]
        else:  # already outside with fewer cells: a smaller size found it first
            return [i, *range(i + 1, i + size)]
    return None
