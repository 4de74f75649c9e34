"""Where a synthesis run's time goes: seconds per phase, in total and per round.

The refinement loop (:mod:`surveillance_synth.refinement.loop`) times each phase of a
round with one :class:`PhaseTimer`: ``total`` is the ``time`` object of ``solve --json``
(``build``, ``solve``, ``analyse``, ``refine``, ``exact``), ``round`` the ``seconds`` of
the round under way (a :class:`~surveillance_synth.refinement.loop.Round`'s).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from enum import StrEnum


class Phase(StrEnum):
    """A phase of a round (Section V's loop): its name in ``solve --json``'s ``time``."""

    BUILD = "build"  # the abstract game α_Q(G) explored
    SOLVE = "solve"  # its GR(1) fixpoints
    EXTRACT = "extract"  # a strategy or counterexample read off them (counted as solve)
    ANALYSE = "analyse"  # an abstract counterexample checked on the exact game
    REFINE = "refine"  # the partition split
    EXACT = "exact"  # the exact game explored by the race beside the loop


#: The phases of ``total``, in the order ``solve --json`` prints them.
PHASES = (Phase.BUILD, Phase.SOLVE, Phase.ANALYSE, Phase.REFINE, Phase.EXACT)


class PhaseTimer:
    """Seconds spent in each phase of the loop: in total and in the current round.

    A phase timed while another is under way (exploring the exact game while building)
    is not counted in the outer one. A phase stopped by an exception is not counted,
    except what :meth:`add` records (the race's exact exploration counts what it spent).
    """

    def __init__(self) -> None:
        self.total: dict[str, float] = {p.value: 0.0 for p in PHASES}
        self.round: dict[str, float] = {}
        self._inner = [0.0]  # per phase under way: seconds of the phases timed inside it
        #: seconds of :meth:`count` so far (work beside the rounds, inside a phase or not)
        self.beside = 0.0

    def new_round(self) -> dict[str, float]:
        """Start a round; its seconds (``build`` and ``exact`` first, then each phase)."""
        self.round = {Phase.BUILD.value: 0.0, Phase.EXACT.value: 0.0}
        return self.round

    @contextmanager
    def phase(self, name: Phase, counted_as: Phase | None = None) -> Iterator[None]:
        """Time the block as the round's ``name``, in the total as ``counted_as`` (or ``name``)."""
        start = time.perf_counter()
        self._inner.append(0.0)
        try:
            yield
        finally:
            inner = self._inner.pop()
        self.add(name, time.perf_counter() - start - inner, counted_as)

    def count(self, name: Phase, seconds: float) -> None:
        """Count ``seconds`` in the total's ``name`` only: work beside the rounds.

        Not in the phase under way either (the antichains' turn inside a round's build).
        """
        self.total[name.value] += seconds
        self._inner[-1] += seconds
        self.beside += seconds

    def add(self, name: Phase, seconds: float, counted_as: Phase | None = None) -> None:
        """Count ``seconds`` of phase ``name`` (not in the phase under way, if any)."""
        self.round[name.value] = self.round.get(name.value, 0.0) + seconds
        self.total[(counted_as or name).value] += seconds
        self._inner[-1] += seconds
