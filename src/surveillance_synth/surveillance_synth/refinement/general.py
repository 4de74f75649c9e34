"""General specifications and conjunctions (Section V-C).

The analysis of a counterexample runs the cases in the paper's order: safety first
(a spurious leaf, Section IV), then a move the concrete target cannot make, then
liveness (a lasso of D the agent wins, Section V). The refinement splits backward along
the witness (Algorithm 2). Should that not refine the partition strictly, the general
case applies: every node of the witness whose concrete belief is strictly smaller than
its abstract one is made exact, which refines strictly and eliminates the
counterexample (the abstract play along the witness then equals the concrete one).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from surveillance_synth import bitset
from surveillance_synth.abstraction import Partition, is_at
from surveillance_synth.belief import UNSEEN, BeliefModel
from surveillance_synth.counterexample import AbstractCounterexample
from surveillance_synth.refinement import liveness, safety
from surveillance_synth.refinement.propagation import PropagationGraph, Witness

log = logging.getLogger(__name__)


@dataclass
class Analysis:
    """The outcome of analysing one abstract counterexample."""

    d_graph: PropagationGraph
    witness: Witness | None

    @property
    def concretizable(self) -> bool:
        """Whether D is a concrete counterexample (no witness of spuriousness)."""
        return self.witness is None


def impossible_move(d_graph: PropagationGraph, model: BeliefModel) -> Witness | None:
    """The first node of D where the concrete target can make none of the allowed moves.

    The abstract belief there must be confined to the locations from which the target
    can make none of them: for "seen at t", those without ``t`` among their successors;
    for "unseen", those whose successors are all in sight.
    """
    if not d_graph.impossible:
        return None
    d = d_graph.impossible[0]
    u, a = d_graph.state[d], d_graph.agent(d)
    moves = d_graph.cex.moves(u, d_graph.memory[d])
    keep = 0
    for t in bitset.members(d_graph.abstract_region(d)):
        post = model.post_mask[t]
        if all(
            not post & model.hidden[a]
            if mv.observation == UNSEEN
            else not post >> mv.observation & 1
            for mv in moves
        ):
            keep |= 1 << t
    path = d_graph.path_to(d)
    return Witness(kind="move", positions=path, constraints={len(path) - 1: keep})


def strictly_smaller(d_graph: PropagationGraph) -> Witness | None:
    """The general case: the shallowest node whose concrete belief is below its abstract one."""
    for d in range(len(d_graph)):
        if d_graph.belief[d] != d_graph.abstract_region(d):
            return Witness(kind="general", positions=d_graph.path_to(d), constraints={})
    return None


def analyse(
    cex: AbstractCounterexample, model: BeliefModel, limit: int = 200_000, first: int = 1024
) -> Analysis:
    """Forward propagation and the case analysis of Sections IV, V and V-C.

    D is expanded in doubling steps; after each, the cases are tried in order on what
    is built (a cycle among expanded nodes is a cycle of D). If D outgrows ``limit``
    nodes before a witness shows, the general case takes over.
    """
    d_graph = PropagationGraph(cex, model)
    spec = cex.solved.spec
    step = first
    while True:
        d_graph.expand(step)
        witness = (
            safety.spurious_leaf(d_graph, model, spec)
            or impossible_move(d_graph, model)
            or liveness.find_lasso(d_graph, model, spec)
        )
        if witness is not None or d_graph.complete:
            return Analysis(d_graph=d_graph, witness=witness)
        if len(d_graph) >= limit:
            general_case = strictly_smaller(d_graph)
            if general_case is not None:
                log.info("D exceeded %d nodes without a witness: general case", limit)
                return Analysis(d_graph=d_graph, witness=general_case)
            # every belief equals its abstract one: D is no larger than C, go on
        step *= 2


def exact_split(partition: Partition, d_graph: PropagationGraph, witness: Witness) -> Partition:
    """Make every abstract belief on the witness equal to its concrete belief."""
    splits = []
    for d in witness.positions:
        code = d_graph.code(d)
        if not is_at(code):
            splits.append((code >> 1, d_graph.belief[d]))
    return safety.refine_by(partition, splits)


def refine(partition: Partition, model: BeliefModel, analysis: Analysis) -> tuple[Partition, str]:
    """A strictly finer partition eliminating the analysed counterexample, and how."""
    witness = analysis.witness
    if witness is None:
        raise ValueError("a concretizable counterexample cannot be refined away")
    refined = partition
    how = "backward"
    if witness.kind != "general":
        refined = safety.split_backward(partition, model, analysis.d_graph, witness)
    if len(refined) == len(partition):
        refined = exact_split(partition, analysis.d_graph, witness)
        how = "exact"
        if len(refined) == len(partition):
            raise RuntimeError("refinement made no progress on a spurious counterexample")
    return refined, how
