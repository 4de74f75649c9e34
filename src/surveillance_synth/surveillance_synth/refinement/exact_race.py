"""The race of refinement against the exact belief-set game, run by work, not time.

The partition of singletons is the finest refinement there is, and its abstract game is
the exact belief-set game (Theorem 1 with the identity abstraction). So the refinement
loop (:func:`surveillance_synth.refinement.loop.synthesize`) races it, without threads
and by work rather than time (deterministic): once refinement has done ``budget`` /
:data:`EXACT_RATE` units of work (belief states built, nodes of D propagated), or as soon
as an abstract game has more states than the budget, the exact game is explored with
that budget and, if it fits, solved directly; if not, the budget doubles, up to
:data:`EXACT_CAP` (or ``max_states``). The exact exploration is resumed, not redone, so
a user waits little longer than the faster of the two paths.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from surveillance_synth import kernels
from surveillance_synth.abstraction.abstract_game import AbstractGame, GameTooLargeError
from surveillance_synth.abstraction.compiled_explorer import CompiledExplorer
from surveillance_synth.abstraction.explore import build_abstract_game
from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.model.arrays import Ints
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.refinement.budget import Budget
from surveillance_synth.refinement.phase_timer import Phase, PhaseTimer
from surveillance_synth.refinement.propagation import CHECK_EVERY

log = logging.getLogger(__name__)

#: The race's exchange rate: the exact path may explore this many belief states for
#: each unit of refinement work (a belief state built in a round; a node of D propagated
#: counts :data:`D_NODE_WORK`). Work, not seconds, so the same input takes the same path
#: and gives the same strategy file; 4 because the exact path's answer is certain and its
#: cost predictable, refinement's neither.
EXACT_RATE = 4
#: Units of refinement work per node of D: about the ratio of the seconds a node takes
#: as it is expanded (the analysis's progress checks count those) to those of a state
#: built. Rounds build about 1M states a second; the analyses of random 12x12 maps expand
#: 41 000 nodes of D a second (62 000-75 000 a second counted once propagated, so a
#: finished analysis counts 1.5-1.9M units a second). At 10, the guess before, those
#: analyses counted about 0.4 of their time, and the antichains racing one got 39% of the
#: race (2.4 s of 6.2 s), not half.
D_NODE_WORK = 25
#: The race explores the exact game up to this many belief states (about 2.5 GB) unless
#: ``max_states`` says otherwise.
EXACT_CAP = 16_000_000


class ExactRace:
    """The exact game's side of the race: its budget, its explorer, refinement's work.

    ``budget`` is how many belief states the exact game may have at the next try (None:
    the race is off, because the caller turned it off, the exact game was found, or the
    budget reached its cap); ``work`` the refinement work done so far; ``path`` which
    path gives the answer (``exact`` once a round's game is the exact one).
    """

    def __init__(
        self,
        game: SurveillanceGame,
        budget: int | None,
        max_states: int | None,
        meter: Budget,
        timer: PhaseTimer,
        *,
        allowance: Ints | None = None,
    ) -> None:
        self.game = game
        self.allowance = allowance  # the spec's safety guarantees: where exploring stops
        self.finest = Partition.singletons(game.n_target)
        self.cap = EXACT_CAP if max_states is None else max_states
        self.budget = None if budget is None else min(budget, self.cap)
        self.work = 0
        self.path = "refinement"
        self._meter, self._timer = meter, timer
        self._explorer: CompiledExplorer | None = None
        #: told the refinement work so far at the builders' progress checks, a round's
        #: states counted as they are built, the exact game's as :data:`EXACT_RATE` a
        #: unit (the antichains' turns inside a round: :mod:`.antichain_race`)
        self.during: Callable[[int], None] | None = None

    def _progress(self, rate: int) -> Callable[[int], None]:
        """The builders' progress check: the budget's, then :attr:`during`."""
        check, work = self._meter.check, self.work

        def progress(states: int) -> None:
            check(states)
            if self.during is not None:
                self.during(work + states // rate)

        return progress

    def analysing(self) -> Callable[[], None]:
        """The analysis's check: the budget's, then :attr:`during` told the work so far.

        Called every :data:`~.propagation.CHECK_EVERY` nodes of D expanded (the first at
        none), a node expanded counted as one propagated: the antichains' turns inside a
        long analysis. :meth:`count_propagated` counts the round's D when it is done.
        """
        check, base, calls = self._meter.check, self.work, 0

        def progress() -> None:
            nonlocal calls
            check()
            calls += 1
            if self.during is not None and calls > 1:
                self.during(base + D_NODE_WORK * CHECK_EVERY * (calls - 1))

        return progress

    def count_propagated(self, d_nodes: int) -> None:
        """Count the refinement work of propagating ``d_nodes`` nodes of D."""
        self.work += D_NODE_WORK * d_nodes

    def build(self, q: Partition) -> AbstractGame:
        """The round's game: α_Q(G), or the exact game when the race has reached it and it fits.

        The exact game is tried before α_Q(G) once refinement's work has earned its
        budget, and after it when α_Q(G) has outgrown the budget. The game's belief
        states count as refinement work.
        """
        abstract = self._earned(q)
        if abstract is None:
            built = build_abstract_game(
                self.game, q, progress=self._progress(1), allowance=self.allowance
            )
            abstract = self._outgrown(q, built)
        if abstract.partition == self.finest:
            if q != self.finest:
                log.info("the exact game fits: solving it directly")
            self.path = self._meter.status.path = "exact"
        self.work += abstract.n_target_states
        return abstract

    def _earned(self, q: Partition) -> AbstractGame | None:
        """The exact game, when refinement's work has reached the budget and it fits."""
        budget = self.budget
        if budget is None or q == self.finest or self.work * EXACT_RATE < budget:
            return None
        budget = min(self.cap, max(budget, self.work * EXACT_RATE))
        found = self._explore(budget)
        self.budget = None if found is not None else _double(budget, self.cap)
        return found

    def _outgrown(self, q: Partition, abstract: AbstractGame) -> AbstractGame:
        """``abstract``, or the exact game if ``abstract`` outgrew the budget and it fits."""
        size = abstract.n_target_states
        if self.budget is None or q == self.finest or size <= self.budget:
            return abstract
        limit = min(max(self.budget, size), self.cap)
        found = self._explore(limit)
        self.budget = _double(limit, self.cap)
        return abstract if found is None else found

    def _explore(self, limit: int) -> AbstractGame | None:
        """The exact game if it has at most ``limit`` belief states (explored once)."""
        self._meter.enter("exact", path="exact")
        t0, beside = time.perf_counter(), self._timer.beside
        try:
            if kernels.load() is None:
                try:
                    return build_abstract_game(
                        self.game,
                        self.finest,
                        limit=limit,
                        progress=self._progress(EXACT_RATE),
                        allowance=self.allowance,
                    )
                except GameTooLargeError:
                    return None
            if self._explorer is None:
                self._explorer = CompiledExplorer(self.game, self.finest, self.allowance)
            found = self._explorer.run(limit, progress=self._progress(EXACT_RATE))
            if found is None:
                log.info("the exact game has more than %d belief states", limit)
            return found
        finally:
            # not the antichains' turns inside it: they are counted as theirs
            spent = time.perf_counter() - t0 - (self._timer.beside - beside)
            self._timer.add(Phase.EXACT, spent)
            self._meter.status.path = "refinement"


def _double(budget: int, cap: int) -> int | None:
    """The next exact budget, or None once it has reached ``cap``."""
    if budget >= cap:
        return None
    return min(2 * budget, cap)
