"""An independent check of a strategy against the exact belief-set game (CONTRACT §3-4).

It shares nothing with the solver beyond parsing: beliefs are Python sets, the
product of the controller with G_belief is explored breadth-first from
``(initial node, {t_init})``, and Büchi conditions are checked on the strongly
connected components of the product (Kosaraju's algorithm). The first failure found
is reported precisely: a missing observation, an illegal move, a node belief that
does not cover the true belief, a safety violation with the play that reaches it,
or a Büchi violation with its cycle.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Hashable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import Atom, Spec
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.solve.strategy import Strategy

State = tuple[int, frozenset[int]]
Node = TypeVar("Node", bound=Hashable)


@dataclass
class Verdict:
    """The outcome of :func:`verify_strategy`; ``play`` and ``cycle`` show a failure."""

    ok: bool
    kind: str = "ok"
    message: str = "strategy is winning"
    play: list[dict[str, Any]] = field(default_factory=list)
    cycle: list[dict[str, Any]] = field(default_factory=list)
    states: int = 0

    def to_json(self) -> dict[str, Any]:
        """The verdict as a JSON object."""
        out: dict[str, Any] = {
            "ok": self.ok,
            "kind": self.kind,
            "message": self.message,
            "product_states": self.states,
        }
        if self.play:
            out["play"] = self.play
        if self.cycle:
            out["cycle"] = self.cycle
        return out


def _set(mask: int) -> frozenset[int]:
    return frozenset(t for t in range(mask.bit_length()) if mask >> t & 1)


class _Checker:
    def __init__(
        self,
        game: SurveillanceGame,
        strategy: Strategy,
        spec: Spec,
        place: Callable[[int], str] = str,
        target_place: Callable[[int], str] | None = None,
    ) -> None:
        self.game = game
        self.place = place
        self.target_place = target_place or place
        self.strategy = strategy
        self.spec = spec
        self.visible = [_set(v) for v in game.visible]
        self.moves = [frozenset(m) for m in game.target_moves]
        self.cell = list(game.target_cells or range(game.n_target))
        self.target_labels = {k: _set(v) for k, v in game.target_labels.items()}
        blocks = [frozenset(b) for b in strategy.partition.to_lists()]
        self.covers: list[frozenset[int]] = []
        for kind, value in strategy.beliefs:
            if kind == "at":
                self.covers.append(frozenset([int(value)]))
            else:
                self.covers.append(frozenset().union(*(blocks[q] for q in value)))

    def holds(self, atom: Atom, a: int, belief: frozenset[int]) -> bool:
        if atom.k is not None:  # distinct cells out of sight (CONTRACT §3)
            return len({self.cell[t] for t in belief - self.visible[a]}) <= atom.k
        assert atom.label is not None
        return (a in self.game.agent_labels[atom.label]) != atom.negated

    def outcomes(self, a: int, belief: frozenset[int]) -> list[tuple[str, frozenset[int]]]:
        """The target's observations from ``belief`` with the agent at ``a`` (Section II-B).

        Each with the true belief after it: seen at one cell, or unseen.
        """
        reach = frozenset().union(*(self.moves[t] for t in belief))
        outcomes = [(f"seen:{t}", frozenset([t])) for t in sorted(reach & self.visible[a])]
        hidden = reach - self.visible[a]
        if hidden:
            outcomes.append(("unseen", hidden))
        return outcomes

    def describe(self, state: State) -> dict[str, Any]:
        n, belief = state
        return {"node": n, "agent": self.strategy.agents[n], "belief": sorted(belief)}


class _Product:
    """The product of the controller with G_belief, explored breadth-first (Section II-B).

    States are ``(node, true belief)``; each state remembers the one it was first
    reached from, so every failure comes with the play that reaches it.
    """

    def __init__(self, ck: _Checker, start: State) -> None:
        self.ck = ck
        self.parent: dict[State, tuple[State, str] | None] = {start: None}
        self.edges: dict[State, list[State]] = {}
        self.order: list[State] = []
        self.queue = deque([start])

    def play_to(self, state: State, last: str | None = None) -> list[dict[str, Any]]:
        """The witness play from the initial state to ``state`` (then ``last`` observed)."""
        steps = []
        cur: State | None = state
        obs = last
        while cur is not None:
            step = self.ck.describe(cur)
            if obs is not None:
                step["observation"] = obs
            steps.append(step)
            link = self.parent[cur]
            cur, obs = (link[0], link[1]) if link is not None else (None, None)
        return steps[::-1]

    def explore(self) -> Verdict | None:
        """Every reachable state, checked; the first failure, or None when all pass."""
        while self.queue:
            state = self.queue.popleft()
            self.order.append(state)
            failure = self.check_state(state)
            if failure is None:
                failure = self.expand(state)
            if failure is not None:
                return failure
        return None

    def check_state(self, state: State) -> Verdict | None:
        """The node's belief covers the true belief, and every safety guarantee holds."""
        ck = self.ck
        n, belief = state
        a = ck.strategy.agents[n]
        if not belief <= ck.covers[n]:
            return Verdict(
                False,
                "belief",
                f"node {n} believes {sorted(ck.covers[n])} but the "
                f"target may be at {_places(ck.target_place, belief - ck.covers[n])}",
                self.play_to(state),
            )
        for atom in ck.spec.safety:
            if not ck.holds(atom, a, belief):
                return Verdict(
                    False,
                    "safety",
                    f"G {atom} violated at node {n} (agent {ck.place(a)}, belief "
                    f"{_places(ck.target_place, belief)})",
                    self.play_to(state),
                )
        return None

    def expand(self, state: State) -> Verdict | None:
        """The successors of ``state``: each observation answered by a legal move."""
        ck = self.ck
        strategy = ck.strategy
        n, belief = state
        a = strategy.agents[n]
        succ = []
        for key, after in ck.outcomes(a, belief):
            row = strategy.next[n]
            if key not in row:
                return Verdict(
                    False,
                    "observation",
                    f"node {n} has no entry for observation {key!r}",
                    self.play_to(state, key),
                )
            m = row[key]
            a2 = strategy.agents[m]
            if a2 not in ck.game.agent_moves[a]:
                return Verdict(
                    False,
                    "move",
                    f"node {n} -> {m} on {key!r} moves the agent {ck.place(a)} -> "
                    f"{ck.place(a2)}, not a legal move",
                    self.play_to(state, key),
                )
            nxt: State = (m, after)
            succ.append(nxt)
            if nxt not in self.parent:
                self.parent[nxt] = (state, key)
                self.queue.append(nxt)
        self.edges[state] = succ
        return None

    def buchi_failure(self) -> Verdict | None:
        """A reachable cycle that misses a Büchi guarantee yet meets every assumption."""
        ck, edges = self.ck, self.edges
        needs = [ck.target_labels[name] for name in ck.spec.assumptions]
        for j, atom in enumerate(ck.spec.buchi):
            missing = [s for s in self.order if not ck.holds(atom, ck.strategy.agents[s[0]], s[1])]
            for comp in _components(edges, missing):
                if len(comp) == 1 and comp[0] not in edges[comp[0]]:
                    continue
                if all(any(s[1] & lab for s in comp) for lab in needs):
                    cycle = _cycle_in(edges, set(comp), comp[0])
                    return Verdict(
                        False,
                        "buchi",
                        f"GF {atom} (guarantee {j}) never holds on a reachable cycle of "
                        f"{len(cycle)} states that meets every assumption",
                        self.play_to(comp[0]),
                        [ck.describe(s) for s in cycle],
                        len(self.order),
                    )
        return None


def verify_strategy(
    game: SurveillanceGame,
    strategy: Strategy,
    spec: Spec,
    place: Callable[[int], str] = str,
    target_place: Callable[[int], str] | None = None,
) -> Verdict:
    """Check ``strategy`` against every target behaviour in G_belief of ``game``.

    In steps: the initial node, then the product explored with the belief, safety,
    observation and move checks on every state, then the Büchi check on its cycles.
    ``place`` names a location in messages (a world's: its row, column and metres),
    ``target_place`` a target location (default ``place``; a world's names its cell and
    how many times the detector missed there).
    """
    spec.check_labels(game)
    ck = _Checker(game, strategy, spec, place, target_place)
    n0 = strategy.initial
    if strategy.agents[n0] != game.agent_initial or strategy.beliefs[n0] != (
        "at",
        game.target_initial,
    ):
        return Verdict(
            False,
            "initial",
            f"initial node {n0} is not (agent {game.agent_initial}, at {game.target_initial})",
        )
    product = _Product(ck, (n0, frozenset([game.target_initial])))
    failure = product.explore() or product.buchi_failure()
    return failure or Verdict(True, states=len(product.order))


def _places(place: Callable[[int], str], cells: Iterable[int]) -> str:
    """Locations named by ``place``, in order."""
    return "[" + ", ".join(place(c) for c in sorted(cells)) + "]"


def _components(edges: Mapping[Node, list[Node]], nodes: list[Node]) -> list[list[Node]]:
    """Kosaraju: SCCs of the subgraph induced by ``nodes``."""
    member = set(nodes)
    seen: set[Node] = set()
    finish: list[Node] = []
    for root in nodes:
        if root in seen:
            continue
        seen.add(root)
        stack = [(root, iter(edges[root]))]
        while stack:
            v, it = stack[-1]
            for w in it:
                if w in member and w not in seen:
                    seen.add(w)
                    stack.append((w, iter(edges[w])))
                    break
            else:
                stack.pop()
                finish.append(v)
    reverse: dict[Node, list[Node]] = {v: [] for v in nodes}
    for v in nodes:
        for w in edges[v]:
            if w in member:
                reverse[w].append(v)
    assigned: set[Node] = set()
    comps = []
    for root in reversed(finish):
        if root in assigned:
            continue
        comp = []
        todo = [root]
        assigned.add(root)
        while todo:
            v = todo.pop()
            comp.append(v)
            for w in reverse[v]:
                if w not in assigned:
                    assigned.add(w)
                    todo.append(w)
        comps.append(comp)
    return comps


def _cycle_in(edges: dict[State, list[State]], members: set[State], start: State) -> list[State]:
    """A cycle through ``start`` inside ``members`` (breadth-first back to ``start``)."""
    back: dict[State, State] = {}
    queue = deque([start])
    while queue:
        v = queue.popleft()
        for w in edges[v]:
            if w not in members:
                continue
            if w == start:
                path = [v]
                while path[-1] != start:
                    path.append(back[path[-1]])
                return path[::-1]
            if w not in back:
                back[w] = v
                queue.append(w)
    return [start]


def verify_counterexample(
    game: SurveillanceGame,
    spec: Spec,
    cex: ConcreteCounterexample,
    place: Callable[[int], str] = str,
    target_place: Callable[[int], str] | None = None,
) -> Verdict:
    """Check that a counterexample is a target win in G_belief (Section II-B).

    Every node's belief must be a nonempty part of the true belief after the recorded
    play (the target commits to being there: the belief-set game is monotone, so a part
    loses wherever the whole does: ``pK`` and the labels hold on the whole where they
    hold on the part), every target observation possible from it, every agent move
    answered, every leaf a safety violation, and no cycle of the graph one the agent
    wins (all Büchi guarantees met, or some assumption missed). Belief successors and
    cycles are computed here, independently of the solver that produced the
    counterexample.
    """
    spec.check_labels(game)
    visible = [_set(v) for v in game.visible]
    moves = [frozenset(m) for m in game.target_moves]
    labels = {k: _set(v) for k, v in game.target_labels.items()}
    beliefs = [_set(b) for b in cex.beliefs]
    cell = list(game.target_cells or range(game.n_target))
    where = target_place or place

    def holds(atom: Atom, a: int, belief: frozenset[int]) -> bool:
        if atom.k is not None:  # distinct cells out of sight (CONTRACT §3)
            return len({cell[t] for t in belief - visible[a]}) <= atom.k
        assert atom.label is not None
        return (a in game.agent_labels[atom.label]) != atom.negated

    root = cex.initial
    if cex.agents[root] != game.agent_initial or beliefs[root] != {game.target_initial}:
        return Verdict(False, "initial", "counterexample does not start at the initial state")
    edges: dict[int, list[int]] = {}
    for k in range(len(cex)):
        a, belief = cex.agents[k], beliefs[k]
        if cex.violates[k]:
            if all(holds(atom, a, belief) for atom in spec.safety):
                return Verdict(False, "leaf", f"leaf {k} satisfies every safety guarantee")
            edges[k] = []
            continue
        reach = frozenset().union(*(moves[t] for t in belief))
        obs = cex.observations[k]
        if obs is None:
            after = reach - visible[a]
        else:
            after = frozenset([obs]) if obs in reach and obs in visible[a] else frozenset()
        if not after:
            shown = "unseen" if obs is None else f"seen:{obs}"
            return Verdict(False, "observation", f"node {k}: the target cannot make {shown!r}")
        nxt = cex.next[k]
        if sorted(nxt) != sorted(game.agent_moves[a]):
            return Verdict(
                False,
                "move",
                f"node {k}: agent moves {sorted(nxt)} are not {sorted(game.agent_moves[a])}",
            )
        edges[k] = []
        for a2, m in nxt.items():
            if cex.agents[m] != a2 or not beliefs[m] or not beliefs[m] <= after:
                return Verdict(
                    False,
                    "belief",
                    f"node {k} -> {m}: expected agent {place(a2)} with a belief within "
                    f"{_places(where, after)}, got {place(cex.agents[m])} "
                    f"{_places(where, beliefs[m])}",
                )
            edges[k].append(m)
    states: dict[int, State] = {k: (cex.agents[k], beliefs[k]) for k in edges}
    graph = {states[k]: [states[m] for m in edges[k]] for k in edges}
    won = _agent_cycle(graph, spec, holds, labels)
    if won:
        return Verdict(False, "cycle", won)
    return Verdict(True, message="counterexample is a target win", states=len(cex))


def _agent_cycle(
    graph: dict[State, list[State]],
    spec: Spec,
    holds: Callable[[Atom, int, frozenset[int]], bool],
    labels: dict[str, frozenset[int]],
) -> str:
    """A cycle of a counterexample's graph the agent wins, in words ('' when none).

    The agent wins a cycle that meets every Büchi guarantee, or one that misses an
    assumption (Section II-C, the GR(1) reading).
    """
    inner = [s for s in graph if graph[s]]
    for comp in _components(graph, inner):
        if len(comp) == 1 and comp[0] not in graph[comp[0]]:
            continue
        if all(any(holds(atom, s[0], s[1]) for s in comp) for atom in spec.buchi):
            return "a cycle of the counterexample meets every guarantee"
        for name in spec.assumptions:
            quiet = [s for s in comp if not s[1] & labels[name]]
            for sub in _components(graph, quiet):
                if len(sub) > 1 or sub[0] in graph[sub[0]]:
                    return f"a cycle of the counterexample misses {name}"
    return ""
