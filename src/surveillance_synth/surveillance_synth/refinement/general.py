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
from surveillance_synth.counterexample import CounterexampleGraph
from surveillance_synth.refinement import liveness, safety
from surveillance_synth.refinement.propagation import PropagationGraph, Witness, propagate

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
    """The first node of D where the counterexample's move is concretely impossible.

    The abstract belief there must be confined to locations from which the target
    cannot make that move: for "seen at t", those without ``t`` among their successors;
    for "unseen", those whose successors are all in sight.
    """
    if not d_graph.impossible:
        return None
    d = d_graph.impossible[0]
    cex = d_graph.cex
    c = d_graph.cnode[d]
    abstract = cex.solved.abstract
    a, code = abstract.target_states[cex.state[c]]
    obs = cex.observation[c]
    region = abstract.gamma_of_code(code)
    keep = 0
    for t in bitset.members(region):
        post = model.post_mask[t]
        blocked = not post & model.hidden[a] if obs == UNSEEN else not post >> obs & 1
        if blocked:
            keep |= 1 << t
    path = d_graph.path_to(d)
    return Witness(kind="move", positions=path, constraints={len(path) - 1: keep})


def analyse(cex: CounterexampleGraph, model: BeliefModel, limit: int = 2_000_000) -> Analysis:
    """Forward propagation and the case analysis of Sections IV, V and V-C."""
    d_graph = propagate(cex, model, limit)
    spec = cex.solved.spec
    witness = (
        safety.spurious_leaf(d_graph, model, spec)
        or impossible_move(d_graph, model)
        or liveness.find_lasso(d_graph, model, spec)
    )
    return Analysis(d_graph=d_graph, witness=witness)


def exact_split(partition: Partition, d_graph: PropagationGraph, witness: Witness) -> Partition:
    """Make every abstract belief on the witness equal to its concrete belief."""
    cex = d_graph.cex
    states = cex.solved.abstract.target_states
    splits = []
    for d in witness.positions:
        code = states[cex.state[d_graph.cnode[d]]][1]
        if not is_at(code):
            splits.append((code >> 1, d_graph.belief[d]))
    return safety.refine_by(partition, splits)


def refine(partition: Partition, model: BeliefModel, analysis: Analysis) -> tuple[Partition, str]:
    """A strictly finer partition eliminating the analysed counterexample, and how."""
    witness = analysis.witness
    if witness is None:
        raise ValueError("a concretizable counterexample cannot be refined away")
    refined = safety.split_backward(partition, model, analysis.d_graph, witness)
    how = "backward"
    if len(refined) == len(partition):
        refined = exact_split(partition, analysis.d_graph, witness)
        how = "exact"
        if len(refined) == len(partition):
            raise RuntimeError("refinement made no progress on a spurious counterexample")
    return refined, how
