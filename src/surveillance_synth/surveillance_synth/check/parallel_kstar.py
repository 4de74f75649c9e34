"""The least K with several checks at once: a k-ary search on a Dask cluster (Section V).

:func:`~surveillance_synth.check.kstar.least_k` bisects K with one check at a time.
With ``J`` worker threads, :func:`least_k_on` checks ``J`` values of K at once, each a
task (the refinement loop under the run's time, state and memory limits, on its
worker): the first round ``K`` = the number of cells and ``J - 1`` values splitting the
bracket evenly, every later round ``J`` values splitting ``[k_lower, k_upper]`` (one
value, the bisection's midpoint, when ``J`` is 1). Realizability is monotone in K, so
the rounds narrow the same bracket the bisection narrows, and the answer is the same:
K* with the strategy at K* and the counterexample at K*-1, each checked again here by
``verify``'s code (:func:`prove_again`) on this process's game, whichever worker
found it. After a limit, the bracket settled so far, its ends proved (as ``least_k``).
"""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING, Any

from surveillance_synth.check.kstar import (
    Check,
    LeastK,
    _answer,
    _check_bracket,
    _evasive_lower,
    spec_at,
    start_bracket,
)
from surveillance_synth.check.verify import verify_counterexample, verify_strategy
from surveillance_synth.refinement.budget import reset_peak_memory
from surveillance_synth.refinement.loop import RoundLimitError, synthesize

if TYPE_CHECKING:
    from surveillance_synth.abstraction.partition import Partition
    from surveillance_synth.check.cluster import Cluster
    from surveillance_synth.model.game import SurveillanceGame

log = logging.getLogger(__name__)


def prove_again(game: SurveillanceGame, answer: LeastK) -> None:
    """Check an answer's strategy and counterexample on ``game`` (its verdicts replaced)."""
    if answer.at is not None:
        strategy = answer.at.result.strategy
        assert strategy is not None
        answer.at.verdict = verify_strategy(game, strategy, spec_at(answer.form, answer.at.k))
    if answer.below is not None:
        cex = answer.below.result.counterexample
        assert cex is not None
        spec = spec_at(answer.form, answer.below.k)
        answer.below.verdict = verify_counterexample(game, spec, cex)


def check_task(
    game: SurveillanceGame,
    form: str,
    k: int,
    limits: dict[str, Any],
) -> Check | str:
    """One K checked on a worker: its :class:`Check`, or a limit's message.

    ``limits``: ``deadline`` (wall-clock seconds since the epoch, or None),
    ``max_states``, ``max_memory`` (bytes, this worker process's) and ``partition``.
    """
    reset_peak_memory()  # this task's memory bound, not an earlier task's on this worker
    t0 = time.perf_counter()
    deadline = limits.get("deadline")
    remaining = None if deadline is None else max(1e-6, deadline - time.time())
    spec = spec_at(form, k)
    try:
        result = synthesize(
            game,
            spec,
            limits.get("partition"),
            time_limit=remaining,
            max_states=limits.get("max_states"),
            max_memory=limits.get("max_memory"),
            started=t0,
        )
    except RoundLimitError as exc:
        return str(exc)
    return Check(k, spec.text, result, time.perf_counter() - t0)


def spread(lo: int, hi: int, n: int) -> list[int]:
    """``n`` values of K in ``[lo, hi - 1]`` splitting ``[lo, hi]`` evenly (sorted).

    One value is the bisection's midpoint ``(lo + hi) // 2``; a bracket with at most
    ``n`` values below ``hi`` has them all.
    """
    if n <= 0 or lo >= hi:
        return []
    if hi - lo <= n:
        return list(range(lo, hi))
    return sorted({lo + (hi - lo) * i // (n + 1) for i in range(1, n + 1)})


def least_k_on(
    cluster: Cluster,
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
    """The least K for ``form``, checks run as tasks on ``cluster``, proved here.

    The arguments are :func:`~surveillance_synth.check.kstar.least_k`'s (``max_memory``
    bounds each check's worker process); the answer is the same. The evasive target's
    lower end (:mod:`.evasive_target`, proved) is found in this process before the rounds.
    """
    started = time.perf_counter() if started is None else started
    spec_at(form, 1)
    lo, hi = start_bracket(game, bracket)
    left = None if time_limit is None else time_limit - (time.perf_counter() - started)
    limits = {
        "deadline": None if left is None else time.time() + left,
        "max_states": max_states,
        "max_memory": max_memory,
        "partition": partition,
    }
    # the game goes with every task (not scattered once: data scattered to a worker
    # that dies is lost, and the task could not run again elsewhere)
    rounds = _Rounds(cluster, game, form, limits)
    limit: str | None = None
    if bracket is not None:
        limit = rounds.check([hi] + ([lo - 1] if lo > 1 else []))
        if limit is None:
            _check_bracket(rounds.done.__getitem__, lo, hi)
    probe: list[int] = []
    if limit is None:  # the evasive target's proved lower end, found here (it is cheap)
        left = None if time_limit is None else time_limit - (time.perf_counter() - started)
        lo = max(lo, _evasive_lower(game, form, rounds.done, left, max_memory, partition=partition))
        probe = [lo] if 1 < lo < hi else []  # often K* itself: checked in the first round
    width = cluster.threads
    while limit is None:
        ks = [*spread(lo, hi, width - 1), hi] if hi not in rounds.done else spread(lo, hi, width)
        ks, probe = [*probe, *ks], []
        if not ks:
            break
        limit = rounds.check(ks)
        done = rounds.done
        if hi in done and not done[hi].result.realizable:
            lo = hi + 1  # no K works
            break
        hi = min((k for k, c in done.items() if c.result.realizable), default=hi)
        lo = max(lo, 1 + max((k for k, c in done.items() if not c.result.realizable), default=0))
    if limit is not None:
        log.info("stopped by a limit: %s; K* is in [%d, %s]", limit, lo, hi)
    answer = _answer(game, form, rounds.done, limit)
    answer.seconds = time.perf_counter() - started
    return answer


class _Rounds:
    """The checks made so far, and a round of them run at once on the cluster."""

    def __init__(self, cluster: Cluster, game: Any, form: str, limits: dict[str, Any]) -> None:
        self.cluster, self.game, self.form, self.limits = cluster, game, form, limits
        self.done: dict[int, Check] = {}

    def check(self, ks: list[int]) -> str | None:
        """Check every K of ``ks`` not checked yet, at once; the first limit's message."""
        from surveillance_synth.check.cluster import results  # noqa: PLC0415

        wanted = [k for k in dict.fromkeys(ks) if k not in self.done]
        log.info("checking K = %s at once", ", ".join(map(str, wanted)))
        futures = {
            self.cluster.submit(check_task, self.game, self.form, k, self.limits): k for k in wanted
        }
        limit: str | None = None
        for _, answer in results(self.cluster, futures):
            if isinstance(answer, str):
                limit = limit or answer
                continue
            self.done[answer.k] = answer
            verdict = "realizable" if answer.result.realizable else "unrealizable"
            log.info("K=%d: %s (%.2f s)", answer.k, verdict, answer.seconds)
        return limit
