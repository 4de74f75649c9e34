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

#: The phases of ``total``, in the order ``solve --json`` prints them.
PHASES = ("build", "solve", "analyse", "refine", "exact")


class PhaseTimer:
    """Seconds spent in each phase of the loop: in total and in the current round.

    A phase timed while another is under way (exploring the exact game while building)
    is not counted in the outer one. A phase stopped by an exception is not counted,
    except what :meth:`add` records (the race's exact exploration counts what it spent).
    """

    def __init__(self) -> None:
        self.total: dict[str, float] = dict.fromkeys(PHASES, 0.0)
        self.round: dict[str, float] = {}
        self._inner = [0.0]  # per phase under way: seconds of the phases timed inside it

    def new_round(self) -> dict[str, float]:
        """Start a round; its seconds (``build`` and ``exact`` first, then each phase)."""
        self.round = {"build": 0.0, "exact": 0.0}
        return self.round

    @contextmanager
    def phase(self, name: str, counted_as: str | None = None) -> Iterator[None]:
        """Time the block as the round's ``name``, in the total as ``counted_as`` (or ``name``)."""
        start = time.perf_counter()
        self._inner.append(0.0)
        try:
            yield
        finally:
            inner = self._inner.pop()
        self.add(name, time.perf_counter() - start - inner, counted_as)

    def count(self, name: str, seconds: float) -> None:
        """Count ``seconds`` in the total's ``name`` only: work outside the rounds."""
        self.total[name] += seconds

    def add(self, name: str, seconds: float, counted_as: str | None = None) -> None:
        """Count ``seconds`` of phase ``name`` (not in the phase under way, if any)."""
        self.round[name] = self.round.get(name, 0.0) + seconds
        self.total[counted_as or name] += seconds
        self._inner[-1] += seconds
