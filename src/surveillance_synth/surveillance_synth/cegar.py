"""The counterexample-guided abstraction refinement loop (Sections III to V).

Starting from a partition (by default the coarsest one that respects every target
label), build the reachable abstract game α_Q(G), solve it, and either return the
agent's strategy (sound by Theorem 1), or analyse the target's abstract strategy: a
concretizable one proves the spec unrealizable (its graph D is the target's winning
strategy in the belief-set game); a spurious one yields a strictly finer partition
that eliminates it (Theorems 3 and 5). Partitions only get finer, and the partition of
singletons is the exact belief-set game, so the loop terminates.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

from surveillance_synth import bitset
from surveillance_synth.abstract_game import GameTooLargeError, build_abstract_game
from surveillance_synth.abstraction import Partition
from surveillance_synth.belief import BeliefModel, observation_key
from surveillance_synth.counterexample import AbstractCounterexample
from surveillance_synth.game import SurveillanceGame
from surveillance_synth.refinement import general
from surveillance_synth.refinement.propagation import PropagationGraph
from surveillance_synth.spec import Spec
from surveillance_synth.strategy import Strategy, extract_strategy
from surveillance_synth.synthesis import solve_abstract_game

log = logging.getLogger(__name__)


class RoundLimitError(RuntimeError):
    """The refinement loop reached its round or time limit without an answer."""


@dataclass
class Round:
    """Statistics of one round of the loop."""

    partition: Partition
    target_states: int
    agent_states: int
    edges: int
    realizable: bool
    counterexample: dict[str, Any] | None = None
    seconds: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The round as a JSON object."""
        out: dict[str, Any] = {
            "blocks": len(self.partition),
            "abstract_states": self.target_states,
            "agent_states": self.agent_states,
            "edges": self.edges,
            "realizable": self.realizable,
            "seconds": {k: round(v, 6) for k, v in self.seconds.items()},
        }
        if self.counterexample is not None:
            out["counterexample"] = self.counterexample
        return out


@dataclass
class Result:
    """The answer of :func:`synthesize` with everything measured on the way."""

    realizable: bool
    partition: Partition
    rounds: list[Round]
    strategy: Strategy | None = None
    counterexample: dict[str, Any] | None = None
    seconds: float = 0.0
    phases: dict[str, float] = field(default_factory=dict)

    @property
    def iterations(self) -> int:
        """Refinement rounds performed (rounds whose partition was refined)."""
        return len(self.rounds) - 1

    def to_json(self) -> dict[str, Any]:
        """The ``solve --json`` object (CONTRACT §5 fields first)."""
        last = self.rounds[-1]
        out: dict[str, Any] = {
            "realizable": self.realizable,
            "iterations": self.iterations,
            "partition_size": len(self.partition),
            "seconds": round(self.seconds, 6),
            "abstract_game": {
                "states": last.target_states + last.agent_states,
                "belief_states": last.target_states,
                "agent_states": last.agent_states,
                "edges": last.edges,
            },
            "time": {k: round(v, 6) for k, v in self.phases.items()},
            "rounds": [r.to_json() for r in self.rounds],
            "partition": self.partition.to_lists(),
        }
        if self.strategy is not None:
            out["strategy_nodes"] = len(self.strategy)
        if self.counterexample is not None:
            out["counterexample"] = self.counterexample
        return out


def concrete_counterexample(d_graph: PropagationGraph) -> dict[str, Any]:
    """The target's winning strategy in the belief-set game, from a concretizable D.

    Nodes are concrete belief states ``(agent, belief)``; at each the target makes its
    ``observation`` (``seen:<t>`` or ``unseen``) and ``next`` maps each agent move to
    the next node; ``violates`` marks states that break a safety guarantee.
    """
    abstract = d_graph.cex.solved.abstract
    game = abstract.game
    nodes = []
    for d in range(len(d_graph)):
        a = d_graph.agent(d)
        node: dict[str, Any] = {"agent": a, "belief": bitset.to_list(d_graph.belief[d])}
        move = d_graph.move[d]
        if move is None:
            node["violates"] = True
        else:
            node["observation"] = observation_key(move.observation)
            v = move.agent_state
            moves = [abstract.target_states[w][0] for w in abstract.agent_succ[v]]
            node["next"] = {str(m): s for m, s in zip(moves, d_graph.succ[d], strict=True)}
        nodes.append(node)
    return {"initial": 0, "target_initial": game.target_initial, "nodes": nodes}


def synthesize(
    game: SurveillanceGame,
    spec: Spec,
    partition: Partition | None = None,
    *,
    max_rounds: int | None = None,
    time_limit: float | None = None,
    exact_budget: int | None = 50_000,
) -> Result:
    """Run CEGAR until a strategy or a concrete counterexample is found.

    The partition of singletons is the finest refinement there is, and its abstract
    game is the exact belief-set game; an abstract game can nonetheless outgrow it.
    So whenever the abstract game grows past ``exact_budget`` target states, the exact
    game is explored with that budget first, and solved directly if it fits (the
    answer is the same, Theorem 1 with the identity abstraction). The budget doubles
    each time the exact game does not fit.
    """
    spec.check_labels(game)
    model = BeliefModel(game)
    q = partition if partition is not None else Partition.respecting_labels(game)
    finest = Partition.singletons(game.n_target)
    budget = exact_budget
    start = time.perf_counter()
    phases = {"build": 0.0, "solve": 0.0, "analyse": 0.0, "refine": 0.0}
    rounds: list[Round] = []
    while True:
        t0 = time.perf_counter()
        abstract = build_abstract_game(game, q)
        if budget is not None and q != finest and len(abstract.target_states) > budget:
            try:
                abstract = build_abstract_game(game, finest, limit=budget)
                log.info("the exact game fits in %d states: solving it directly", budget)
                q = finest
            except GameTooLargeError:
                budget *= 2
        t1 = time.perf_counter()
        solved = solve_abstract_game(abstract, spec)
        t2 = time.perf_counter()
        rnd = Round(
            partition=q,
            target_states=len(abstract.target_states),
            agent_states=len(abstract.agent_states),
            edges=abstract.n_edges,
            realizable=solved.realizable,
        )
        rnd.seconds = {"build": t1 - t0, "solve": t2 - t1}
        rounds.append(rnd)
        phases["build"] += t1 - t0
        phases["solve"] += t2 - t1
        log.info(
            "round %d: %d blocks, %d abstract states, %d edges, agent %s",
            len(rounds),
            len(q),
            rnd.target_states,
            rnd.edges,
            "wins" if solved.realizable else "loses",
        )
        if solved.realizable:
            strategy = extract_strategy(solved)
            t3 = time.perf_counter()
            rnd.seconds["extract"] = t3 - t2
            phases["solve"] += t3 - t2
            return Result(
                True,
                q,
                rounds,
                strategy=strategy,
                seconds=time.perf_counter() - start,
                phases=phases,
            )
        cex = AbstractCounterexample(solved)
        analysis = general.analyse(cex, model)
        t3 = time.perf_counter()
        phases["analyse"] += t3 - t2
        rnd.seconds["analyse"] = t3 - t2
        rnd.counterexample = {"propagated": len(analysis.d_graph), "kind": analysis.kind}
        if analysis.concretizable:
            return Result(
                False,
                q,
                rounds,
                counterexample=concrete_counterexample(analysis.d_graph),
                seconds=time.perf_counter() - start,
                phases=phases,
            )
        rnd.counterexample["witnesses"] = len(analysis.witnesses)
        rnd.counterexample["path"] = max(w.size for w in analysis.witnesses)
        if max_rounds is not None and len(rounds) > max_rounds:
            raise RoundLimitError(f"no answer after {max_rounds} refinement rounds")
        if time_limit is not None and time.perf_counter() - start > time_limit:
            raise RoundLimitError(f"no answer within {time_limit:g} s")
        q_next, how = general.refine(q, model, analysis)
        t4 = time.perf_counter()
        phases["refine"] += t4 - t3
        rnd.seconds["refine"] = t4 - t3
        rnd.counterexample["split"] = how
        log.info("refined (%s, %s): %d -> %d blocks", analysis.kind, how, len(q), len(q_next))
        q = q_next
