"""Solving an abstract belief game α_Q(G) for a spec (Sections III and V-C).

The abstract game is turned into a :class:`~surveillance_synth.solve.gr1.GameGraph`: target
states ``(a, A)`` are the nodes where the target moves, agent states ``(a, A')`` the
nodes where the agent moves. Atoms are evaluated on abstract states as Section III
defines (p_K on γ(A) minus what is in sight; agent labels exactly; an assumption
``GF NAME`` holds when γ(A) meets the label). A state violating a safety guarantee is
made absorbing, outside every Büchi set and inside every assumption set, so that the
GR(1) fixpoints decide safety and liveness together (CONTRACT §3: assumptions never
excuse a safety violation).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from surveillance_synth.abstraction.abstract_game import AbstractGame
from surveillance_synth.abstraction.partition import code_value, is_at
from surveillance_synth.model import bitset, packed
from surveillance_synth.model.arrays import Index, Ints, Mask
from surveillance_synth.model.belief import observation_key
from surveillance_synth.model.cells import CellCount
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.packed import Words
from surveillance_synth.model.spec import Atom, Spec
from surveillance_synth.solve.gr1 import (
    AgentSolution,
    GameGraph,
    StopCheck,
    TargetSolution,
    solve_agent,
    solve_safety,
    solve_target,
)
from surveillance_synth.solve.strategy import Strategy

log = logging.getLogger(__name__)


@dataclass
class SolvedGame:
    """An abstract game with its GR(1) encoding and the solution of whoever wins."""

    abstract: AbstractGame
    spec: Spec
    graph: GameGraph
    unsafe: Mask
    guarantees: list[Mask]
    assumptions: list[Mask]
    agent: AgentSolution | None
    target: TargetSolution | None

    @property
    def realizable(self) -> bool:
        """Whether the agent wins from the initial state (node 0)."""
        return self.agent is not None


def encode(
    abstract: AbstractGame,
    spec: Spec,
    compiled: bool | None = None,
    check: StopCheck | None = None,
) -> tuple[GameGraph, Mask, list[Mask], list[Mask]]:
    """The game graph and the unsafe, guarantee and assumption masks of ``abstract``.

    Atoms are evaluated for all target states at once: ``p_K`` counts the bits of
    ``γ(A) \\ vis(a)``, agent labels look up ``a``, assumptions test ``γ(A) ∩ label``.
    ``check`` is called between the steps (each linear in the game).
    """

    def step() -> None:
        if check is not None:
            check()

    game = abstract.game
    nt = abstract.n_target_states
    n = nt + abstract.n_agent_states
    wl = packed.width(game.n_target)
    gamma = abstract.gamma_rows()
    unknown = _hidden_counts(abstract, spec, gamma, step)
    unsafe = np.zeros(n, dtype=bool)
    for atom in spec.safety:
        unsafe[:nt] |= ~_holds(atom, abstract, unknown)
    safe = ~unsafe[:nt]
    buchi = []
    for atom in spec.buchi:
        mask = np.zeros(n, dtype=bool)
        mask[:nt] = _holds(atom, abstract, unknown) & safe
        buchi.append(mask)
    assume = []
    for label in spec.assumptions:
        meets = np.any(gamma & packed.pack([game.target_labels[label]], wl), axis=1)
        mask = np.zeros(n, dtype=bool)
        mask[:nt] = meets[abstract.t_belief] & safe
        assume.append(mask)
    step()
    ptr, flat = _edges(abstract, unsafe[:nt])
    owner = np.zeros(n, dtype=bool)
    owner[nt:] = True
    step()
    graph = GameGraph(owner, ptr, flat, compiled=compiled)
    target_nodes = ~owner
    guarantees = [b & ~unsafe for b in buchi] or [target_nodes & ~unsafe]
    assumptions = [a | unsafe for a in assume] or [np.ones(n, dtype=bool)]
    return graph, unsafe, guarantees, assumptions


def _hidden_counts(abstract: AbstractGame, spec: Spec, gamma: Words, step: StopCheck) -> Ints:
    """Per target state ``(a, A)``, how many cells of γ(A) ``a`` cannot see (for p_K).

    Cells are ``target.cells`` (CONTRACT §3): distinct ones counted.

    Zero everywhere when the spec has no ``p_K`` atom; counted in chunks, ``step``
    called after each.
    """
    game = abstract.game
    nt = abstract.n_target_states
    unknown = np.zeros(nt, dtype=np.int64)
    if not any(atom.k is not None for atom in (*spec.safety, *spec.buchi)):
        return unknown
    hid = packed.pack([game.all_targets & ~v for v in game.visible], packed.width(game.n_target))
    cells = CellCount(game)  # p_K counts distinct cells (CONTRACT §3)
    agent_of, belief_of = abstract.t_agent, abstract.t_belief
    chunk = 1 << 18
    for lo in range(0, nt, chunk):
        hi = min(nt, lo + chunk)
        unknown[lo:hi] = cells.count_rows(gamma[belief_of[lo:hi]] & hid[agent_of[lo:hi]])
        step()
    return unknown


def safety_allowance(game: SurveillanceGame, spec: Spec) -> Ints | None:
    """Per agent location, the most unknown locations every safety guarantee allows there.

    A target state ``(a, A)`` with more than ``allowance[a]`` locations of γ(A) hidden
    from ``a`` violates a ``G`` guarantee (``G pK``: more than K; ``G L``: -1 where the
    label fails), and :func:`encode` makes it absorbing: no player ever moves on from
    it, so a builder need not explore its moves (Section II-B: the agent has lost
    there). None when the spec has no safety guarantee.
    """
    if not spec.safety:
        return None
    allowance = np.full(game.n_agent, game.n_target, dtype=np.int64)
    for atom in spec.safety:
        if atom.k is not None:
            np.minimum(allowance, atom.k, out=allowance)
            continue
        assert atom.label is not None
        inside = np.zeros(game.n_agent, dtype=bool)
        inside[list(game.agent_labels[atom.label])] = True
        allowance[inside == atom.negated] = -1
    return allowance


def _holds(atom: Atom, abstract: AbstractGame, unknown: Ints) -> Mask:
    """The target states where ``atom`` holds (``unknown``: :func:`_hidden_counts`)."""
    if atom.k is not None:
        within: Mask = unknown <= atom.k
        return within
    assert atom.label is not None
    game = abstract.game
    inside = np.zeros(game.n_agent, dtype=bool)
    inside[list(game.agent_labels[atom.label])] = True
    out: Mask = inside[abstract.t_agent] != atom.negated
    return out


def _edges(abstract: AbstractGame, unsafe: Mask) -> tuple[Ints, Index]:
    """The game graph's CSR edges: target states first, then agent states (offset ``nt``).

    Target edges as the builders order them (the hidden move first); the target states
    in ``unsafe`` (violating a safety guarantee) get a self-loop instead.
    """
    nt = abstract.n_target_states
    t_ptr = abstract.t_ptr
    t_deg = np.diff(t_ptr)
    loops = np.flatnonzero(unsafe)
    degrees = np.concatenate((np.where(unsafe, 1, t_deg), np.diff(abstract.a_ptr)))
    ptr = np.concatenate(([0], np.cumsum(degrees))).astype(np.int64)
    n = nt + abstract.n_agent_states
    flat: Index = np.empty(int(ptr[-1]), dtype=np.int32 if n < 2**31 else np.int64)
    t_part = flat[: int(ptr[nt])]
    if loops.size:
        keep = np.repeat(~unsafe, t_deg)
        inner = np.ones(t_part.size, dtype=bool)
        inner[ptr[loops]] = False
        t_part[inner] = abstract.t_dst[keep] + nt
        t_part[ptr[loops]] = loops
    else:
        np.add(abstract.t_dst, nt, out=t_part, casting="unsafe")
    flat[int(ptr[nt]) :] = abstract.a_dst
    return ptr, flat


def solve_abstract_game(
    abstract: AbstractGame,
    spec: Spec,
    check: StopCheck | None = None,
    compiled: bool | None = None,
) -> SolvedGame:
    """Decide α_Q(G) for ``spec``; keep the winner's strategy (agent or target).

    Only the initial node's answer and the winner's strategy from it are needed, so both fixpoints
    stop early (``watch=0``): the agent's as soon as the initial node leaves Z, the target's as soon
    as it is won. The target's is computed only when the agent loses, and must then win the initial
    node (each fixpoint checks the other; tests compare the full regions on random games). ``check``
    is called between attractors (see :mod:`surveillance_synth.refinement.budget`); ``compiled``
    picks the solver's loops (None: by the graph's size, see
    :class:`surveillance_synth.solve.gr1.GameGraph`).
    """
    graph, unsafe, guarantees, assumptions = encode(abstract, spec, compiled, check)
    if spec.buchi or spec.assumptions:
        agent_solution = solve_agent(graph, guarantees, assumptions, watch=0, check=check)
    else:
        agent_solution = solve_safety(graph, unsafe)
    agent_wins = bool(agent_solution.winning[0])
    agent: AgentSolution | None = agent_solution if agent_wins else None
    target: TargetSolution | None = None
    if not agent_wins:
        target = solve_target(graph, guarantees, assumptions, watch=0, check=check)
        if not target.winning[0]:
            raise RuntimeError("GR(1) fixpoints disagree: neither player wins the initial node")
    log.debug(
        "solved: %d nodes, %d edges, agent wins %s",
        graph.n,
        graph.n_edges,
        agent_wins,
    )
    return SolvedGame(
        abstract=abstract,
        spec=spec,
        graph=graph,
        unsafe=unsafe,
        guarantees=guarantees,
        assumptions=assumptions,
        agent=agent,
        target=target,
    )


def extract_strategy(solved: SolvedGame) -> Strategy:
    """The agent's winning strategy in α_Q(G), restricted to what is reachable (Section III).

    Nodes are pairs (target state, mode of the GR(1) strategy), numbered in BFS order
    from the initial state.
    """
    agent = solved.agent
    if agent is None:
        raise ValueError("the agent does not win this abstract game")
    abstract = solved.abstract
    nt = len(abstract.target_states)
    n_modes = len(agent.base)
    index: dict[tuple[int, int], int] = {(0, 0): 0}
    order: list[tuple[int, int]] = [(0, 0)]
    transitions: list[dict[str, int]] = []
    k = 0
    while k < len(order):
        u, j = order[k]
        j_next = (j + 1) % n_modes if agent.base[j][u] else j
        row: dict[str, int] = {}
        for obs, v in abstract.target_succ[u]:
            w = int(agent.choice[j_next][nt + v])
            if w < 0 or not agent.winning[w]:
                raise RuntimeError(f"strategy undefined at agent state {v} in mode {j_next}")
            key = (w, j_next)
            if key not in index:
                index[key] = len(order)
                order.append(key)
            row[observation_key(obs)] = index[key]
        transitions.append(row)
        k += 1
    agents, beliefs, memories = [], [], []
    for u, j in order:
        a, code = abstract.target_states[u]
        agents.append(a)
        value = code_value(code)
        beliefs.append(("at", value) if is_at(code) else ("blocks", tuple(bitset.members(value))))
        memories.append(j)
    return Strategy(
        spec=solved.spec.text,
        game=abstract.game,
        partition=abstract.partition,
        initial=0,
        agents=agents,
        beliefs=beliefs,
        memories=memories,
        next=transitions,
    )
