"""The simulator's faults: what was wrong with the waypoints it was given, counted.

Each simulator counts what it refused or missed (:class:`~.lockstep.Stepper`, the
team's :class:`~.team_simulation.TeamWaypoints`, :class:`~.continuous_mode.ContinuousMode`)
under the names its status gives them (``illegal_waypoints``, ``missed_waypoints:<drone>``,
...); at exit a node says them in one line (:func:`fault_line`).
"""

from __future__ import annotations

from collections.abc import Mapping


def fault_line(counts: Mapping[str, int]) -> str:
    """``faults: illegal_waypoints=3, missed_waypoints=1``: the kinds that happened, in order.

    ``faults: none`` when every count is 0.
    """
    said = [f"{kind}={n}" for kind, n in counts.items() if n]
    return "faults: " + (", ".join(said) if said else "none")
