"""The race of refinement against the belief-set game's antichains, run by work, not time.

For a spec with a ``GF pK`` guarantee the refinement loop
(:func:`surveillance_synth.refinement.loop.synthesize`) races the antichain engine
(:mod:`surveillance_synth.solve.antichains`): refinement is fast where a coarse partition
suffices (the paper's examples), antichains where ``GF pK`` drives the partition towards
singletons. Neither is known in advance, so both run, taking turns by work, as the exact
race does (:mod:`.exact_race`): refinement first, alone for :data:`HEAD_START` units of
its work (a round's belief states, D's nodes); then, before each round and at the
builders' progress checks inside one (:attr:`.exact_race.ExactRace.during`: a round's
states count as they are built, the exact game's at :data:`~.exact_race.EXACT_RATE` a
unit), the antichains catch up until they have done as much work as refinement beyond
the head start, in time (their work, bytes of beliefs handled and a cost per operation,
is :data:`ANTICHAIN_RATE` times as fast). The first to answer answers. A user waits about
twice as long as the faster path at most (a long round no longer delays the
antichains), the quick answers stay refinement's, and since
turns are counted in work, not seconds, the same input takes the same path and gives
the same strategy file on any machine, however loaded.

The engine runs in a thread that only ever runs while the loop waits for it (a
coroutine: one of the two runs at a time, and each turn ends at the engine's own check,
so no state is shared while both run). It stops for good when it answers, when it steps
aside (:class:`~surveillance_synth.errors.Unsuited`; an unrealizable spec with
assumptions, whose counterexample it does not build), or when the loop is done.
"""

from __future__ import annotations

import logging
import threading
import time

from surveillance_synth.errors import Unsuited
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import Spec
from surveillance_synth.refinement.budget import Budget, BudgetSpent
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.refinement.phase_timer import Phase, PhaseTimer
from surveillance_synth.solve.antichains import Solution, solve_by_antichains
from surveillance_synth.solve.strategy import Strategy

log = logging.getLogger(__name__)

#: Refinement work (:attr:`~.exact_race.ExactRace.work`) done alone before the antichains
#: start: a tenth of a second of rounds or less, in which refinement answers the paper's
#: examples with their coarse partitions (a few thousand units) before the antichains
#: load their kernels (a few tenths of a second). 250 000 (a second of rounds) left the
#: antichains waiting on maps of 10x10 and 12x12, where they answer `GF p1` in seconds
#: and refinement does not (bench/synth.md, "Issue 30": 18 of 18 within 5 s at 20 000).
HEAD_START = 20_000
#: Units of the antichains' work (:meth:`~surveillance_synth.solve.antichains.families.
#: BeliefFamilies.done`: bytes of beliefs handled and 27 000 an operation) per unit of
#: refinement work: about the ratio of their speeds, so that each gets about half the
#: time. The antichains do about 900M units a second on the bench's maps of sides 10-15
#: (600M before their merges were one kernel call), refinement 750 000 to 1.1M on the
#: long races (bench/synth.md, "Issue 30, fourth pass"): the antichains get 50-60% of
#: the time. Bytes alone (the measure before, at 80 to a unit) went from 12M to 643M a
#: second and gave the antichains a quarter to a tenth of the time where they were the
#: faster path.
ANTICHAIN_RATE = 1200.0


class _Cancelled(Exception):  # noqa: N818 (a control-flow signal, not an error)
    """The loop is done with the engine: its thread unwinds."""


Proof = Strategy | ConcreteCounterexample


class AntichainRace:
    """The antichain engine's side of the race: a coroutine the loop gives turns to.

    :meth:`turn` runs the engine until its work catches up with refinement's, and returns
    its solution and proof once it has one. ``running`` is False once the engine has
    stopped for good, and from the start unless ``enabled`` and the spec has a ``GF pK``
    guarantee (the specs that drive refinement towards singletons).
    """

    def __init__(
        self,
        game: SurveillanceGame,
        spec: Spec,
        meter: Budget,
        timer: PhaseTimer,
        *,
        enabled: bool = True,
    ) -> None:
        self.game, self.spec = game, spec
        self._meter, self._timer = meter, timer
        self.running = enabled and any(atom.k is not None for atom in spec.buchi)
        self.started = False
        #: seconds the engine has run, over all its turns
        self.seconds = 0.0
        self._allowed = 0.0
        self._cancelled = False
        self._in_turn = False  # the engine runs (the loop waits, or was interrupted waiting)
        self._resume = threading.Semaphore(0)  # loop -> engine: go on
        self._paused = threading.Semaphore(0)  # engine -> loop: my turn is over
        self._outcome: tuple[Solution, Proof | None] | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="antichains", daemon=True)

    def _run(self) -> None:
        self._resume.acquire()
        try:
            if not self._cancelled:
                self._outcome = solve_by_antichains(
                    self.game, self.spec, self._meter.check, progress=self._progress
                )
        except _Cancelled:
            pass
        except BaseException as exc:  # handed to the loop, which raises it
            self._error = exc
        finally:
            self._paused.release()

    def _progress(self, work: int) -> None:
        """The engine's check: pause when its work has caught up (or the loop is done)."""
        if self._cancelled:
            raise _Cancelled
        if work >= self._allowed:
            self._paused.release()
            self._resume.acquire()
            if self._cancelled:
                raise _Cancelled

    def turn(self, refinement_work: int) -> tuple[Solution, Proof | None] | None:
        """Let the engine catch up with ``refinement_work``; its outcome once it has one.

        Raises what the engine raised (a limit of the run: the caller's budget, with the
        status still saying the antichains' phase), except :class:`Unsuited`, which only
        ends the race.
        """
        allowed = (refinement_work - HEAD_START) * ANTICHAIN_RATE
        if not self.running or allowed <= self._allowed:
            return None
        self._allowed = allowed
        status = self._meter.status
        saved = status.phase, status.path
        if not self._launch():
            return None
        self._meter.enter("antichains", path="antichains")
        start = time.perf_counter()
        self._in_turn = True
        self._resume.release()
        self._paused.acquire()
        self._in_turn = False
        spent = time.perf_counter() - start
        self.seconds += spent
        self._timer.count(Phase.SOLVE, spent)
        if self._outcome is None and self._error is None:  # paused at a check
            status.phase, status.path = saved
            return None
        self.running = False
        self._thread.join()
        if isinstance(self._error, BudgetSpent):
            raise self._error
        status.phase, status.path = saved
        if isinstance(self._error, Unsuited):
            log.info("antichains: %s; the rounds go on alone", self._error)
            return None
        if self._error is not None:
            raise self._error
        return self._outcome

    def _launch(self) -> bool:
        """Start the engine's thread at its first turn; False (and the race off) if none."""
        if self.started:
            return True
        log.info("antichains: solving %s on downward-closed families of beliefs", self.spec.text)
        self.started = True  # before start(): cancel() must release a thread half started
        try:
            self._thread.start()
        except RuntimeError as exc:  # no thread to be had: the rounds go on alone
            log.warning("antichains: %s; the rounds go on alone", exc)
            self.running = False
            return False
        return True

    def cancel(self) -> None:
        """The loop is done: the engine's thread unwinds at its next check.

        Between turns it is waiting at a check, so it is gone when this returns; during a
        turn (the loop interrupted, by a signal say) it goes at its next check.
        """
        if self.running and self.started:
            self._cancelled = True
            self._resume.release()
            if not self._in_turn and self._thread.ident is not None:
                self._thread.join()
        self.running = False
