"""Grid worlds: a map of free and obstacle cells turned into a surveillance game.

Cells are numbered row-major (``cell = row * cols + col``, row 0 at the top). Each side
moves to any free cell within its speed in 4-connected path distance through free cells
(its own cell too if it may stay; a cell with no move at all keeps its occupant in
place, so that T is total). The sensor sees a cell when the closed segment
between the two cell centres touches no obstacle cell (a closed unit square, so a
segment through an obstacle's corner is blocked), and, with a range, when the centres
are at most that far apart (Euclidean). The game lists only free cells, and names each
location by its cell number (CONTRACT §1). A detector that may miss up to
``sensor_misses`` times in a row makes ``m + 1`` copies of each target location
(:mod:`surveillance_synth.model.misses`; ``target.cells`` are then the cell numbers).
"""

from __future__ import annotations

import functools
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame, check_label_names
from surveillance_synth.model.misses import with_misses


@dataclass(frozen=True)
class GridWorld:
    """A rectangular grid with obstacles, start cells, speeds, sensor and labels."""

    rows: int
    cols: int
    obstacles: frozenset[int]
    agent_start: int
    target_start: int
    agent_speed: int = 1
    target_speed: int = 1
    agent_may_stay: bool = False
    target_may_stay: bool = False
    target_forbidden: frozenset[int] = frozenset()
    sensor_range: float | None = None
    sensor_misses: int = 0
    agent_labels: dict[str, frozenset[int]] = field(default_factory=dict)
    target_labels: dict[str, frozenset[int]] = field(default_factory=dict)
    name: str = "grid"

    @property
    def free(self) -> list[int]:
        """The free cells in increasing order."""
        return [c for c in range(self.rows * self.cols) if c not in self.obstacles]

    def neighbours(self, cell: int) -> Iterator[int]:
        """The free 4-neighbours of ``cell``."""
        r, c = divmod(cell, self.cols)
        for dr, dc in ((-1, 0), (0, -1), (0, 1), (1, 0)):
            rr, cc = r + dr, c + dc
            if 0 <= rr < self.rows and 0 <= cc < self.cols:
                n = rr * self.cols + cc
                if n not in self.obstacles:
                    yield n

    def reachable(
        self, cell: int, speed: int, may_stay: bool, blocked: Iterable[int] = ()
    ) -> list[int]:
        """Free cells within ``speed`` steps (BFS through free cells not in ``blocked``)."""
        avoid = set(blocked)
        dist = {cell: 0}
        queue = deque([cell])
        while queue:
            v = queue.popleft()
            if dist[v] == speed:
                continue
            for w in self.neighbours(v):
                if w not in dist and w not in avoid:
                    dist[w] = dist[v] + 1
                    queue.append(w)
        return sorted(c for c in dist if may_stay or c != cell)

    def line_of_sight(self, a: int, b: int) -> bool:
        """Whether the closed segment between the centres of ``a`` and ``b`` avoids obstacles."""
        if self.sensor_range is not None:
            (ra, ca), (rb, cb) = divmod(a, self.cols), divmod(b, self.cols)
            if (ra - rb) ** 2 + (ca - cb) ** 2 > self.sensor_range**2:
                return False
        return not any(c in self.obstacles for c in touched_cells(a, b, self.cols))

    def visibility(self) -> tuple[int, ...]:
        """Per free cell, the free cells it sees, as bitsets over free-cell indices.

        Equal to :meth:`line_of_sight` for every pair (a test checks it), all pairs at
        once: the cells a segment touches depend only on its offset ``(dr, dc)``, so
        for each offset the obstacles over its touched pattern are gathered for every
        source cell in one array operation; a segment and its reverse touch the same
        cells, so half of the offsets suffice.
        """
        rows, cols = self.rows, self.cols
        blocked = np.zeros((rows, cols), dtype=bool)
        for c in self.obstacles:
            blocked[divmod(c, cols)] = True
        free = ~blocked
        index = np.full((rows, cols), -1, dtype=np.int64)
        index[free] = np.arange(int(free.sum()), dtype=np.int64)
        reach = self.sensor_range
        max_dr = rows - 1 if reach is None else min(rows - 1, int(reach))
        max_dc = cols - 1 if reach is None else min(cols - 1, int(reach))
        src_parts, dst_parts = [np.flatnonzero(free.ravel())], [np.flatnonzero(free.ravel())]
        for dr in range(max_dr + 1):
            for dc in range(-max_dc, max_dc + 1):
                if (dr == 0 and dc <= 0) or (reach is not None and dr * dr + dc * dc > reach**2):
                    continue
                r1, c0, c1 = rows - dr, max(0, -dc), cols - max(0, dc)
                if r1 <= 0 or c1 <= c0:
                    continue
                er, ec = _touched_offsets(dr, dc)
                window = blocked[
                    er[:, None, None] + np.arange(r1)[None, :, None],
                    ec[:, None, None] + np.arange(c0, c1)[None, None, :],
                ]
                clear = ~window.any(axis=0)
                rr, cc = np.nonzero(clear)
                cc += c0
                src_parts.append(rr * cols + cc)
                dst_parts.append((rr + dr) * cols + cc + dc)
        src_cell = np.concatenate(src_parts)
        dst_cell = np.concatenate(dst_parts)
        flat = index.ravel()
        src, dst = flat[src_cell], flat[dst_cell]
        n = int(free.sum())
        width = (n + 7) // 8
        out: list[int] = []
        # Rows of the visibility matrix, a block of sources at a time: every pair is
        # recorded both ways (a sees b iff b sees a).
        chunk = max(1, (1 << 26) // (8 * width))
        pairs = [(src, dst), (dst, src)]
        if chunk < n:
            pairs = [(x[o], y[o]) for x, y in pairs for o in [np.argsort(x, kind="stable")]]
        for lo in range(0, n, chunk):
            hi = min(n, lo + chunk)
            m = np.zeros((hi - lo, 8 * width), dtype=bool)
            for x, y in pairs:
                a, b = np.searchsorted(x, (lo, hi)) if chunk < n else (0, x.size)
                m[x[a:b] - lo, y[a:b]] = True
            bits = np.packbits(m, axis=1, bitorder="little")
            out.extend(int.from_bytes(row.tobytes(), "little") for row in bits)
        return tuple(out)

    def to_game(self) -> SurveillanceGame:
        """The ``surveillance-game/1`` game of this world (free cells only).

        With ``sensor_misses`` m > 0, target location ``j * n + i`` is free cell ``i``
        after ``j`` misses (:func:`~surveillance_synth.model.misses.with_misses`).
        """
        game = self.perfect_game()
        return with_misses(game, self.sensor_misses, self.free)

    def perfect_game(self) -> SurveillanceGame:
        """The game of this world with a detector that never misses (Section II-A)."""
        free = self.free
        index = {c: i for i, c in enumerate(free)}
        agent_moves = tuple(
            tuple(index[c] for c in self.reachable(cell, self.agent_speed, self.agent_may_stay))
            or (index[cell],)
            for cell in free
        )
        target_moves = tuple(
            tuple(
                index[c]
                for c in self.reachable(cell, self.target_speed, self.target_may_stay)
                if c not in self.target_forbidden
            )
            or (index[cell],)
            for cell in free
        )
        visible = self.visibility()
        names = tuple(str(c) for c in free)
        game = SurveillanceGame(
            name=self.name,
            agent_initial=index[self.agent_start],
            target_initial=index[self.target_start],
            agent_moves=agent_moves,
            target_moves=target_moves,
            visible=visible,
            agent_labels={k: frozenset(index[c] for c in v) for k, v in self.agent_labels.items()},
            target_labels={
                k: bitset.from_iter(index[c] for c in v) for k, v in self.target_labels.items()
            },
            agent_names=names,
            target_names=names,
        )
        check_label_names(game)
        return game


@functools.cache
def _touched_offsets(dr: int, dc: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """The cells a segment from (0, 0) to (dr, dc) touches, as (row, column) offsets."""
    cols = 2 * abs(dc) + 3
    base = abs(dc) + 1
    cells = list(touched_cells(base, dr * cols + base + dc, cols))
    er = np.asarray([c // cols for c in cells], dtype=np.int64)
    ec = np.asarray([c % cols - base for c in cells], dtype=np.int64)
    return er, ec


def touched_cells(a: int, b: int, cols: int) -> Iterator[int]:
    """Every cell whose closed square meets the closed segment between two cell centres.

    Exact integer arithmetic in doubled coordinates: centres at odd numbers, cell
    ``(r, c)`` the square ``[2c, 2c+2] x [2r, 2r+2]``; for each column strip the
    segment spans, the rows whose closed interval meets the segment's y-range there.
    """
    ra, ca = divmod(a, cols)
    rb, cb = divmod(b, cols)
    ax, ay, bx, by = 2 * ca + 1, 2 * ra + 1, 2 * cb + 1, 2 * rb + 1
    if ax > bx:
        ax, ay, bx, by = bx, by, ax, ay
    dx, dy = bx - ax, by - ay
    if dx == 0:
        lo, hi = min(ay, by), max(ay, by)
        for r in range(-((2 - lo) // 2), hi // 2 + 1):  # 2r <= hi and 2r + 2 >= lo
            yield r * cols + ca
        return
    for c in range(min(ca, cb), max(ca, cb) + 1):
        x_lo = max(ax, 2 * c)
        x_hi = min(bx, 2 * c + 2)
        # y * dx at both ends of the clipped piece
        n1 = ay * dx + (x_lo - ax) * dy
        n2 = ay * dx + (x_hi - ax) * dy
        n_lo, n_hi = min(n1, n2), max(n1, n2)
        # rows r with 2r*dx <= n_hi and (2r+2)*dx >= n_lo
        r_min = -((-(n_lo - 2 * dx)) // (2 * dx))
        r_max = n_hi // (2 * dx)
        for r in range(r_min, r_max + 1):
            yield r * cols + c
