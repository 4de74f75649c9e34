"""Where the agent and the target of an imported map start when no overlay says so.

``import-map MAP`` without an overlay, or with ``--agent-start X,Y`` / ``--target-start
X,Y`` (map metres), places the two players (Section II-A's initial state):

- **given**: the cell holding the point, which must be on the map and free (one line
  naming the option otherwise);
- **the agent by default**: the free cell whose centre is nearest the centre of the grid
  (ties: the first cell in row-major order, top row first) among the cells of the
  largest 4-connected free component (ties: the one with the first cell), or of the
  target's component when only the target is given;
- **the target by default**: the free cell farthest from the agent's cell in 4-connected
  steps through the free cells (breadth-first search; ties: the first cell).

Deterministic: the same map and cell size give the same starts. :func:`free_rows` lists
the free cells in map metres for choosing starts by hand, bounded (:data:`MOST_ROWS`
rows of :data:`MOST_RUNS` runs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.occupancy_map import CellGrid, free_component, free_steps

#: The most grid rows :func:`free_rows` lists, and the most runs of free cells a row.
MOST_ROWS = 100
MOST_RUNS = 12


@dataclass(frozen=True)
class Starts:
    """The starts the user gave as options (map metres), None for a default."""

    agent: tuple[float, float] | None = None
    target: tuple[float, float] | None = None


def centre(grid: CellGrid, cell: int) -> tuple[float, float]:
    """The map-frame centre ``(x, y)`` of ``cell`` (row 0 at the top)."""
    row, col = divmod(cell, grid.cols)
    up = grid.rows - 1 - row
    return (
        grid.origin[0] + (col + 0.5) * grid.cell_size,
        grid.origin[1] + (up + 0.5) * grid.cell_size,
    )


def given_cell(grid: CellGrid, point: tuple[float, float], option: str) -> int:
    """The free cell holding ``point``; one line naming ``option`` when there is none."""
    x, y = point
    cell = grid.cell_at(x, y)
    hint = "import-map MAP --free lists the free cells"
    if cell is None:
        raise InputError(f"{option}: ({x:g}, {y:g}) is off the map ({hint})")
    if grid.blocked[cell]:
        raise InputError(f"{option}: ({x:g}, {y:g}) is in a blocked cell ({hint})")
    return cell


def largest_component(grid: CellGrid) -> set[int]:
    """The largest 4-connected set of free cells (ties: the one with the first cell)."""
    seen: set[int] = set()
    best: set[int] = set()
    for cell in range(grid.rows * grid.cols):
        if grid.blocked[cell] or cell in seen:
            continue
        part = free_component(grid, cell)
        seen |= part
        if len(part) > len(best):
            best = part
    if not best:
        raise InputError("map: no free cell at this --cell (every cell is blocked)")
    return best


def nearest_centre(grid: CellGrid, cells: set[int]) -> int:
    """The cell of ``cells`` whose centre is nearest the grid's centre (ties: the first)."""
    middle = ((grid.rows - 1) / 2, (grid.cols - 1) / 2)

    def distance(cell: int) -> tuple[float, int]:
        row, col = divmod(cell, grid.cols)
        return math.hypot(row - middle[0], col - middle[1]), cell

    return min(cells, key=distance)


def farthest(grid: CellGrid, start: int) -> int:
    """The free cell most 4-connected steps from ``start`` (ties: the first)."""
    steps = free_steps(grid, start)
    return min(steps, key=lambda cell: (-steps[cell], cell))


def start_cells(grid: CellGrid, starts: Starts) -> tuple[int, int, str]:
    """The agent's and the target's cells, and how each was chosen (one line's words)."""
    agent = None if starts.agent is None else given_cell(grid, starts.agent, "--agent-start")
    target = None if starts.target is None else given_cell(grid, starts.target, "--target-start")
    if agent is None:
        part = largest_component(grid) if target is None else free_component(grid, target)
        agent, agent_how = nearest_centre(grid, part), "the free cell nearest the map's centre"
    else:
        agent_how = "--agent-start"
    component = free_component(grid, agent)
    if target is None:
        target = farthest(grid, agent)
        target_how = "the free cell farthest from the agent"
    elif target not in component:
        x, y = starts.target or (0.0, 0.0)
        raise InputError(
            f"--target-start: ({x:g}, {y:g}) cannot be reached from the agent's start "
            "(another free component)"
        )
    else:
        target_how = "--target-start"
    return agent, target, starts_line(grid, (agent, agent_how), (target, target_how))


def starts_line(grid: CellGrid, agent: tuple[int, str], target: tuple[int, str]) -> str:
    """The one line ``import-map`` prints: each start's cell centre and how it was chosen."""
    (ax, ay), (tx, ty) = centre(grid, agent[0]), centre(grid, target[0])
    return f"starts: agent ({ax:g}, {ay:g}) [{agent[1]}], target ({tx:g}, {ty:g}) [{target[1]}]"


def free_rows(grid: CellGrid) -> list[str]:
    """The free cells' centres in map metres: a header, then a line a grid row with one.

    Top row first; each row ``y Y: x A..B, C..D`` (runs of free cells, centres ``A`` to
    ``B`` in steps of the cell size); at most :data:`MOST_ROWS` rows of :data:`MOST_RUNS`
    runs, then a line saying how many were left out.
    """
    lines: list[str] = []
    rows = 0
    for row in range(grid.rows):
        runs: list[tuple[int, int]] = []
        for col in range(grid.cols):
            if grid.blocked[row * grid.cols + col]:
                continue
            if runs and runs[-1][1] == col - 1:
                runs[-1] = (runs[-1][0], col)
            else:
                runs.append((col, col))
        if not runs:
            continue
        rows += 1
        if rows > MOST_ROWS:
            continue
        y = centre(grid, row * grid.cols)[1]
        words = [_run(grid, row, a, b) for a, b in runs[:MOST_RUNS]]
        more = f", and {len(runs) - MOST_RUNS} runs more" if len(runs) > MOST_RUNS else ""
        lines.append(f"y {y:g}: x {', '.join(words)}{more}")
    free = int((~grid.blocked).sum())
    head = (
        f"{free} free cells of {grid.cell_size:g} m, centres in map metres, a row a line "
        "(top first), x FROM..TO a run of free cells:"
    )
    if rows > MOST_ROWS:
        lines.append(f"... and {rows - MOST_ROWS} rows more (a larger --cell lists fewer)")
    return [head, *lines]


def _run(grid: CellGrid, row: int, first: int, last: int) -> str:
    a = centre(grid, row * grid.cols + first)[0]
    b = centre(grid, row * grid.cols + last)[0]
    return f"{a:g}" if first == last else f"{a:g}..{b:g}"
