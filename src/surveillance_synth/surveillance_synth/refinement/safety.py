"""Belief refinement for safety (Section IV): spurious leaves and Algorithm 2.

A leaf of the counterexample tree violates a safety guarantee abstractly; when its
concrete annotation (Algorithm 1, :mod:`.propagation`) satisfies every safety
guarantee, the path from the root to it is not concretizable. Backward partition
splitting (Algorithm 2) then confines the abstract belief at the leaf to its concrete
one, ``C_n = {Q ∩ B_n}``, and walks back to the last state where the target was seen,
splitting at each step ``j`` the blocks of ``A_j`` by

    B := {t ∈ γ(A_j) : (post(t) \\ vis(a_j)) ⊆ γ(C_{j+1})}

(the observation-aware reading of the paper's ``post(t) ∩ γ(A_{j+1}) ⊆ γ(C_{j+1})``).
:func:`split_backward` is that procedure for any path of D, a lasso included: there the
sets are iterated around the cycle until stable, so every traversal stays confined.
"""

from __future__ import annotations

import logging

from surveillance_synth.abstraction.partition import Partition, is_at
from surveillance_synth.model import bitset
from surveillance_synth.model.belief import UNSEEN, BeliefModel
from surveillance_synth.model.spec import Spec
from surveillance_synth.refinement.propagation import PropagationGraph, Witness

log = logging.getLogger(__name__)


def spurious_leaves(
    d_graph: PropagationGraph, model: BeliefModel, spec: Spec, most: int
) -> list[Witness]:
    """Algorithm 1's verdict: up to ``most`` leaves whose concrete belief is safe, as paths."""
    cex = d_graph.cex
    found: list[Witness] = []
    for d, u in enumerate(d_graph.state):
        if len(found) >= most:
            break
        if not cex.is_leaf(u):
            continue
        a = d_graph.agent(d)
        b = d_graph.belief[d]
        if all(model.holds(atom, a, b) for atom in spec.safety):
            path = d_graph.path_to(d)
            ks = [atom.k for atom in spec.safety if atom.k is not None]
            keep = widen(model, a, d_graph.abstract_region(d), b, min(ks)) if ks else b
            found.append(Witness(kind="safety", positions=path, constraints={len(path) - 1: keep}))
    return found


def widen(model: BeliefModel, a: int, region: int, belief: int, k: int) -> int:
    """The largest ``post``-closure step of ``belief`` inside ``region`` that keeps p_k at ``a``.

    Algorithm 2 confines the leaf to its concrete belief ``B``; any ``S ⊇ B`` with at
    most ``k`` cells out of sight from ``a`` (distinct ``target.cells``, CONTRACT §3)
    serves as well. Growing ``B`` by the
    target's moves (while p_k still holds) leaves room for the next steps of the
    play, so the refinement does not have to be repeated one step further each round.
    """
    s = belief
    while True:
        grown = (model.post(s) | s) & region
        if grown == s or model.unknown(a, grown) > k:
            return s
        s = grown


def refine_by(partition: Partition, splits: list[tuple[int, int]]) -> Partition:
    """Split every block ``q`` of each abstract belief ``A`` in ``splits`` by its set ``S``.

    ``splits`` holds pairs ``(A, S)``: each block of ``A`` becomes ``Q ∩ S`` and ``Q \\ S``.
    """
    by_block: dict[int, list[int]] = {}
    for abstract, s in splits:
        for q in bitset.members(abstract):
            by_block.setdefault(q, []).append(s)
    blocks: list[int] = []
    for q, block in enumerate(partition.blocks):
        parts = [block]
        for s in by_block.get(q, ()):
            parts = [p for part in parts for p in (part & s, part & ~s) if p]
        blocks.extend(parts)
    return Partition(blocks, partition.n)


def split_backward(
    partition: Partition, model: BeliefModel, d_graph: PropagationGraph, witness: Witness
) -> Partition:
    """Algorithm 2 along ``witness``: the refined partition confining every position."""
    abstract = d_graph.cex.solved.abstract
    post_mask = model.post_mask
    n = len(witness.positions)
    agents, codes, obs, regions = [], [], [], []
    for d in witness.positions:
        code = d_graph.code(d)
        move = d_graph.move[d]
        agents.append(d_graph.agent(d))
        codes.append(code)
        obs.append(UNSEEN if move is None else move.observation)
        regions.append(abstract.gamma_of_code(code))
    for x, s in witness.constraints.items():
        regions[x] &= s

    def successor(x: int) -> int | None:
        if x + 1 < n:
            return x + 1
        return witness.loop_to

    changed = True
    while changed:
        changed = False
        for x in range(n - 1, -1, -1):
            y = successor(x)
            if y is None or is_at(codes[x]) or obs[x] != UNSEEN:
                continue
            escape = model.hidden[agents[x]] & ~regions[y]
            keep = 0
            for t in bitset.members(regions[x]):
                if not post_mask[t] & escape:
                    keep |= 1 << t
            if keep != regions[x]:
                regions[x] = keep
                changed = True
    for x, d in enumerate(witness.positions):
        b = d_graph.belief[d]
        if b & ~regions[x]:
            raise RuntimeError(f"backward splitting lost the concrete belief at position {x}")
    splits = [(codes[x] >> 1, regions[x]) for x in range(n) if not is_at(codes[x])]
    refined = refine_by(partition, splits)
    log.debug("backward splitting: %d -> %d blocks", len(partition), len(refined))
    return refined
