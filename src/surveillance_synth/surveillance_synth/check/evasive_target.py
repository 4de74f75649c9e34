"""The target's evasive play: a lower bound on K* from a cheap counterexample (Section II-B).

The least K (:mod:`surveillance_synth.check.kstar`) needs, for its lower end, the target's
winning strategy in the belief-set game at ``K - 1``. On a real map the whole game is far
too large for that, yet a simple target strategy already wins against every agent for a
large K: the *evasive* target stays out of sight whenever it can (from ``(a, B)`` it
takes ``B' = post(B) \\ vis(a)`` when that is not empty, and shows itself at the
lowest location of ``post(B) ∩ vis(a)`` otherwise). With the target's choice fixed, the
belief game is a one-player game of the agent, explored breadth-first from the initial
state on the *concrete* beliefs (Python-int bitsets): every belief of it is a belief of
G_belief, nothing is abstracted.

Its value is a bottleneck: the target wins ``G p_K`` from ``s`` iff ``s`` violates
``p_K`` (more than K cells out of sight) or ``s`` was expanded and every agent move leads
to a state where it wins (the target's attractor, a least fixpoint, so its states are
ranked and the strategy it gives is acyclic). The largest such K over the explored part,
plus one, is a lower bound of K*: every agent play meets a state with that many cells out
of sight. States whose count already exceeds the bound found are leaves and are not
expanded until the bound reaches them, so the search spends its time where the agent
might still escape.

The bound is a claim only with its proof: :func:`evasive_counterexample` gives the
target's strategy as a :class:`ConcreteCounterexample` (every node an exact belief state,
every agent move answered, every leaf a violation), and kstar checks it with
:func:`~surveillance_synth.check.verify.verify_counterexample` before it moves
``k_lower``.
"""

from __future__ import annotations

import heapq
import logging
from collections.abc import Callable
from dataclasses import dataclass, field

from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.errors import LimitReached
from surveillance_synth.model.belief import BeliefModel
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.refinement.budget import peak_memory
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.refinement.loop import Result, Round

log = logging.getLogger(__name__)

#: Most nodes of a counterexample kstar checks (its check holds every belief as a set).
MAX_PROOF_NODES = 200_000
#: Bits of a belief handled by one lookup of the chunked ``post`` (:class:`_Post`).
CHUNK = 8


class _Post:
    """succ_t(B) by table lookups: one table of 2**CHUNK unions per CHUNK locations."""

    def __init__(self, game: SurveillanceGame) -> None:
        masks = game.post_masks()
        self.tables: list[list[int]] = []
        for base in range(0, game.n_target, CHUNK):
            table = [0] * (1 << CHUNK)
            for bits in range(1, 1 << CHUNK):
                low = bits & -bits
                t = base + low.bit_length() - 1
                table[bits] = table[bits ^ low] | (masks[t] if t < game.n_target else 0)
            self.tables.append(table)
        self.width = (game.n_target + 7) // 8

    def __call__(self, belief: int) -> int:
        out = 0
        tables = self.tables
        for j, byte in enumerate(belief.to_bytes(self.width, "little")):
            if byte:
                out |= tables[j][byte]
        return out


@dataclass
class EvasionGraph:
    """The explored part of G_belief under the evasive target (module docstring).

    State ``i`` is ``(agent[i], belief[i])`` with ``count[i]`` cells out of sight; an
    expanded state has the target's observation (None: unseen) and one successor per
    agent move, in ``game.agent_moves`` order.
    """

    agent: list[int] = field(default_factory=list)
    belief: list[int] = field(default_factory=list)
    count: list[int] = field(default_factory=list)
    observation: list[int | None] = field(default_factory=list)
    succ: list[list[int] | None] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.agent)

    def values(self) -> list[int]:
        """Per state, the largest count the target forces on every agent play from it.

        A bottleneck fixpoint: the value of a leaf (not expanded) is its count; of an
        expanded state ``max(count, min over successors)``, states finalized in
        decreasing order of value (so a state is final only after all its successors).
        """
        n = len(self)
        preds: list[list[int]] = [[] for _ in range(n)]
        waiting = [0] * n
        for i, succ in enumerate(self.succ):
            if succ is not None:
                waiting[i] = len(succ)
                for j in succ:
                    preds[j].append(i)
        value = [-1] * n
        heap = [(-c, i) for i, c in enumerate(self.count)]
        heapq.heapify(heap)
        while heap:
            neg, i = heapq.heappop(heap)
            if value[i] >= 0:
                continue
            value[i] = -neg
            for p in preds[i]:
                waiting[p] -= 1
                if waiting[p] == 0 and value[p] < 0:
                    heapq.heappush(heap, (neg, p))
        return value


@dataclass
class Evasion:
    """The lower bound found: K* >= ``bound``, and the graph that proves it."""

    bound: int
    graph: EvasionGraph
    depth: int
    limit: str | None = None


def explore(
    game: SurveillanceGame,
    *,
    check: Callable[[int], None] | None = None,
    max_states: int = 2_000_000,
    root: tuple[int, int] | None = None,
) -> Evasion:
    """Explore G_belief (Section II-B) under the evasive target while time and states last.

    ``check(states)`` is called every so many states and raises to stop the search (a
    :class:`~surveillance_synth.refinement.budget.Budget`'s check); the search also ends
    when ``max_states`` are explored or no state below the bound is left to expand. The
    bound of what was explored comes back in every case (``limit`` says why it ended).
    ``root`` is the belief state ``(a, B)`` to start from (default the initial state).
    """
    search = _Search(game)
    search.add(*(root or (game.agent_initial, 1 << game.target_initial)))
    limit = None
    try:
        limit = search.run(check, max_states)
    except LimitReached as exc:  # a budget's limit: the bound so far still stands
        limit = str(exc)
    graph = search.graph
    value = graph.values()[0]
    log.info(
        "evasive target: K* >= %d after %d belief states, depth %d", value, len(graph), search.depth
    )
    return Evasion(value, graph, search.depth, limit)


class _Search:
    """The breadth-first search of :func:`explore`, layer by layer."""

    def __init__(self, game: SurveillanceGame) -> None:
        self.game = game
        self.model = BeliefModel(game)
        self.post = _Post(game)
        self.graph = EvasionGraph()
        self.index: dict[tuple[int, int], int] = {}
        self.depth = 0

    def add(self, a: int, belief: int) -> int:
        """The state ``(a, belief)``, numbered when new."""
        graph = self.graph
        key = (a, belief)
        i = self.index.get(key)
        if i is None:
            i = self.index[key] = len(graph)
            graph.agent.append(a)
            graph.belief.append(belief)
            graph.count.append(self.model.unknown(a, belief))
            graph.observation.append(None)
            graph.succ.append(None)
        return i

    def run(self, check: Callable[[int], None] | None, max_states: int) -> str | None:
        """Expand layer after layer; why it stopped (None: nothing below the bound left).

        A state above the bound is parked (a leaf) until the bound reaches it; the bound
        is found again whenever the graph grew by an eighth, and when a layer runs dry.
        """
        graph = self.graph
        bound, valued = graph.count[0], len(graph)
        layer, parked = [0], []
        while layer:
            fresh: list[int] = []
            for n, i in enumerate(layer):
                if graph.count[i] > bound:
                    parked.append(i)
                    continue
                fresh.extend(self.expand(i))
                if len(graph) >= max_states:
                    return f"the evasive target's game reached {max_states} belief states"
                if check is not None and n % 256 == 0:
                    check(len(graph))
            self.depth += 1
            if not fresh or len(graph) >= valued + valued // 8:
                bound, valued = max(bound, graph.values()[0]), len(graph)
            layer = fresh + [i for i in parked if graph.count[i] <= bound]
            parked = [i for i in parked if graph.count[i] > bound]
        return None

    def expand(self, i: int) -> range:
        """The evasive target's move from state ``i``, then every agent move; new states."""
        graph = self.graph
        a, belief = graph.agent[i], graph.belief[i]
        reach = self.post(belief)
        after = reach & self.model.hidden[a]
        seen: int | None = None
        if not after:  # in sight everywhere it can go: shown at the lowest location
            after = reach & -reach
            seen = after.bit_length() - 1
        graph.observation[i] = seen
        before = len(graph)
        graph.succ[i] = [self.add(a2, after) for a2 in self.game.agent_moves[a]]
        return range(before, len(graph))


def evasive_counterexample(
    game: SurveillanceGame, evasion: Evasion, bound: int | None = None
) -> ConcreteCounterexample:
    """The target's strategy proving K* >= ``bound``: it wins ``G p_{bound-1}`` (II-C).

    ``bound`` is at most ``evasion.bound`` (its default). Nodes are the states of value
    at least the bound reachable from the initial state through states below it; a
    state whose count reaches the bound is a violating leaf. Successors are finalized
    before their state (:meth:`EvasionGraph.values`), so the graph is acyclic, as a
    safety counterexample must be.
    """
    graph = evasion.graph
    bound = evasion.bound if bound is None else bound
    assert bound <= evasion.bound
    value = graph.values()
    cex = ConcreteCounterexample(target_initial=game.target_initial)
    node: dict[int, int] = {}
    order = [0]
    node[0] = 0
    head = 0
    while head < len(order):  # number the nodes breadth-first
        i = order[head]
        head += 1
        succ = graph.succ[i]
        if graph.count[i] >= bound or succ is None:
            continue
        for j in succ:
            if j not in node:
                node[j] = len(order)
                order.append(j)
    for i in order:
        succ = graph.succ[i]
        if graph.count[i] >= bound or succ is None:
            assert graph.count[i] >= bound, "a leaf below the bound"
            cex.add(graph.agent[i], graph.belief[i], violates=True)
            continue
        assert all(value[j] >= bound for j in succ)
        nxt = {graph.agent[j]: node[j] for j in succ}
        cex.add(graph.agent[i], graph.belief[i], graph.observation[i], nxt)
    return cex


def evasive_result(
    game: SurveillanceGame,
    evasion: Evasion,
    partition: Partition | None = None,
    max_nodes: int = MAX_PROOF_NODES,
) -> tuple[int, Result]:
    """A proved bound and ``G p_{bound-1}``'s unrealizability as a :class:`Result` (II-C).

    The bound is ``evasion.bound``, or the largest below it whose counterexample
    (:func:`evasive_counterexample`) has at most ``max_nodes`` nodes (a smaller K's
    target wins sooner), so that its check stays cheap. One "round" (path ``evasion``):
    the explored states and edges, ``partition`` (the labels' default when None).
    """
    q = partition if partition is not None else Partition.respecting_labels(game)
    graph = evasion.graph
    edges = sum(len(s) for s in graph.succ if s is not None)
    rnd = Round(q, target_states=len(graph), agent_states=0, edges=edges, realizable=False)
    bound = evasion.bound
    cex = evasive_counterexample(game, evasion, bound)
    if len(cex) > max_nodes:
        bound, cex = _smaller_proof(game, evasion, max_nodes)
    result = Result(False, q, [rnd], counterexample=cex, path="evasion", peak_memory=peak_memory())
    return bound, result


def _smaller_proof(
    game: SurveillanceGame, evasion: Evasion, max_nodes: int
) -> tuple[int, ConcreteCounterexample]:
    """The largest bound below ``evasion.bound`` with a counterexample of few nodes.

    At most ``max_nodes``, found by bisection (the target wins a smaller K sooner); with
    that counterexample (bound 1, no proof kstar uses, when none is small enough).
    """
    lo, hi = 1, evasion.bound - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if len(evasive_counterexample(game, evasion, mid)) <= max_nodes:
            lo = mid
        else:
            hi = mid - 1
    return lo, evasive_counterexample(game, evasion, lo)


__all__ = ["Evasion", "EvasionGraph", "evasive_counterexample", "evasive_result", "explore"]
