"""What a simulator says on its console (stderr, through its logger) of its status.

A refusal the status reports is logged where it happens; a status that warns only
because of who else is on the graph (a stranger publishing waypoints, another node
publishing the simulator's own topics) says so here, once each time the set changes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol


class Logger(Protocol):
    """A node's logger, as far as the console uses it."""

    def warning(self, message: str, /) -> object:
        """Log a warning."""

    def info(self, message: str, /) -> object:
        """Log information."""


class Console:
    """Says the strangers a status warns about, when they change (module docstring).

    ``waypoints``: the topic the strangers publish waypoints on (for the line).
    """

    def __init__(self, log: Logger, waypoints: str) -> None:
        self.log = log
        self.waypoints = waypoints
        self._foreign: tuple[str, ...] = ()
        self._rivals: tuple[str, ...] = ()

    def strangers(self, foreign: Sequence[str], rivals: Sequence[str]) -> None:
        """The status's ``foreign_publishers`` and ``other_publishers`` (node names)."""
        if tuple(foreign) != self._foreign:
            self._foreign = tuple(foreign)
            if foreign:
                self.log.warning(
                    f"{self.waypoints}: published by {', '.join(foreign)} besides the "
                    "followed executor: waypoints are refused while they publish"
                )
            else:
                self.log.info(f"{self.waypoints}: only the followed executor publishes again")
        if tuple(rivals) != self._rivals:
            self._rivals = tuple(rivals)
            if rivals:
                self.log.warning(
                    f"another node publishes this simulator's topics: {', '.join(rivals)}"
                )
            else:
                self.log.info("no other node publishes this simulator's topics now")
