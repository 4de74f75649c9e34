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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from surveillance_synth import inner_loops
from surveillance_synth.abstraction.abstract_game import (
    AbstractGame,
    CompiledExplorer,
    GameTooLargeError,
    build_abstract_game,
)
from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.model.belief import UNSEEN, BeliefModel
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import Spec
from surveillance_synth.refinement import general
from surveillance_synth.refinement.abstract_counterexample import AbstractCounterexample
from surveillance_synth.refinement.budget import Budget, BudgetSpent, Status
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.refinement.propagation import PropagationGraph
from surveillance_synth.solve.encoding import extract_strategy, solve_abstract_game
from surveillance_synth.solve.strategy import Strategy

log = logging.getLogger(__name__)


class RoundLimitError(RuntimeError):
    """The refinement loop reached its round, time or state limit without an answer.

    ``stats`` is the ``solve --json`` object of the run so far (``"realizable": null``).
    """

    def __init__(self, message: str, stats: dict[str, Any] | None = None) -> None:
        super().__init__(message)
        self.stats = stats if stats is not None else {"realizable": None, "limit": message}


@dataclass
class Round:
    """Statistics of one round of the loop."""

    partition: Partition
    target_states: int
    agent_states: int
    edges: int
    realizable: bool
    counterexample: dict[str, Any] | None = None  # what the round's analysis found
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
    counterexample: ConcreteCounterexample | None = None
    seconds: float = 0.0
    phases: dict[str, float] = field(default_factory=dict)
    path: str = "refinement"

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
            "path": self.path,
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
            out["counterexample"] = self.counterexample.to_json()
        return out


def concrete_counterexample(d_graph: PropagationGraph) -> ConcreteCounterexample:
    """The target's winning strategy in the belief-set game, from a concretizable D.

    Nodes are the concrete belief states of D; at each the target makes the observation
    of its move and each agent move leads to the next node; a node without a move
    violates a safety guarantee.
    """
    abstract = d_graph.cex.solved.abstract
    cex = ConcreteCounterexample(target_initial=abstract.game.target_initial)
    for d in range(len(d_graph)):
        move = d_graph.move[d]
        if move is None:
            cex.add(d_graph.agent(d), d_graph.belief[d], violates=True)
            continue
        moves = [abstract.target_states[w][0] for w in abstract.agent_succ[move.agent_state]]
        obs = None if move.observation == UNSEEN else move.observation
        cex.add(
            d_graph.agent(d), d_graph.belief[d], obs, dict(zip(moves, d_graph.succ[d], strict=True))
        )
    return cex


#: The race's exchange rate: the exact path may explore this many belief states for
#: each unit of refinement work (a belief state built in a round; a node of D propagated
#: counts :data:`D_NODE_WORK`). Work, not seconds, so the same input takes the same path and gives
#: the same strategy file; 4 because the exact path's answer is certain and its cost
#: predictable, refinement's neither.
EXACT_RATE = 4
#: Units of refinement work per node of D propagated (Python, about ten times slower
#: per node than building a state).
D_NODE_WORK = 10
#: The race explores the exact game up to this many belief states (about 2.5 GB) unless
#: ``max_states`` says otherwise.
EXACT_CAP = 16_000_000


def synthesize(
    game: SurveillanceGame,
    spec: Spec,
    partition: Partition | None = None,
    *,
    max_rounds: int | None = None,
    time_limit: float | None = None,
    max_states: int | None = None,
    exact_budget: int | None = 250_000,
    observer: Callable[[Status], None] | None = None,
    started: float | None = None,
) -> Result:
    """Run CEGAR until a strategy or a concrete counterexample is found.

    The partition of singletons is the finest refinement there is, and its abstract
    game is the exact belief-set game (Theorem 1 with the identity abstraction). So the
    loop races it, without threads and by work rather than time (deterministic): once
    refinement has done ``exact_budget`` / :data:`EXACT_RATE` units of work (belief
    states built, nodes of D propagated), or as soon as an abstract game has more
    states than that, the exact game is explored with that budget and, if it fits,
    solved directly; if
    not, the budget doubles, up to :data:`EXACT_CAP` (or ``max_states``). The exact
    exploration is resumed, not redone, so a user waits little longer than the faster
    of the two paths (``exact_budget`` None: refinement only).
    ``Result.path`` says which answered.

    ``time_limit`` (seconds) and ``max_states`` (belief states of any one game) are
    checked inside every phase; running out raises :class:`RoundLimitError`, whose
    ``stats`` hold the figures so far. ``observer`` sees the run's :class:`Status`;
    ``started`` (a ``time.perf_counter()`` reading) is when the time limit began to
    run, by default now.
    """
    spec.check_labels(game)
    model = BeliefModel(game)
    q = partition if partition is not None else Partition.respecting_labels(game)
    finest = Partition.singletons(game.n_target)
    budget = exact_budget
    cap = EXACT_CAP if max_states is None else max_states
    if budget is not None:
        budget = min(budget, cap)
    meter = Budget(time_limit=time_limit, max_states=max_states, observer=observer)
    if started is not None:
        meter.status.started = started
    start = meter.status.started
    phases = {"build": 0.0, "solve": 0.0, "analyse": 0.0, "refine": 0.0, "exact": 0.0}
    rounds: list[Round] = []
    path = "refinement"
    work = 0

    def stats(message: str) -> dict[str, Any]:
        last = rounds[-1] if rounds else None
        return {
            "realizable": None,
            "limit": message,
            "iterations": max(0, len(rounds) - 1),
            "partition_size": len(q),
            "seconds": round(time.perf_counter() - start, 6),
            "path": path,
            "phase": meter.status.phase,
            "states_so_far": meter.status.states,
            "abstract_game": None
            if last is None
            else {"belief_states": last.target_states, "agent_states": last.agent_states},
            "time": {k: round(v, 6) for k, v in phases.items()},
            "rounds": [r.to_json() for r in rounds],
        }

    explorer: list[CompiledExplorer] = []

    def try_exact(limit: int) -> AbstractGame | None:
        """The exact game if it has at most ``limit`` belief states (explored once)."""
        meter.enter("exact", path="exact")
        t0 = time.perf_counter()
        try:
            if inner_loops.load() is None:
                try:
                    return build_abstract_game(game, finest, limit=limit, progress=meter.check)
                except GameTooLargeError:
                    return None
            if not explorer:
                explorer.append(CompiledExplorer(game, finest))
            found = explorer[0].run(limit, progress=meter.check)
            if found is None:
                log.info("the exact game has more than %d belief states", limit)
            return found
        finally:
            phases["exact"] += time.perf_counter() - t0
            meter.status.path = "refinement"

    try:
        while True:
            meter.enter("build", round=len(rounds) + 1, blocks=len(q))
            t0 = time.perf_counter()
            exact_before = phases["exact"]
            abstract: AbstractGame | None = None
            if budget is not None and q != finest and work * EXACT_RATE >= budget:
                budget = min(cap, max(budget, work * EXACT_RATE))
                abstract = try_exact(budget)
                budget = None if abstract is not None else _double(budget, cap)
            if abstract is None:
                abstract = build_abstract_game(game, q, progress=meter.check)
                size = abstract.n_target_states
                if budget is not None and q != finest and size > budget:
                    abstract = try_exact(min(max(budget, size), cap)) or abstract
                    budget = _double(min(max(budget, size), cap), cap)
            if abstract.partition == finest and q != finest:
                log.info("the exact game fits: solving it directly")
                q = finest
            if q == finest:
                path = meter.status.path = "exact"
            t1 = time.perf_counter()
            meter.enter("solve")
            solved = solve_abstract_game(abstract, spec, check=meter.check)
            t2 = time.perf_counter()
            rnd = Round(
                partition=q,
                target_states=abstract.n_target_states,
                agent_states=abstract.n_agent_states,
                edges=abstract.n_edges,
                realizable=solved.realizable,
            )
            exact_spent = phases["exact"] - exact_before
            rnd.seconds = {"build": t1 - t0 - exact_spent, "exact": exact_spent, "solve": t2 - t1}
            work += rnd.target_states
            rounds.append(rnd)
            phases["build"] += t1 - t0 - exact_spent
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
                    path=path,
                )
            meter.enter("analyse")
            cex = AbstractCounterexample(solved)
            analysis = general.analyse(cex, model, check=meter.check)
            t3 = time.perf_counter()
            phases["analyse"] += t3 - t2
            rnd.seconds["analyse"] = t3 - t2
            rnd.counterexample = {"propagated": len(analysis.d_graph), "kind": analysis.kind}
            work += D_NODE_WORK * len(analysis.d_graph)
            if analysis.concretizable:
                return Result(
                    False,
                    q,
                    rounds,
                    counterexample=concrete_counterexample(analysis.d_graph),
                    seconds=time.perf_counter() - start,
                    phases=phases,
                    path=path,
                )
            rnd.counterexample["witnesses"] = len(analysis.witnesses)
            rnd.counterexample["path"] = max(w.size for w in analysis.witnesses)
            if max_rounds is not None and len(rounds) > max_rounds:
                message = f"no answer after {max_rounds} refinement rounds"
                raise RoundLimitError(message, stats(message))
            meter.enter("refine")
            q_next, how = general.refine(q, model, analysis)
            t4 = time.perf_counter()
            phases["refine"] += t4 - t3
            rnd.seconds["refine"] = t4 - t3
            rnd.counterexample["split"] = how
            log.info("refined (%s, %s): %d -> %d blocks", analysis.kind, how, len(q), len(q_next))
            q = q_next
    except BudgetSpent as exc:
        raise RoundLimitError(str(exc), stats(str(exc))) from None


def _double(budget: int, cap: int) -> int | None:
    """The next exact budget, or None once it has reached ``cap``."""
    if budget >= cap:
        return None
    return min(2 * budget, cap)
