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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from surveillance_synth.abstraction.abstract_game import AbstractGame
from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.errors import LimitReached
from surveillance_synth.model.belief import UNSEEN, BeliefModel
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import Spec
from surveillance_synth.refinement import counterexample_analysis
from surveillance_synth.refinement.abstract_counterexample import AbstractCounterexample
from surveillance_synth.refinement.antichain_race import AntichainRace
from surveillance_synth.refinement.budget import Budget, BudgetSpent, Status, peak_memory
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.refinement.counterexample_analysis import Analysis
from surveillance_synth.refinement.exact_race import ExactRace
from surveillance_synth.refinement.phase_timer import Phase, PhaseTimer
from surveillance_synth.refinement.propagation import PropagationGraph
from surveillance_synth.solve.solved_game import (
    SolvedGame,
    extract_strategy,
    safety_allowance,
    solve_abstract_game,
)
from surveillance_synth.solve.strategy import Strategy

# Everything a round may need is imported here, before any solve starts: a module
# imported during a solve defines its dataclasses by exec'ing their methods' source, and
# a Ctrl-C that lands in such an exec leaves CPython 3.11 marked as killed by SIGINT, so
# the process died by the signal after the program had answered "interrupted" (130).

log = logging.getLogger(__name__)


class RoundLimitError(LimitReached, RuntimeError):
    """The refinement loop reached its round, time or state limit without an answer.

    ``stats`` is the ``solve --json`` object of the run so far (``"realizable": null``).
    """

    def __init__(self, message: str, stats: dict[str, Any] | None = None) -> None:
        super().__init__(message)
        self.stats = stats if stats is not None else {"realizable": None, "limit": message}


@dataclass
class Round:
    """Statistics of one round of the loop.

    ``target_states`` counts the round's target states ``(a, A)``, the belief states
    where the target moves (JSON: ``abstract_states`` here, ``belief_states`` in
    ``abstract_game``); ``counterexample_stats`` is what the round's analysis found
    (JSON: ``counterexample``), ``seconds`` its phases (:class:`PhaseTimer`).
    """

    partition: Partition
    target_states: int
    agent_states: int
    edges: int
    realizable: bool
    counterexample_stats: dict[str, Any] | None = None
    seconds: dict[str, float] = field(default_factory=dict)

    @classmethod
    def of(cls, abstract: AbstractGame, realizable: bool, seconds: dict[str, float]) -> Round:
        """The round that solved ``abstract``, with its phases' ``seconds``."""
        return cls(
            partition=abstract.partition,
            target_states=abstract.n_target_states,
            agent_states=abstract.n_agent_states,
            edges=abstract.n_edges,
            realizable=realizable,
            seconds=seconds,
        )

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
        if self.counterexample_stats is not None:
            out["counterexample"] = self.counterexample_stats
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
    peak_memory: int = 0  # bytes: the process's peak resident memory at the answer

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
            "peak_memory_mb": round(self.peak_memory / 2**20, 1),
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


def synthesize(
    game: SurveillanceGame,
    spec: Spec,
    partition: Partition | None = None,
    *,
    max_rounds: int | None = None,
    time_limit: float | None = None,
    max_states: int | None = None,
    max_memory: int | None = None,
    exact_budget: int | None = 250_000,
    observer: Callable[[Status], None] | None = None,
    started: float | None = None,
    antichains: bool = True,
) -> Result:
    """Run CEGAR until a strategy or a concrete counterexample is found.

    Each round builds α_Q(G), solves it, and either extracts the agent's strategy or
    analyses the target's counterexample: concretizable, it is the answer; spurious, it
    refines Q. The exact belief-set game (:mod:`.exact_race`, from ``exact_budget`` belief
    states; None: not) and, with ``antichains`` and no ``partition``, the antichain engine
    (:mod:`.antichain_race`, ``GF pK`` specs) race the rounds; ``Result.path`` says which
    answered. ``time_limit`` (s), ``max_states`` (of any one game), ``max_memory`` (peak
    bytes) are checked in every phase: :class:`RoundLimitError`, its ``stats`` the
    figures so far. ``observer`` sees the :class:`Status`; ``started``: the limit's start.
    """
    spec.check_labels(game)
    model = BeliefModel(game)
    q = partition if partition is not None else Partition.respecting_labels(game)
    status = Status() if started is None else Status(started=started)
    meter = Budget(time_limit, max_states, max_memory, observer, status)
    timer = PhaseTimer()
    allowance = safety_allowance(game, spec)  # past a G guarantee nothing is explored
    race = ExactRace(game, exact_budget, max_states, meter, timer, allowance=allowance)
    rival = AntichainRace(game, spec, meter, timer, enabled=antichains and partition is None)
    race.during = _turns_within(rival, timer, meter)
    rounds: list[Round] = []

    def answer(realizable: bool, **proof: Any) -> Result:  # proof: strategy or counterexample
        return Result(
            realizable, q, rounds, **proof, seconds=meter.status.elapsed, phases=timer.total,
            path=race.path, peak_memory=peak_memory(),
        )  # fmt: skip

    def stopped(message: str) -> RoundLimitError:
        return RoundLimitError(message, _limit_stats(message, rounds, q, race, meter, timer))

    try:
        while True:
            if found := _rival_turn(rival, race.work, timer, meter):
                return found
            meter.enter("build", round=len(rounds) + 1, blocks=len(q))
            seconds = timer.new_round()
            with timer.phase(Phase.BUILD):
                abstract = race.build(q)
            q = abstract.partition  # the finest one when the race's exact game is used
            meter.enter("solve")
            with timer.phase(Phase.SOLVE):
                solved = solve_abstract_game(abstract, spec, check=meter.check)
            rnd = Round.of(abstract, solved.realizable, seconds)
            rounds.append(rnd)
            _log_round(len(rounds), rnd)
            if solved.realizable:
                with timer.phase(Phase.EXTRACT, counted_as=Phase.SOLVE):
                    strategy = extract_strategy(solved)
                return answer(True, strategy=strategy)
            analysis, cex_stats = _analysed_round(solved, model, meter, timer, race)
            rnd.counterexample_stats = cex_stats
            if analysis.concretizable:
                return answer(False, counterexample=concrete_counterexample(analysis.d_graph))
            if max_rounds is not None and len(rounds) > max_rounds:
                raise stopped(f"no answer after {max_rounds} refinement rounds")
            q = _refined(q, model, analysis, cex_stats, meter=meter, timer=timer)
    except _AntichainsAnswered as done:
        return done.result
    except BudgetSpent as exc:
        raise stopped(str(exc)) from None
    finally:
        rival.cancel()


def _refined(
    q: Partition,
    model: BeliefModel,
    analysis: Analysis,
    cex_stats: dict[str, Any],
    *,
    meter: Budget,
    timer: PhaseTimer,
) -> Partition:
    """The partition refined by a spurious counterexample's analysis (Section V-B)."""
    meter.enter("refine")
    with timer.phase(Phase.REFINE):
        q_next, how = _refine(q, model, analysis)
    cex_stats["split"] = how
    log.info("refined (%s, %s): %d -> %d blocks", analysis.kind, how, len(q), len(q_next))
    return q_next


class _AntichainsAnswered(Exception):  # noqa: N818 (a control-flow signal, not an error)
    """The antichains answered in a turn inside a round: the round is dropped."""

    def __init__(self, result: Result) -> None:
        super().__init__("the antichains answered")
        self.result = result


def _turns_within(rival: AntichainRace, timer: PhaseTimer, meter: Budget) -> Callable[[int], None]:
    """The antichains' turns at the builders' progress checks, inside long rounds.

    Told the refinement work so far (:attr:`.exact_race.ExactRace.during`); raises
    :class:`_AntichainsAnswered` with their answer once they have one with its proof.
    """

    def during(work: int) -> None:
        if rival.running and (found := _rival_turn(rival, work, timer, meter)) is not None:
            raise _AntichainsAnswered(found)

    return during


def _rival_turn(rival: AntichainRace, work: int, timer: PhaseTimer, meter: Budget) -> Result | None:
    """The antichains' turn in the race; their answer when they have a proof.

    A strategy or a counterexample, as one round over the partition of singletons whose
    belief states are the winning family's maximal beliefs or the counterexample's nodes.
    """
    outcome = rival.turn(work)
    if outcome is None:
        return None
    solution, proof = outcome
    if proof is None:
        log.info("antichains: unrealizable; the rounds look for the counterexample")
        return None
    realizable = isinstance(proof, Strategy)
    game = rival.game
    q = Partition.singletons(game.n_target)
    size = sum(len(x) for x in solution.z) if realizable else len(proof)
    rnd = Round(
        partition=q, target_states=size, agent_states=0, edges=0, realizable=realizable,
        seconds={"antichains": rival.seconds},
    )  # fmt: skip
    found = {"strategy": proof} if isinstance(proof, Strategy) else {"counterexample": proof}
    return Result(
        realizable, q, [rnd], **found, seconds=meter.status.elapsed, phases=timer.total,
        path="antichains", peak_memory=peak_memory(),
    )  # fmt: skip


def _log_round(number: int, rnd: Round) -> None:
    log.info(
        "round %d: %d blocks, %d abstract states, %d edges, agent %s",
        number,
        len(rnd.partition),
        rnd.target_states,
        rnd.edges,
        "wins" if rnd.realizable else "loses",
    )


def _limit_stats(  # noqa: PLR0917 (the run's state, as synthesize holds it)
    message: str,
    rounds: list[Round],
    q: Partition,
    race: ExactRace,
    meter: Budget,
    timer: PhaseTimer,
) -> dict[str, Any]:
    """The ``solve --json`` object of a run stopped by a limit (``"realizable": null``)."""
    last = rounds[-1] if rounds else None
    return {
        "realizable": None,
        "limit": message,
        "iterations": max(0, len(rounds) - 1),
        "partition_size": len(q),
        "seconds": round(meter.status.elapsed, 6),
        "path": meter.status.path,  # the exact race's, or the antichains' when stopped there
        "phase": meter.status.phase,
        "states_so_far": meter.status.states,
        "abstract_game": None
        if last is None
        else {"belief_states": last.target_states, "agent_states": last.agent_states},
        "time": {k: round(v, 6) for k, v in timer.total.items()},
        "peak_memory_mb": round(peak_memory() / 2**20, 1),
        "rounds": [r.to_json() for r in rounds],
    }


def _analysed_round(
    solved: SolvedGame, model: BeliefModel, meter: Budget, timer: PhaseTimer, race: ExactRace
) -> tuple[Analysis, dict[str, Any]]:
    """Section V: the abstract counterexample propagated, and its figures for the round."""
    meter.enter("analyse")
    with timer.phase(Phase.ANALYSE):
        analysis = _analyse(solved, model, race.analysing())
    race.count_propagated(len(analysis.d_graph))
    stats: dict[str, Any] = {"propagated": len(analysis.d_graph), "kind": analysis.kind}
    if not analysis.concretizable:
        stats["witnesses"] = len(analysis.witnesses)
        stats["path"] = max(w.size for w in analysis.witnesses)
    return analysis, stats


def _analyse(solved: SolvedGame, model: BeliefModel, check: Callable[[], None]) -> Analysis:
    """Section IV-V's analysis of the abstract counterexample of ``solved``."""
    return counterexample_analysis.analyse(AbstractCounterexample(solved), model, check=check)


def _refine(q: Partition, model: BeliefModel, analysis: Analysis) -> tuple[Partition, str]:
    """The refined partition (and how it was split) for a spurious counterexample."""
    return counterexample_analysis.refine(q, model, analysis)
