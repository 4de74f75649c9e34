"""A live line on a terminal for a long solve: round, blocks, states, phase, elapsed.

:func:`progress_display` gives an observer for
:func:`surveillance_synth.refinement.loop.synthesize` that draws
one tqdm status line on the stream when it is a terminal, at most ten times a second,
and nothing at all otherwise (scripts and logs stay clean; ``-v`` logs the rounds).
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TextIO

from surveillance_synth.refinement.budget import Status

Observer = Callable[[Status], None]


@contextmanager
def progress_display(stream: TextIO, interval: float = 0.1) -> Iterator[Observer | None]:
    """An observer drawing the run's status on ``stream``, or None if not a terminal."""
    if not stream.isatty():
        yield None
        return
    from tqdm import tqdm

    # A terminal that reports no size (a bare pseudo-terminal) counts as 80 x 24 (tqdm
    # would draw nothing on a screen of height 0).
    size = shutil.get_terminal_size()
    bar = tqdm(file=stream, bar_format="{desc}", leave=False, ncols=size.columns, nrows=size.lines)
    last = [0.0]

    def show(status: Status) -> None:
        now = time.perf_counter()
        if now - last[0] < interval:
            return
        last[0] = now
        bar.set_description_str(
            f"solve: round {status.round}, {status.blocks} blocks, "
            f"{status.states:,} states, {status.phase} ({status.path}), "
            f"{status.elapsed:.1f} s"
        )

    try:
        yield show
    finally:
        bar.close()
