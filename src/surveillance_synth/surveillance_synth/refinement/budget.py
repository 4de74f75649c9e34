"""What a synthesis run may spend: wall time and abstract game size, checked as it goes.

The refinement loop (:mod:`surveillance_synth.refinement.loop`) hands one :class:`Budget` to every
phase of a round: the explorer checks it every frontier (or every so many states), the GR(1)
fixpoints between attractors, forward propagation every so many nodes of D. A phase that finds the
budget spent raises :class:`BudgetSpent`, which the loop turns into a clean "no answer" with the
figures so far. A :class:`Budget` also forwards what the run is doing to an optional observer (a
progress display).
"""

from __future__ import annotations

import os
import resource
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from surveillance_synth.errors import LimitReached

#: The share of this machine's memory a run may take by default (:func:`default_max_memory`).
MEMORY_SHARE = 0.75


def default_max_memory() -> int:
    """Bytes a run may hold by default: :data:`MEMORY_SHARE` of the machine's RAM.

    A game that outgrows it stops with an answer of "no answer" instead of swapping the
    machine to a halt or being killed by the kernel.
    """
    return int(MEMORY_SHARE * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def peak_memory(at_least: int = 0) -> int:
    """The peak resident memory of this program so far, in bytes.

    ``ru_maxrss`` keeps the peak of the process before ``exec`` too: a synthesis started by a
    big parent (a test runner, a node) would begin at the parent's peak. On Linux the program's
    own high-water mark is ``VmHWM`` in ``/proc/self/status`` (reset by
    :func:`reset_peak_memory`); it is read only when ``ru_maxrss`` (never below it) exceeds
    ``at_least``, so a check far under its bound costs one system call.
    """
    rusage = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux counts KiB
    if rusage <= at_least:
        return rusage
    try:
        with open("/proc/self/status", "rb") as f:
            for line in f:
                if line.startswith(b"VmHWM:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return rusage


def reset_peak_memory() -> None:
    """Start the process's peak resident memory afresh at what it holds now.

    A worker process runs one task after another: each task's ``--max-memory`` bound is
    on the peak reached while it runs, not on an earlier task's (Linux: ``clear_refs``;
    elsewhere the peak stays the process's).
    """
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


class BudgetSpent(LimitReached):
    """The run's time or state budget is used up."""


@dataclass
class Status:
    """Where a run is: round, blocks of the partition, states so far, phase."""

    round: int = 0
    blocks: int = 0
    states: int = 0
    phase: str = "start"
    path: str = "refinement"
    started: float = field(default_factory=time.perf_counter)

    @property
    def elapsed(self) -> float:
        """Seconds since the run started."""
        return time.perf_counter() - self.started


@dataclass
class Budget:
    """A time limit (seconds from ``status.started``), belief states, peak memory (bytes)."""

    time_limit: float | None = None
    max_states: int | None = None
    max_memory: int | None = None
    observer: Callable[[Status], None] | None = None
    status: Status = field(default_factory=Status)

    def remaining(self) -> float | None:
        """Seconds left, or None without a time limit."""
        if self.time_limit is None:
            return None
        return self.time_limit - self.status.elapsed

    def check(self, states: int | None = None) -> None:
        """Raise :class:`BudgetSpent` when time is up or ``states`` exceeds the limit."""
        if states is not None:
            self.status.states = states
        if self.observer is not None:
            self.observer(self.status)
        # the message is built only when a limit is hit: this runs every frontier
        if self.max_states is not None and states is not None and states > self.max_states:
            raise BudgetSpent(f"{self.where()} outgrew --max-states {self.max_states}")
        left = self.remaining()
        if left is not None and left <= 0:
            raise BudgetSpent(f"no answer within {self.time_limit:g} s ({self.where()})")
        peak = peak_memory(self.max_memory) if self.max_memory is not None else 0
        if self.max_memory is not None and peak > self.max_memory:
            raise BudgetSpent(
                f"{self.where()} outgrew --max-memory {self.max_memory / 2**20:.0f} MB "
                f"(peak {peak / 2**20:.0f} MB)"
            )

    def where(self) -> str:
        """Which game the run was in and its phase, for a limit's message.

        The exact belief-set game (Section II-B), its antichains (solved on
        downward-closed families) or the abstract game of a round (Section IV), e.g.
        ``the abstract game of round 2 (phase: solve)``; while the game is loaded,
        ``loading the game (phase: the team product)``.
        """
        st = self.status
        if st.path == "load":  # before any game is solved (formats.inputs.load_any)
            return f"loading the game (phase: {st.phase})"
        game = {"exact": "the exact game", "antichains": "the belief-set game's antichains"}.get(
            st.path, f"the abstract game of round {st.round}"
        )
        return game if st.phase == "exact" else f"{game} (phase: {st.phase})"

    def enter(self, phase: str, **changes: int | str) -> None:
        """Record the phase the run enters (and round, blocks, ...), then :meth:`check`."""
        self.status.phase = phase
        for key, value in changes.items():
            setattr(self.status, key, value)
        self.check()
