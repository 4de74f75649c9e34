"""Belief refinement for liveness (Section V): lassos in the graph D (Algorithm 3).

C_abstract is spurious if D has a reachable cycle that the agent wins concretely:
one that meets every Büchi guarantee (the paper's case: a node of the cycle satisfies
p_K), or one that misses some assumption entirely. The lasso (its prefix from the root
and its cycle) is returned with the confinements that make the refined abstract play
agree: at a cycle node where guarantee ``p_K`` holds concretely, the abstract belief is
confined to the concrete one; for an assumption the cycle misses, every cycle node is
confined to the locations outside its label. :func:`.safety.split_backward` then splits
along the whole lasso and its prefix.
"""

from __future__ import annotations

from collections import deque

from surveillance_synth.model.belief import BeliefModel
from surveillance_synth.model.spec import Spec
from surveillance_synth.refinement.propagation import PropagationGraph, Witness
from surveillance_synth.refinement.safety import widen


def strongly_connected_components(succ: list[list[int]], nodes: list[int]) -> list[list[int]]:
    """Tarjan's SCCs of the subgraph induced by ``nodes`` (iterative, no recursion)."""
    member = set(nodes)
    index: dict[int, int] = {}
    low: dict[int, int] = {}
    on_stack: set[int] = set()
    stack: list[int] = []
    out: list[list[int]] = []
    counter = 0
    for root in nodes:
        if root in index:
            continue
        work = [(root, 0)]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, k = work[-1]
            edges = succ[v]
            while k < len(edges) and (
                edges[k] not in member or (edges[k] in index and edges[k] not in on_stack)
            ):
                k += 1
            if k < len(edges):
                w = edges[k]
                work[-1] = (v, k + 1)
                if w in index:
                    low[v] = min(low[v], index[w])
                else:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, 0))
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(sorted(comp))
    return out


def _nontrivial(comp: list[int], succ: list[list[int]]) -> bool:
    return len(comp) > 1 or comp[0] in succ[comp[0]]


def _path_within(succ: list[list[int]], members: set[int], src: int, dst: int) -> list[int]:
    """Shortest path src -> ... -> dst inside ``members``, without ``src`` itself."""
    parent = {}
    queue = deque([src])
    seen = {src} if src != dst else set()
    while queue:
        v = queue.popleft()
        for w in succ[v]:
            if w not in members or w in seen:
                continue
            parent[w] = v
            if w == dst:
                path = [w]
                while path[-1] in parent and parent[path[-1]] != src:
                    path.append(parent[path[-1]])
                return path[::-1]
            seen.add(w)
            queue.append(w)
    raise RuntimeError("no path inside a strongly connected component")


def _cycle_through(succ: list[list[int]], members: set[int], stops: list[int]) -> list[int]:
    """A cycle inside ``members`` visiting ``stops`` in order (stops[0] first)."""
    cycle = [stops[0]]
    ring = [*stops[1:], stops[0]]
    here = stops[0]
    for nxt in ring:
        if nxt == here and len(stops) > 1:
            continue
        cycle.extend(_path_within(succ, members, here, nxt))
        here = nxt
    if cycle[-1] == cycle[0] and len(cycle) > 1:
        cycle.pop()
    return cycle


def find_lasso(d_graph: PropagationGraph, model: BeliefModel, spec: Spec) -> Witness | None:
    """A lasso of D that the agent wins concretely, or None (D is a real counterexample)."""
    cex = d_graph.cex
    solved = cex.solved
    inner = [d for d in range(len(d_graph)) if d_graph.succ[d]]
    succ = d_graph.succ

    def concrete_g(j: int, d: int) -> bool:
        return model.holds(spec.buchi[j], d_graph.agent(d), d_graph.belief[d])

    def abstract_g(j: int, d: int) -> bool:
        return bool(solved.guarantees[j][d_graph.state[d]])

    def concrete_a(i: int, d: int) -> bool:
        return model.assumption_holds(spec.assumptions[i], d_graph.belief[d])

    for comp in strongly_connected_components(succ, inner):
        if not _nontrivial(comp, succ):
            continue
        stops = [next((d for d in comp if concrete_g(j, d)), None) for j in range(len(spec.buchi))]
        if all(d is not None for d in stops):
            hits = [d for d in stops if d is not None] or [comp[0]]
            cycle = _cycle_through(succ, set(comp), list(dict.fromkeys(hits)))
            positions, start = _lasso(d_graph, cycle)
            constraints = {}
            for j, d in enumerate(stops):
                atom = spec.buchi[j]
                if (
                    d is not None
                    and atom.k is not None
                    and not any(abstract_g(j, x) for x in cycle)
                ):
                    region, b = d_graph.abstract_region(d), d_graph.belief[d]
                    constraints[start + cycle.index(d)] = widen(
                        model, d_graph.agent(d), region, b, atom.k
                    )
            return Witness("liveness", positions, constraints, loop_to=start)
        for i, label in enumerate(spec.assumptions):
            quiet = [d for d in comp if not concrete_a(i, d)]
            for sub in strongly_connected_components(succ, quiet):
                if not _nontrivial(sub, succ):
                    continue
                cycle = _cycle_through(succ, set(sub), [sub[0]])
                positions, start = _lasso(d_graph, cycle)
                outside = ~model.game.target_labels[label]
                constraints = {start + x: outside for x in range(len(cycle))}
                return Witness("assumption", positions, constraints, loop_to=start)
    return None


def _lasso(d_graph: PropagationGraph, cycle: list[int]) -> tuple[list[int], int]:
    """Positions of the lasso: the root path to ``cycle[0]``, then the rest of the cycle."""
    prefix = d_graph.path_to(cycle[0])
    start = len(prefix) - 1
    return prefix + cycle[1:], start
