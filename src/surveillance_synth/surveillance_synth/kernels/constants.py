"""What the compiled loops share with their Python callers: thresholds and the protocol.

The thresholds say when a game is large enough to repay numba's start-up; the counters'
slots and the return codes are the explorer kernel's protocol with
:class:`surveillance_synth.abstraction.compiled_explorer.CompiledExplorer`. This module
imports nothing, so that the loader, the kernels and their callers can all read it.
"""

from __future__ import annotations

#: Game graphs with at least this many edges use the compiled loops (below it numpy is
#: quicker than numba's start-up, about 0.4 s: case 1 from its 12 blocks, 263k edges).
MIN_EDGES = 1_000_000
#: Abstract games with more target states than this are explored compiled.
MIN_STATES = 100_000

# Slots of the builder's counters array.
N_TARGET, N_AGENT, N_BELIEF, N_T_EDGE, N_A_EDGE, DONE = range(6)
#: Return codes of the builder kernel.
FINISHED, STOPPED, FULL = 0, 1, 2

#: Slots of the antichain kernel ``keep_maximal``'s state: sets kept, of them larger than
#: the current size, the current size, the work counted.
KEPT, LARGER, SIZE, WORK = range(4)
