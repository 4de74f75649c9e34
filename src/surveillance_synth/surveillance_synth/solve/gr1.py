"""GR(1) games on explicit graphs: attractors, winning regions and strategies.

The agent wins a play iff ``(∧_i GF A_i) -> (∧_j GF G_j)``; safety guarantees are folded
in by making violating states absorbing, outside every G_j and inside every A_i (see
:func:`surveillance_synth.solve.solved_game.solve_abstract_game`). The agent's winning region
is the fixpoint of Piterman, Pnueli and Sa'ar (as in slugs):

    Z = νZ. ∧_j μY. ∨_i νX. (G_j ∧ CPre_a(Z)) ∨ CPre_a(Y) ∨ (¬A_i ∧ CPre_a(X))

and the target's is its negation,

    Z' = μZ'. ∨_j νY'. ∧_i μX'. (¬G_j ∨ CPre_t(Z')) ∧ CPre_t(Y') ∧ (A_i ∨ CPre_t(X')),

computed independently so that each is a check on the other. Every μ-step that is an
attractor runs in time linear in the edges (frontier propagation with successor
counters); sets are numpy boolean arrays over the nodes.

Strategies: the agent's uses one counter of memory (the guarantee it pursues), the
target's one counter (the assumption it pursues); for the target every winning move is
kept, so that a counterexample can pick, among them, one a concrete target can make.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from surveillance_synth import kernels
from surveillance_synth.kernels import constants
from surveillance_synth.model.arrays import Index, Ints, Mask

log = logging.getLogger(__name__)

NONE = -1

#: Called between attractors; it may raise to stop a long solve (see
#: :mod:`surveillance_synth.refinement.budget`).
StopCheck = Callable[[], None]


def _first_occurrences(values: Ints) -> tuple[Ints, Ints]:
    """The distinct values (sorted) and the index of each one's first occurrence."""
    if values.size < 2:
        return values, np.arange(values.size, dtype=np.int64)
    order = np.argsort(values, kind="stable")
    ordered = values[order]
    first = np.empty(ordered.size, dtype=bool)
    first[0] = True
    np.not_equal(ordered[1:], ordered[:-1], out=first[1:])
    return ordered[first], order[first]


class GameGraph:
    """A two-player game graph in CSR form; every node has at least one successor."""

    def __init__(
        self,
        agent_owned: Mask,
        succ_ptr: Ints,
        succ_idx: Index,
        compiled: bool | None = None,
    ) -> None:
        """The graph; ``compiled`` picks the compiled loops or numpy (None: by size)."""
        self.n = int(agent_owned.shape[0])
        self.agent_owned = agent_owned
        self.succ_ptr = succ_ptr
        self.succ_idx = succ_idx
        self.outdeg = np.diff(succ_ptr)
        if self.n and int(self.outdeg.min()) < 1:
            raise ValueError("every node of a game graph needs a successor")
        large = int(succ_idx.shape[0]) >= constants.MIN_EDGES
        self._k = kernels.load() if (large if compiled is None else compiled) else None
        if compiled and self._k is None:
            raise RuntimeError("the compiled loops need numba, which is not installed")
        if self._k is not None:
            self.pred_ptr, self.pred_idx = self._k["predecessors"](succ_ptr, succ_idx, self.n)
            return
        src = np.repeat(np.arange(self.n, dtype=np.int64), self.outdeg)
        order = np.argsort(succ_idx, kind="stable")
        self.pred_idx = src[order]
        counts = np.bincount(succ_idx, minlength=self.n)
        self.pred_ptr = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)

    @property
    def compiled(self) -> bool:
        """Whether this graph runs the compiled loops."""
        return self._k is not None

    @property
    def n_edges(self) -> int:
        """Number of edges."""
        return int(self.succ_idx.shape[0])

    def successors(self, v: int) -> Index:
        """The successors of node ``v``."""
        return self.succ_idx[self.succ_ptr[v] : self.succ_ptr[v + 1]]

    def _gather(self, ptr: Ints, idx: Index, nodes: Ints) -> tuple[Ints, Ints]:
        starts = ptr[nodes]
        lens = ptr[nodes + 1] - starts
        total = int(lens.sum())
        offs = np.repeat(starts - (np.cumsum(lens) - lens), lens)
        return idx[np.arange(total, dtype=np.int64) + offs], np.repeat(nodes, lens)

    def cpre(self, agent: bool, s: Mask) -> Mask:
        """CPre of player ``agent`` (True) or target (False): the nodes it forces into ``s``."""
        if self.n == 0:
            return s.copy()
        if self._k is not None:
            owned = self.agent_owned if agent else ~self.agent_owned
            out: Mask = self._k["cpre"](self.succ_ptr, self.succ_idx, owned, s)
            return out
        vals = s[self.succ_idx]
        some = np.logical_or.reduceat(vals, self.succ_ptr[:-1])
        every = np.logical_and.reduceat(vals, self.succ_ptr[:-1])
        if agent:
            return np.where(self.agent_owned, some, every)
        return np.where(self.agent_owned, every, some)

    def first_successor_among(self, nodes: Ints, s: Mask) -> Ints:
        """For each of ``nodes``, its first successor in ``s`` (or -1); cost: their edges."""
        if self._k is not None:
            first: Ints = self._k["first_among"](self.succ_ptr, self.succ_idx, nodes, s)
            return first
        succ, _ = self._gather(self.succ_ptr, self.succ_idx, nodes)
        hit = s[succ]
        out = np.full(nodes.size, NONE, dtype=np.int64)
        if hit.any():
            rank = np.repeat(np.arange(nodes.size, dtype=np.int64), self.outdeg[nodes])
            rows, first = _first_occurrences(rank[hit])
            out[rows] = succ[hit][first]
        return out

    def attractor(self, agent: bool, target: Mask, within: Mask | None = None) -> tuple[Mask, Ints]:
        """μX. target ∨ (within ∧ CPre_player(X)), with the step at which each node joined.

        Returns ``(set, rank)``: ``rank`` is 0 on ``target``, the step at which a node
        joined otherwise (-1 outside). Linear in the edges: each level gathers the
        frontier's predecessors once and removes duplicates without sorting.
        """
        allowed = np.ones(self.n, dtype=bool) if within is None else within
        theirs = ~self.agent_owned if agent else self.agent_owned
        if self._k is not None:
            found: tuple[Mask, Ints] = self._k["attractor"](
                self.pred_ptr, self.pred_idx, self.outdeg, theirs, target, allowed
            )
            return found
        inset = target.copy()
        rank = np.where(target, 0, NONE).astype(np.int64)
        count = self.outdeg.copy()
        slot = np.empty(self.n, dtype=np.int64)
        frontier = np.flatnonzero(target)
        r = 0
        while frontier.size:
            r += 1
            preds = self._gather(self.pred_ptr, self.pred_idx, frontier)[0]
            preds = preds[~inset[preds] & allowed[preds]]
            other = theirs[preds]
            if other.any():
                o_nodes = preds[other]
                np.subtract.at(count, o_nodes, 1)
                other[other] = count[o_nodes] > 0
                preds = preds[~other]
            # One entry per node: the entry whose index survives in ``slot``.
            at = np.arange(preds.size, dtype=np.int64)
            slot[preds] = at
            new = preds[slot[preds] == at]
            inset[new] = True
            rank[new] = r
            frontier = new
        return inset, rank

    def attractor_strategy(self, agent: bool, rank: Ints) -> Ints:
        """The player's attractor strategy for the ranks :meth:`attractor` returned.

        At each node of the player with ``rank > 0``, its first successor of smaller
        rank; -1 elsewhere.
        """
        mine = self.agent_owned if agent else ~self.agent_owned
        if self._k is not None:
            down: Ints = self._k["attractor_strategy"](self.succ_ptr, self.succ_idx, mine, rank)
            return down
        nodes = np.flatnonzero((rank > 0) & mine)
        out = np.full(self.n, NONE, dtype=np.int64)
        if nodes.size:
            succ, src = self._gather(self.succ_ptr, self.succ_idx, nodes)
            down = rank[succ]
            hit = (down != NONE) & (down < rank[src])
            rows, first = _first_occurrences(src[hit])
            out[rows] = succ[hit][first]
        return out


@dataclass
class AgentSolution:
    """The agent's winning region Z and a strategy with memory ``j`` (guarantee index).

    In mode ``j`` at a target node in ``base[j]`` (G_j holds and the agent can keep the
    play in Z) the mode advances to ``j+1``; at an agent node ``v`` the agent moves to
    ``choice[j][v]``. ``complete`` is False when the fixpoint was stopped early
    (see :func:`solve_agent`'s ``watch``).
    """

    winning: Mask
    base: list[Mask]
    choice: list[Ints]
    complete: bool


UNWON = np.iinfo(np.int64).max


@dataclass
class TargetSolution:
    """The target's winning region and every move its winning strategy may make.

    Nodes are won region by region: ``region[v]`` numbers them in the order they were
    won (UNWON outside). A region is either an attractor step (``attr_rank`` orders it)
    or a set Y' for guarantee ``region_j`` in which the target keeps away from G_j and
    visits every A_i in turn (``pursue_rank[i]`` orders the approach to A_i). Along any
    play where the target takes one of :meth:`moves`, the region never increases and
    finally settles in some Y' region, where the target wins. Memory ``i`` is the
    assumption the target pursues. ``complete`` is False when the sweep stopped at a
    watched node (see :func:`solve_target`).
    """

    graph: GameGraph
    winning: Mask
    region: Ints
    attracted: Mask
    attr_rank: Ints
    region_j: Ints
    pursue_rank: list[Ints]
    guarantees: list[Mask]
    assumptions: list[Mask]
    complete: bool

    def _advance(self, u: int, i: int) -> int:
        """Memory after target node ``u``: move past the assumptions ``u`` satisfies."""
        n_a = len(self.assumptions)
        for _ in range(n_a):
            if not self.assumptions[i][u]:
                break
            i = (i + 1) % n_a
        return i

    def moves(self, u: int, i: int) -> list[tuple[int, int]]:
        """The target's winning moves at target node ``u`` with memory ``i``, best first.

        Each is ``(successor, new memory)``: moves into an earlier region first, then
        moves that progress inside ``u``'s own region.
        """
        if not self.winning[u]:
            raise ValueError(f"node {u} is not won by the target")
        succ = self.graph.successors(u)
        here = self.region[u]
        down = [(int(w), i) for w in succ if self.region[w] < here]
        if self.attracted[u]:
            rank = self.attr_rank
            return down + [
                (int(w), i) for w in succ if self.region[w] == here and rank[w] < rank[u]
            ]
        if self.guarantees[int(self.region_j[u])][u]:
            return down
        i2 = self._advance(u, i)
        rank = self.pursue_rank[i2]
        same = [
            (int(w), i2)
            for w in succ
            if self.region[w] == here and (rank[u] == 0 or rank[w] < rank[u])
        ]
        return down + same

    def move(self, u: int, i: int) -> tuple[int, int]:
        """The first of :meth:`moves`."""
        return self.moves(u, i)[0]


def solve_agent(
    g: GameGraph,
    guarantees: list[Mask],
    assumptions: list[Mask],
    watch: int | None = None,
    check: StopCheck | None = None,
) -> AgentSolution:
    """The agent's GR(1) winning region and strategy (ν Z, μ Y, ν X fixpoint).

    Z only shrinks, so once node ``watch`` has left it the agent has lost there: with
    ``watch`` given the iteration stops at that point and the result is an
    over-approximation of the region, good only for that answer (``complete`` False).
    """
    if not guarantees or not assumptions:
        raise ValueError("pass [all nodes] for an empty list of guarantees or assumptions")
    trivial = len(assumptions) == 1 and bool(assumptions[0].all())
    z = np.ones(g.n, dtype=bool)
    iterations = 0
    while True:
        iterations += 1
        cz = g.cpre(True, z)
        z_new = z.copy()
        bases: list[Mask] = []
        choices: list[Ints] = []
        for gj in guarantees:
            if check is not None:
                check()
            base = gj & cz
            if trivial:
                y, rank = g.attractor(True, base)
                choice = g.attractor_strategy(True, rank)
            else:
                y, choice = _agent_y(g, base, assumptions, check)
            bases.append(base)
            choices.append(choice)
            z_new &= y
            if watch is not None and not z_new[watch]:
                log.debug("agent fixpoint: node %d lost after %d iterations", watch, iterations)
                return AgentSolution(winning=z_new, base=bases, choice=choices, complete=False)
        if np.array_equal(z_new, z):
            break
        z = z_new
    log.debug("agent fixpoint: %d outer iterations, %d winning nodes", iterations, int(z.sum()))
    return AgentSolution(winning=z, base=bases, choice=choices, complete=True)


def solve_safety(g: GameGraph, unsafe: Mask) -> AgentSolution:
    """The agent's winning region when the spec is safety only (one attractor).

    With violating nodes absorbing, the GR(1) fixpoint for the single guarantee "every
    safe target node" is the complement of the target's attractor to ``unsafe``; the
    agent's strategy takes, at each of its nodes, the first successor that stays in it.
    """
    lost = g.attractor(False, unsafe)[0]
    winning = ~lost
    choice = np.full(g.n, NONE, dtype=np.int64)
    mine = np.flatnonzero(winning & g.agent_owned)
    choice[mine] = g.first_successor_among(mine, winning)
    return AgentSolution(
        winning=winning, base=[winning & ~g.agent_owned], choice=[choice], complete=True
    )


def _agent_y(
    g: GameGraph, base: Mask, assumptions: list[Mask], check: StopCheck | None
) -> tuple[Mask, Ints]:
    """μY. ∨_i νX. base ∨ CPre_a(Y) ∨ (¬A_i ∧ CPre_a(X)), with the agent's choices."""
    y = np.zeros(g.n, dtype=bool)
    choice = np.full(g.n, NONE, dtype=np.int64)
    while True:
        if check is not None:
            check()
        t = base | g.cpre(True, y)
        xs = []
        for a_i in assumptions:
            # νX. T ∨ (¬A_i ∧ CPre_a(X)) is the complement of the target's attractor to
            # A_i avoiding T.
            w = g.attractor(False, ~t & a_i, within=~t)[0]
            xs.append(~w)
        y_new = np.logical_or.reduce(xs)
        new = y_new & ~y
        if not new.any():
            return y, choice
        rest = np.flatnonzero(new & g.agent_owned)
        for target_set in (y, *xs):
            if not rest.size:
                break
            picked = g.first_successor_among(rest, target_set)
            ok = picked != NONE
            choice[rest[ok]] = picked[ok]
            rest = rest[~ok]
        y = y_new


def solve_target(
    g: GameGraph,
    guarantees: list[Mask],
    assumptions: list[Mask],
    watch: int | None = None,
    check: StopCheck | None = None,
) -> TargetSolution:
    """The target's winning region and strategy (μ Z', ν Y', μ X' fixpoint).

    Regions are won in order (level k, guarantee j), each one's Y' computed with every
    earlier region counted in Z' (a Gauss-Seidel sweep of the μ-iteration, same least
    fixpoint), and after each level the target's attractor of all that is won. With
    ``watch`` given the sweep stops as soon as that node is won: the regions won so far
    are closed under the moves (the target's winning moves and all the agent's lead to
    earlier or equal regions), so the strategy from ``watch`` is complete; ``winning``
    is then an under-approximation elsewhere (``complete`` False).
    """
    trivial = len(assumptions) == 1 and bool(assumptions[0].all())
    won = np.zeros(g.n, dtype=bool)
    region = np.full(g.n, UNWON, dtype=np.int64)
    attracted = np.zeros(g.n, dtype=bool)
    attr_rank = np.full(g.n, NONE, dtype=np.int64)
    region_j = np.full(g.n, NONE, dtype=np.int64)
    pursue_rank = [np.full(g.n, NONE, dtype=np.int64) for _ in assumptions]
    count = k = 0  # regions won, levels swept

    def done() -> bool:
        return watch is not None and bool(won[watch])

    while not done():
        k += 1
        before = int(won.sum())
        for j, gj in enumerate(guarantees):
            if check is not None:
                check()
            base = ~gj | g.cpre(False, won)
            if trivial:
                # νY'. base ∧ CPre_t(Y') is the complement of the agent's attractor to
                # ¬base, and μX'. true ∨ ... is all of it (rank 0).
                y = ~g.attractor(True, ~base)[0]
                ranks = [np.where(y, 0, NONE).astype(np.int64)]
            else:
                y, ranks = _target_y(g, base, assumptions, check)
            fresh = y & ~won
            if not fresh.any():
                continue
            region[fresh] = count
            count += 1
            region_j[fresh] = j
            for i, rank in enumerate(ranks):
                pursue_rank[i][fresh] = rank[fresh]
            won |= fresh
            if done():
                break
        if done():
            break
        closure, rank = g.attractor(False, won)
        fresh = closure & ~won
        if fresh.any():
            region[fresh] = count
            count += 1
            attracted |= fresh
            attr_rank[fresh] = rank[fresh]
            won = closure
        if int(won.sum()) == before:
            break
    log.debug("target fixpoint: %d levels, %d regions, %d winning nodes", k, count, int(won.sum()))
    return TargetSolution(
        graph=g,
        winning=won,
        region=region,
        attracted=attracted,
        attr_rank=attr_rank,
        region_j=region_j,
        pursue_rank=pursue_rank,
        guarantees=guarantees,
        assumptions=assumptions,
        complete=watch is None or not bool(won[watch]),
    )


def _target_y(
    g: GameGraph, base: Mask, assumptions: list[Mask], check: StopCheck | None
) -> tuple[Mask, list[Ints]]:
    """νY'. ∧_i μX'. base ∧ CPre_t(Y') ∧ (A_i ∨ CPre_t(X')), with the target's ranks.

    ``ranks[i]`` are the ranks of the μX' for A_i: the target's approach to A_i inside
    Y' (:attr:`TargetSolution.pursue_rank`).
    """
    y = np.ones(g.n, dtype=bool)
    while True:
        if check is not None:
            check()
        r = base & g.cpre(False, y)
        attrs = [g.attractor(False, r & a_i, within=r) for a_i in assumptions]
        y_new = np.logical_and.reduce([inside for inside, _ in attrs])
        if np.array_equal(y_new, y):
            return y, [rank for _, rank in attrs]
        y = y_new
