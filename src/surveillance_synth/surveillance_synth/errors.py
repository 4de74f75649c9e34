"""The exceptions' root and its three tiers: bad input, a limit reached, an unsuited engine.

Every exception the synthesis core raises on purpose derives from
:class:`SurveillanceError`, through one of three tiers:

- :class:`~surveillance_synth.formats.errors.InputError`: a file, a spec or a partition
  is malformed; its message is one line naming what and where (the command line exits 2);
- :class:`LimitReached`: a run used up its rounds, time, states or memory before an
  answer (the refinement loop's ``RoundLimitError``, the explorer's
  ``GameTooLargeError``, the budget's ``BudgetSpent``);
- :class:`Unsuited`: an instance is not for an engine (the antichains of Sections II-B
  and V), and the caller solves it another way.

Each concrete class keeps the built-in base it had (``ValueError``, ``RuntimeError``),
so that ``except`` clauses written for those still catch it. This module imports nothing
of the project, so that every room can import it.
"""

from __future__ import annotations


class SurveillanceError(Exception):
    """The root of the exceptions the synthesis core raises on purpose."""


class LimitReached(SurveillanceError):  # noqa: N818 (a limit reached, not a fault)
    """A run reached a limit it was given (rounds, time, states, memory) without an answer."""


class Unsuited(SurveillanceError):  # noqa: N818 (a verdict on the instance, not an error)
    """The instance is too large for this engine (the spec's atoms or the game's families)."""
