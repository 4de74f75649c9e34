"""The analysis of an abstract counterexample: conjunctions and the general case (V-C).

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
from collections.abc import Callable
from dataclasses import dataclass

from surveillance_synth.abstraction.partition import Partition, is_at
from surveillance_synth.model import bitset
from surveillance_synth.model.belief import UNSEEN, BeliefModel
from surveillance_synth.refinement import liveness, safety
from surveillance_synth.refinement.abstract_counterexample import AbstractCounterexample
from surveillance_synth.refinement.propagation import PropagationGraph, Witness

log = logging.getLogger(__name__)


@dataclass
class Analysis:
    """The outcome of analysing one abstract counterexample: D and its witnesses."""

    d_graph: PropagationGraph
    witnesses: list[Witness]

    @property
    def concretizable(self) -> bool:
        """Whether D is a concrete counterexample (no witness of spuriousness)."""
        return not self.witnesses

    @property
    def kind(self) -> str:
        """The case that found the witnesses, or ``concrete``."""
        return self.witnesses[0].kind if self.witnesses else "concrete"


def impossible_moves(d_graph: PropagationGraph, model: BeliefModel, most: int) -> list[Witness]:
    """Up to ``most`` nodes of D where the concrete target can make no allowed move.

    The abstract belief there must be confined to the locations from which the target
    can make none of them: for "seen at t", those without ``t`` among their successors;
    for "unseen", those whose successors are all in sight.
    """
    found = []
    for d in d_graph.impossible[:most]:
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
        found.append(Witness(kind="move", positions=path, constraints={len(path) - 1: keep}))
    return found


def strictly_smaller(d_graph: PropagationGraph) -> Witness | None:
    """The general case: the shallowest node whose concrete belief is below its abstract one."""
    for d in range(len(d_graph)):
        if d_graph.belief[d] != d_graph.abstract_region(d):
            return Witness(kind="general", positions=d_graph.path_to(d), constraints={})
    return None


def analyse(
    cex: AbstractCounterexample,
    model: BeliefModel,
    *,
    limit: int = 200_000,
    first: int = 1024,
    most: int = 8,
    check: Callable[[], None] | None = None,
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
        d_graph.expand(step, check)
        witnesses = safety.spurious_leaves(d_graph, model, spec, most) or impossible_moves(
            d_graph, model, most
        )
        if not witnesses:
            lasso = liveness.find_lasso(d_graph, model, spec)
            witnesses = [lasso] if lasso is not None else []
        if witnesses or d_graph.complete:
            return Analysis(d_graph=d_graph, witnesses=witnesses)
        if len(d_graph) >= limit:
            general_case = strictly_smaller(d_graph)
            if general_case is not None:
                log.info("D exceeded %d nodes without a witness: general case", limit)
                return Analysis(d_graph=d_graph, witnesses=[general_case])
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
    """A strictly finer partition eliminating the analysed counterexample, and how.

    Each witness is split backward (Algorithm 2), falling back to the exact split of
    its path where that would not refine; the result is the meet of them all.
    """
    if analysis.concretizable:
        raise ValueError("a concretizable counterexample cannot be refined away")
    refined = partition
    how = set()
    for witness in analysis.witnesses:
        mine = partition
        if witness.kind != "general":
            mine = safety.split_backward(partition, model, analysis.d_graph, witness)
            how.add("backward")
        if len(mine) == len(partition):
            mine = exact_split(partition, analysis.d_graph, witness)
            how.discard("backward")
            how.add("exact")
            if len(mine) == len(partition):
                raise RuntimeError("refinement made no progress on a spurious counterexample")
        refined = refined.meet(mine)
    return refined, "+".join(sorted(how))
