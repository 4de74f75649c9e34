"""Compiled inner loops of the GR(1) solver and of the explorer, for large games.

The attractor of Section V-C's fixpoints is a backward breadth-first search with one
counter per opponent node; in numpy every level of it costs a handful of passes over
the frontier's edges, here one pass over each edge in all. These loops are compiled by
numba (cached on disk after the first use) and give exactly the results of the numpy
ones in :mod:`surveillance_synth.solve.gr1` (same ranks, same first choices): a property
test runs both. numba is imported only when a graph is large enough to repay its
start-up (a few tenths of a second), and the numpy path is used when it is not
installed. The explorer of the abstract game
(:mod:`surveillance_synth.abstraction.compiled_explorer`) expands one state at a time
with hash tables of state keys and belief rows; its arrays live in Python, and it
returns when one of them is full (:data:`FULL`: they are doubled) or every so many
states (:data:`STOPPED`: for limits and progress). The loops are in
:mod:`surveillance_synth.inner_loops_compiled`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)

#: Game graphs with at least this many edges use the compiled loops (below it numpy is
#: quicker than numba's start-up, about 0.4 s: case 1 from its 12 blocks, 263k edges).
MIN_EDGES = 1_000_000
#: Abstract games with more target states than this are explored compiled.
MIN_STATES = 100_000

_loaded: dict[str, Callable[..., Any]] | None = None
_failed = False


# Slots of the builder's counters array.
N_TARGET, N_AGENT, N_BELIEF, N_T_EDGE, N_A_EDGE, DONE = range(6)
#: Return codes of the builder kernel.
FINISHED, STOPPED, FULL = 0, 1, 2


#: The compiled functions :func:`load` returns.
KERNELS = (
    "predecessors",
    "cpre",
    "attractor",
    "attractor_strategy",
    "first_among",
    "explore",
    "rehash_keys",
    "rehash_rows",
)


def load() -> dict[str, Callable[..., Any]] | None:
    """The compiled loops by name, or None when numba is not available."""
    global _loaded, _failed  # noqa: PLW0603 (loaded once per process)
    if _loaded is None and not _failed:
        try:
            from surveillance_synth import inner_loops_compiled  # noqa: PLC0415 (numba)

            _loaded = {name: getattr(inner_loops_compiled, name) for name in KERNELS}
        except ImportError:
            _failed = True
            log.warning("numba is not installed: large games are solved with numpy only")
    return _loaded
