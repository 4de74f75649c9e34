"""A grid world as the readers make it: its sides, its cells, the one place it is built.

Both readers (:mod:`.world_file`, :mod:`.nav2_map`) parse the same parts of a grid world,
each from its own notation (their fields read by :mod:`.fields`): the two :class:`Side` s
of the game (Section II-A: a start, a speed, whether it may stay, its labels), the cells
the target may not enter, the sensor's range, named initial partitions (Section III)
given as blocks of cells, a default spec and a description. :func:`build_world` makes
the :class:`~surveillance_synth.model.gridworld.GridWorld` and :class:`World` of those
parts, the one place either reader builds them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence, Set
from dataclasses import dataclass, field
from typing import NamedTuple

from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.formats.errors import InputError
from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.gridworld import GridWorld
from surveillance_synth.model.team import Team, team_game

WORLD_FORMAT = "surveillance-world/1"
#: Map characters of their own: obstacle, free, the agent's and the target's start.
RESERVED = "#.AT"
#: Bounds of ``geometry.cell_size`` (metres) and of a coordinate's size (metres).
MIN_CELL_SIZE = 1e-3
MAX_CELL_SIZE = 1e3
MAX_COORDINATE = 1e7


class WorldError(InputError):
    """A malformed world file; the message starts with ``file:line:column:``."""


@dataclass
class World:
    """A parsed world file: the grid world, its named partitions and default spec."""

    grid: GridWorld
    partitions: dict[str, Partition] = field(default_factory=dict)
    spec: str | None = None
    description: str = ""
    cell_size: float | None = None
    origin: tuple[float, float] = (0.0, 0.0)
    team: Team | None = None
    regions: dict[str, frozenset[int]] = field(default_factory=dict)

    def to_game(self, check: Callable[[int], None] | None = None) -> SurveillanceGame:
        """The ``surveillance-game/1`` game of the world: the team game for a team world.

        ``check`` bounds the team product's work (:func:`~surveillance_synth.model.team.team_game`).
        """
        if self.team is not None:
            return team_game(self.grid, self.team, check)
        return self.grid.to_game()

    def place(self, location: int) -> str:
        """A game location as a user reads it: its index, map (row, col) and metres.

        The cell's centre in the map frame (the world's geometry: ``cell_size``, default
        1 m, and ``origin``), as the nodes' messages carry it.
        """
        grid = self.grid
        free = grid.free
        if not 0 <= location < len(free):
            return str(location)
        row, col = divmod(free[location], grid.cols)
        size = self.cell_size or 1.0
        x = self.origin[0] + (col + 0.5) * size
        y = self.origin[1] + (grid.rows - 1 - row + 0.5) * size
        return f"{location} (row {row}, col {col}; {x:g}, {y:g} m)"

    def place_target(self, location: int) -> str:
        """A target location as a user reads it: :meth:`place` of its cell, and its misses.

        With a detector that misses (``sensor.misses``), location ``j * n + i`` is shown
        as free cell ``i`` ``(missed j)``; every location of a perfect detector's game
        is shown as :meth:`place` shows it.
        """
        n = len(self.grid.free)
        if self.team is not None or not 0 <= location < n * (self.grid.sensor_misses + 1):
            return self.place(location)
        j, i = divmod(location, n)
        return self.place(i) if j == 0 else f"{self.place(i)} (missed {j})"


class CellKind(NamedTuple):
    """What a legend character says of its cells: labels of each side, and no-entry."""

    agent: tuple[str, ...] = ()
    target: tuple[str, ...] = ()
    forbidden: bool = False


@dataclass(frozen=True)
class Side:
    """One player of the game (Section II-A): its start cell, its moves and its labels.

    ``speed`` is cells a step (a 4-connected path), ``may_stay`` whether it may keep its
    cell; ``labels`` name sets of cells (the agent's for guarantees, the target's for
    assumptions).
    """

    start: int
    speed: int = 1
    may_stay: bool = False
    labels: Mapping[str, Set[int]] = field(default_factory=dict)


def sight_work(free: int, rows: int, cols: int, reach: float | None) -> float:
    """About how many cell visits line of sight for every pair costs (pairs x path)."""
    diagonal = math.hypot(rows, cols)
    within = free if reach is None else min(free, math.pi * reach * reach)
    return free * within * (diagonal if reach is None else min(diagonal, reach))


@dataclass(frozen=True)
class Board:
    """The grid of a world: its shape, its obstacle cells, and what the sensor sees."""

    rows: int
    cols: int
    obstacles: Set[int]
    sensor_range: float | None = None
    sensor_misses: int = 0

    def sight_work(self) -> float:
        """About how many cell visits line of sight costs on this grid (:func:`sight_work`)."""
        return sight_work(self.free_cells, self.rows, self.cols, self.sensor_range)

    @property
    def free_cells(self) -> int:
        """How many cells are free."""
        return self.rows * self.cols - len(self.obstacles)


def sides_of(grid: GridWorld) -> tuple[Side, Side]:
    """The agent's and the target's :class:`Side` in ``grid``; :func:`build_world` inverts it."""
    return (
        Side(grid.agent_start, grid.agent_speed, grid.agent_may_stay, grid.agent_labels),
        Side(grid.target_start, grid.target_speed, grid.target_may_stay, grid.target_labels),
    )


def build_world(
    name: str,
    board: Board,
    agent: Side,
    target: Side,
    *,
    target_forbidden: Set[int] = frozenset(),
    partitions: Mapping[str, Sequence[Set[int]]] | None = None,
    spec: str | None = None,
    description: str = "",
    cell_size: float | None = None,
    origin: tuple[float, float] = (0.0, 0.0),
    team: Team | None = None,
    regions: Mapping[str, Set[int]] | None = None,
) -> World:
    """The world of parsed parts; a partition is given as its blocks of free cells.

    ``team`` makes it a team world (:mod:`surveillance_synth.model.team`); ``regions``
    name sets of free cells that cover the map (:mod:`surveillance_synth.model.region`).
    """
    grid = GridWorld(
        rows=board.rows,
        cols=board.cols,
        obstacles=frozenset(board.obstacles),
        agent_start=agent.start,
        target_start=target.start,
        agent_speed=agent.speed,
        target_speed=target.speed,
        agent_may_stay=agent.may_stay,
        target_may_stay=target.may_stay,
        target_forbidden=frozenset(target_forbidden),
        sensor_range=board.sensor_range,
        sensor_misses=board.sensor_misses,
        agent_labels={k: frozenset(v) for k, v in agent.labels.items()},
        target_labels={k: frozenset(v) for k, v in target.labels.items()},
        name=name,
    )
    index = {c: i for i, c in enumerate(grid.free)}
    n, copies = len(index), grid.sensor_misses + 1  # a block holds its cells' every copy

    def locations(block: Set[int]) -> int:
        return bitset.from_iter(j * n + index[c] for c in block for j in range(copies))

    return World(
        grid=grid,
        partitions={
            pname: Partition([locations(block) for block in blocks], n * copies)
            for pname, blocks in (partitions or {}).items()
        },
        spec=spec,
        description=description,
        cell_size=cell_size,
        origin=origin,
        team=team,
        regions={name: frozenset(cells) for name, cells in (regions or {}).items()},
    )
