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
returns when one of them is full (:data:`~surveillance_synth.kernels.constants.FULL`:
they are doubled) or every so many states
(:data:`~surveillance_synth.kernels.constants.STOPPED`: for limits and progress).

The rooms: :mod:`~surveillance_synth.kernels.constants` (thresholds and the explorer's
protocol, importing nothing), :mod:`~surveillance_synth.kernels.attractor` (the solver's
loops), :mod:`~surveillance_synth.kernels.explorer` (the explorer's) and
:mod:`~surveillance_synth.kernels.antichains` (the antichain engine's subset tests and
``pre∀``), all imported only by :func:`load`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)

_loaded: dict[str, Callable[..., Any]] | None = None
_failed = False

#: The compiled functions :func:`load` returns, by the module that holds them.
KERNELS = {
    "attractor": ("predecessors", "cpre", "attractor", "attractor_strategy", "first_among"),
    "explorer": ("explore", "rehash_keys", "rehash_rows"),
    "antichains": (
        "keep_maximal",
        "covered_rows",
        "pre_all_rows",
        "row_sizes",
        "merged",
    ),
}


def load() -> dict[str, Callable[..., Any]] | None:
    """The compiled loops by name, or None when numba is not available."""
    global _loaded, _failed  # noqa: PLW0603 (loaded once per process)
    if _loaded is None and not _failed:
        try:
            from surveillance_synth.kernels import (  # noqa: PLC0415 (numba, on demand)
                antichains,
                attractor,
                explorer,
            )

            rooms = {"attractor": attractor, "explorer": explorer, "antichains": antichains}
            _loaded = {n: getattr(rooms[r], n) for r, names in KERNELS.items() for n in names}
        except ImportError:
            _failed = True
            log.warning("numba is not installed: large games are solved with numpy only")
    return _loaded
