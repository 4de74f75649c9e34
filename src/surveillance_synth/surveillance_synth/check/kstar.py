"""The least K: the smallest uncertainty bound a strategy can guarantee (Sections II-C, V).

``p_K`` holds at a belief state when at most K cells of the belief (distinct
``target.cells``, CONTRACT §3) are out of sight; the larger K, the weaker the
predicate, so for a specification form in which K appears only in ``p{K}`` atoms
(``G p{K}``, ``GF p{K} & GF goal``, ...) realizability is monotone in K.
:func:`least_k` finds the least K by bisection over ``1 ..`` the number of cells
with the refinement loop, and proves the answer both ways: a strategy at K, checked by
:func:`~surveillance_synth.check.verify.verify_strategy`, and the target's winning strategy (a
concrete counterexample) at K-1, checked by
:func:`~surveillance_synth.check.verify.verify_counterexample`; with no K up to the
number of cells the answer is None, proved by the counterexample there.

Before the bisection the lower end comes from the evasive target
(:mod:`~surveillance_synth.check.evasive_target`: a counterexample found without the whole
game, checked the same way) and is checked first with half the time and memory left.

An answer always comes back: when a check runs out of time or states, the bisection
stops and what it settled is kept, ``k_lower`` (one more than the largest K with a
counterexample, 1 if none) and ``k_upper`` (the smallest K with a strategy), each with
its proof checked; K* lies in ``[k_lower, k_upper]``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.check.evasive_target import evasive_result, explore
from surveillance_synth.check.verify import Verdict, verify_counterexample, verify_strategy
from surveillance_synth.formats.errors import InputError, SpecError
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import Spec, parse_spec
from surveillance_synth.refinement.budget import Budget
from surveillance_synth.refinement.loop import Result, RoundLimitError, synthesize

log = logging.getLogger(__name__)

#: The placeholder of K in a specification form.
PLACEHOLDER = "{K}"

#: Most seconds the evasive target's search may take (a quarter of the limit if less).
EVASION_SECONDS = 30.0
#: The share of the time and memory left that the check of the evasive lower end may take.
PROBE_SHARE = 0.5


def n_cells(game: SurveillanceGame) -> int:
    """The largest K worth trying: the distinct cells of ``target.cells`` (CONTRACT §3).

    ``p_K`` counts cells, so with ``K`` = that number it holds everywhere.
    """
    return len(set(game.target_cells)) if game.target_cells is not None else game.n_target


def spec_at(form: str, k: int) -> Spec:
    """The specification ``form`` with K = ``k`` (``{K}`` replaced, nothing else)."""
    if PLACEHOLDER not in form:
        raise SpecError(f"--spec-form: {form!r} has no {PLACEHOLDER} to put K in")
    if "p" + PLACEHOLDER not in form and "p_" + PLACEHOLDER not in form:
        raise SpecError(f"--spec-form: {PLACEHOLDER} must stand for K in p{PLACEHOLDER}")
    return parse_spec(form.replace(PLACEHOLDER, str(k)))


@dataclass
class Check:
    """One K tried: the answer, its seconds, and the proof's check."""

    k: int
    spec: str
    result: Result
    seconds: float
    verdict: Verdict | None = None

    def to_json(self) -> dict[str, Any]:
        """The check as a JSON object (the proof's size and whether it was verified)."""
        out: dict[str, Any] = {
            "k": self.k,
            "spec": self.spec,
            "realizable": self.result.realizable,
            "seconds": round(self.seconds, 6),
            "iterations": self.result.iterations,
            "initial_blocks": len(self.result.rounds[0].partition),
            "partition_size": len(self.result.partition),
        }
        if self.verdict is not None:
            out["verified"] = self.verdict.ok
            out["verify_message"] = self.verdict.message
        if self.result.strategy is not None:
            out["strategy_nodes"] = len(self.result.strategy)
        if self.result.counterexample is not None:
            out["counterexample_nodes"] = len(self.result.counterexample)
        return out


@dataclass
class LeastK:
    """The least K of a form, with the checks made and the two proofs.

    After a limit (``limit`` says which, in which check), ``k_star`` is None unless the
    bracket closed, and ``at``/``below`` are the proofs of ``k_upper``/``k_lower``.
    """

    form: str
    k_star: int | None
    checks: list[Check] = field(default_factory=list)
    at: Check | None = None  # the strategy at K* (at k_upper after a limit)
    below: Check | None = (
        None  # the counterexample at K*-1 (or at the number of cells when none works)
    )
    k_lower: int = 1
    k_upper: int | None = None
    limit: str | None = None
    #: wall seconds from the start to the answer: every check, the one a limit stopped
    #: included, and the two proofs' checks
    seconds: float = 0.0

    @property
    def proved(self) -> bool:
        """Whether both proofs there are to give were checked and hold."""
        proofs = [c for c in (self.at, self.below) if c is not None]
        return bool(proofs) and all(c.verdict is not None and c.verdict.ok for c in proofs)

    def to_json(self) -> dict[str, Any]:
        """The ``kstar --json`` object."""
        return {
            "form": self.form,
            "k_star": self.k_star,
            "k_lower": self.k_lower,
            "k_upper": self.k_upper,
            "limit": self.limit,
            "proved": self.proved,
            "strategy": None if self.at is None else self.at.to_json(),
            "counterexample": None if self.below is None else self.below.to_json(),
            "checks": [c.to_json() for c in self.checks],
            "seconds": round(self.seconds, 6),
        }


def least_k(
    game: SurveillanceGame,
    form: str,
    *,
    time_limit: float | None = None,
    max_states: int | None = None,
    max_memory: int | None = None,
    started: float | None = None,
    partition: Partition | None = None,
    bracket: tuple[int, int] | None = None,
) -> LeastK:
    """The least K for which ``form`` is realizable, by bisection, proved both ways.

    ``time_limit`` (seconds from ``started``, for all the checks), ``max_states``
    (belief states of any one game) and ``max_memory`` (bytes) bound the work; when a
    check runs out, the answer keeps the bracket settled so far (:class:`LeastK`,
    ``limit`` set). Every check starts from ``partition`` (the default partition when
    None). ``bracket`` ``(lo, hi)`` starts the bisection there (a run stopped by a
    limit, resumed): both ends are checked first, ``hi`` realizable and ``lo - 1`` not,
    so the answer stays proved; an end that does not hold raises :class:`InputError`.
    """
    started = time.perf_counter() if started is None else started
    spec_at(form, 1)  # the form is checked before any work
    done: dict[int, Check] = {}

    def check(k: int, share: float = 1.0) -> Check:  # share: of the time and memory left
        if k not in done:
            t0 = time.perf_counter()
            spec = spec_at(form, k)
            log.info("K=%d: checking %s", k, spec.text)
            until = (
                None
                if time_limit is None
                else time_limit - (1 - share) * (time_limit - (t0 - started))
            )  # the check's end: ``share`` of what is left
            result = synthesize(
                game,
                spec,
                partition,
                time_limit=until,
                max_states=max_states,
                max_memory=None if max_memory is None else int(max_memory * share),
                started=started,
            )
            done[k] = Check(k, spec.text, result, time.perf_counter() - t0)
            verdict = "realizable" if result.realizable else "unrealizable"
            log.info("K=%d: %s (%.2f s)", k, verdict, done[k].seconds)
        return done[k]

    def left() -> float | None:  # seconds of the time limit left
        return None if time_limit is None else time_limit - (time.perf_counter() - started)

    lo, hi = start_bracket(game, bracket)
    limit: str | None = None
    try:
        if bracket is not None:
            _check_bracket(check, lo, hi)
        lo = max(lo, _evasive_lower(game, form, done, left(), max_memory, partition=partition))
        if 1 < lo < hi:
            lo, hi = _probe(check, lo, hi)
        if not check(hi).result.realizable:
            lo = hi + 1  # no K works
        while lo < hi:  # invariant: realizable at hi; unrealizable below lo
            mid = (lo + hi) // 2
            if check(mid).result.realizable:
                hi = mid
            else:
                lo = mid + 1
    except RoundLimitError as exc:
        limit = str(exc)
        log.info("stopped by a limit: %s; K* is in [%d, %s]", limit, lo, hi)
    answer = _answer(game, form, done, limit)
    answer.seconds = time.perf_counter() - started
    return answer


def start_bracket(game: SurveillanceGame, bracket: tuple[int, int] | None) -> tuple[int, int]:
    """Where the search for K starts: ``bracket`` checked, or ``[1, cells]`` (Section V)."""
    most = n_cells(game)
    lo, hi = bracket or (1, most)
    if not 1 <= lo <= hi <= most:
        raise InputError(f"--bracket: expected 1 <= LO <= HI <= {most}, got {lo} {hi}")
    return lo, hi


def _answer(game: SurveillanceGame, form: str, done: dict[int, Check], limit: str | None) -> LeastK:
    """The bracket the checks ``done`` settle, its two ends proved (Section V)."""
    upper = min((k for k, c in done.items() if c.result.realizable), default=None)
    lower = 1 + max((k for k, c in done.items() if not c.result.realizable), default=0)
    closed = upper is not None and lower == upper
    answer = LeastK(
        form,
        upper if closed else None,
        at=None if upper is None else done[upper],
        below=done.get(lower - 1),
        k_lower=lower,
        k_upper=upper,
        limit=limit,
    )
    answer.checks = [done[k] for k in sorted(done)]
    for c, prove in ((answer.at, _prove_strategy), (answer.below, _prove_counterexample)):
        if c is not None and c.verdict is None:
            c.verdict = prove(game, spec_at(form, c.k), c.result)
    return answer


def _evasive_lower(
    game: SurveillanceGame,
    form: str,
    done: dict[int, Check],
    left: float | None,
    max_memory: int | None,
    *,
    partition: Partition | None = None,
) -> int:
    """A proved lower end from the evasive target (:mod:`.evasive_target`), 1 if none.

    Only for a form whose ``p{K}`` is a safety guarantee (a violation wins for the target
    whatever the rest of the spec asks); the search takes at most a quarter of the
    ``left`` seconds of the time limit (:data:`EVASION_SECONDS` at most). The
    counterexample at the bound minus one is checked against the exact game before it
    counts; it is recorded as that K's check.
    """
    most = n_cells(game)
    if not any(atom.k == most + 1 for atom in spec_at(form, most + 1).safety):
        return 1
    if left is not None and left <= 0:
        return 1
    t0 = time.perf_counter()
    share = EVASION_SECONDS if left is None else min(left / 4, EVASION_SECONDS)
    meter = Budget(share, max_memory=max_memory)
    evasion = explore(game, check=meter.check)
    bound, result = evasive_result(game, evasion, partition)  # as the checks' partition
    k = bound - 1
    if k < 1 or k in done:
        return 1
    spec = spec_at(form, k)
    check = Check(k, spec.text, result, time.perf_counter() - t0)
    assert result.counterexample is not None
    check.verdict = verify_counterexample(game, spec, result.counterexample)
    check.seconds = time.perf_counter() - t0
    if not check.verdict.ok:  # never a bound without its proof
        log.warning("evasive target at K=%d: %s", k, check.verdict.message)
        return 1
    done[k] = check
    log.info("K=%d: unrealizable, the evasive target wins (%.2f s)", k, check.seconds)
    return k + 1


def _probe(check: Callable[..., Check], lo: int, hi: int) -> tuple[int, int]:
    """The evasive lower end checked first, with :data:`PROBE_SHARE` of the time and memory.

    The evasive target is often the best one (K* is the lower end), and a check at K*
    is one realizable game where the bisection would spend several; a probe stopped by
    its share leaves the bracket as it was.
    """
    try:
        if check(lo, PROBE_SHARE).result.realizable:
            return lo, lo
    except RoundLimitError as exc:
        log.info("K=%d: the probe of the lower end stopped (%s)", lo, exc)
        return lo, hi
    return lo + 1, hi


def _check_bracket(check: Callable[[int], Check], lo: int, hi: int) -> None:
    """A given bracket's ends: ``hi`` realizable, ``lo - 1`` unrealizable (or ``lo`` is 1)."""
    if not check(hi).result.realizable:
        raise InputError(f"--bracket: {check(hi).spec} is unrealizable: {hi} is no upper end")
    if lo > 1 and check(lo - 1).result.realizable:
        raise InputError(f"--bracket: {check(lo - 1).spec} is realizable: {lo} is no lower end")


def _prove_strategy(game: SurveillanceGame, spec: Spec, result: Result) -> Verdict:
    assert result.strategy is not None
    return verify_strategy(game, result.strategy, spec)


def _prove_counterexample(game: SurveillanceGame, spec: Spec, result: Result) -> Verdict:
    assert result.counterexample is not None
    return verify_counterexample(game, spec, result.counterexample)
