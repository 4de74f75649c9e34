"""Exit statuses of every command and node of the suite, and the fault line, defined once.

This module imports nothing (no rclpy), so the ROS-free command line uses it too.

- ``OK`` (0): done; for ``solve`` either answer, for ``synthesis_node`` realizable;
- ``FAILED`` (1): ``verify`` found the strategy or counterexample wrong;
  ``synthesis_node`` unrealizable (the counterexample written); the recorder could not
  write its bag;
- ``BAD_INPUT`` (2): a bad file, parameter, argument or spec, said in one line;
- ``LIMIT`` (3): no answer within ``--time-limit``, ``--max-rounds`` or ``--max-states``;
- ``128 + n``: stopped by signal ``n`` (``INTERRUPTED`` = 130 for SIGINT, 143 for SIGTERM).
"""

from collections.abc import Mapping
from typing import Final

OK: Final = 0
FAILED: Final = 1
BAD_INPUT: Final = 2
LIMIT: Final = 3
INTERRUPTED: Final = 130


def signalled(signum: int) -> int:
    """The exit status of a command stopped by signal ``signum``."""
    return 128 + signum


def fault_line(counts: Mapping[str, int]) -> str:
    """What a node says at exit: ``faults: illegal_waypoints=3, missed_waypoints=1``.

    The kinds that happened, in the order given; ``faults: none`` when every count is 0.
    """
    said = [f"{kind}={n}" for kind, n in counts.items() if n]
    return "faults: " + (", ".join(said) if said else "none")
