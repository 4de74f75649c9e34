"""What world files and Nav2 overlays share: YAML fields with positions, sides, assembly.

Both readers (:mod:`.world_file`, :mod:`.nav2_map`) parse the same parts of a grid world,
each from its own notation: the two :class:`Side` s of the game (Section II-A: a start,
a speed, whether it may stay, its labels), the cells the target may not enter, the
sensor's range, named initial partitions (Section III) given as blocks of cells, a
default spec and a description. :func:`build_world` makes the
:class:`~surveillance_synth.model.gridworld.GridWorld` and :class:`World` of those parts,
the one place either reader builds them.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence, Set
from dataclasses import dataclass, field
from typing import Any, NamedTuple, TypeVar

import yaml

from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.formats.bounded import compose_yaml
from surveillance_synth.formats.errors import InputError, shown
from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.gridworld import GridWorld
from surveillance_synth.model.team import Team, team_game

WORLD_FORMAT = "surveillance-world/1"
#: Map characters of their own: obstacle, free, the agent's and the target's start.
RESERVED = "#.AT"
NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
PREDICATE = re.compile(r"p_?[0-9]+\Z")
#: Bounds of ``geometry.cell_size`` (metres) and of a coordinate's size (metres).
MIN_CELL_SIZE = 1e-3
MAX_CELL_SIZE = 1e3
MAX_COORDINATE = 1e7
#: The fields of ``agent`` and ``target`` in a world file and in an overlay.
SIDE_FIELDS = {"speed", "may_stay", "start"}
Default = TypeVar("Default", str, None)
#: A mapping's fields by name, as (key node, value node).
Fields = dict[str, tuple[yaml.Node, yaml.Node]]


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

    def to_game(self) -> SurveillanceGame:
        """The ``surveillance-game/1`` game of the world: the team game for a team world."""
        if self.team is not None:
            return team_game(self.grid, self.team)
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


class YamlSource:
    """Values of a YAML document with the position of every node."""

    def __init__(self, text: str, path: str) -> None:
        self.path = path
        self.lines = text.splitlines()
        self.root = compose_yaml(text, path, WorldError)

    def fail(
        self, node: yaml.Node | None, msg: str, line: int | None = None, col: int | None = None
    ) -> WorldError:
        """The error to raise: ``msg`` at ``node``'s line and column (or the ones given)."""
        if line is None:
            line = node.start_mark.line if node is not None else 0
            col = node.start_mark.column if node is not None else 0
        return WorldError(f"{self.path}:{line + 1}:{(col or 0) + 1}: {msg}")

    def mapping(self, node: yaml.Node | None, what: str) -> Fields:
        """The fields of a mapping node by name, as (key node, value node)."""
        if not isinstance(node, yaml.MappingNode):
            raise self.fail(node, f"{what}: expected a mapping")
        out: Fields = {}
        for key, value in node.value:
            if not isinstance(key, yaml.ScalarNode):
                raise self.fail(key, f"{what}: expected names as keys, got a {key.id}")
            out[str(key.value)] = (key, value)
        return out

    def scalar(self, node: yaml.Node) -> Any:
        """The value of ``node`` by YAML's safe constructor (no re-parsing of the node)."""
        if node is None:
            return None
        try:
            return yaml.constructor.SafeConstructor().construct_object(node, deep=True)
        except yaml.YAMLError as exc:
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise self.fail(node, f"not a plain YAML value ({problem})") from None
        except Exception:  # the safe constructor's own bugs: !!int "", !!bool x
            raise self.fail(
                node, f"not a plain YAML value ({node.tag} {shown(node.value)})"
            ) from None


def sight_work(free: int, rows: int, cols: int, reach: float | None) -> float:
    """About how many cell visits line of sight for every pair costs (pairs x path)."""
    diagonal = math.hypot(rows, cols)
    within = free if reach is None else min(free, math.pi * reach * reach)
    return free * within * (diagonal if reach is None else min(diagonal, reach))


def field_node(fields: Fields, key: str) -> yaml.Node | None:
    """The value node of ``key`` in ``fields``, None when absent."""
    return fields[key][1] if key in fields else None


def check_keys(src: YamlSource, fields: Fields, allowed: set[str], what: str) -> None:
    """Refuse a field not in ``allowed`` (one line naming it and the ones expected)."""
    for name, (key, _) in fields.items():
        if name not in allowed:
            raise src.fail(
                key,
                f"{what}: unknown field {shown(name)} "
                f"(expected one of {', '.join(sorted(allowed))})",
            )


def check_format(src: YamlSource, top: Fields, expected: str) -> None:
    """Refuse a document whose ``format`` field is not ``expected``."""
    node = field_node(top, "format")
    if node is None or src.scalar(node) != expected:
        raise src.fail(node, f"format: expected {expected!r}")


def int_field(src: YamlSource, node: yaml.Node | None, what: str, default: int, low: int) -> int:
    """An integer field ``>= low``; ``default`` when absent."""
    if node is None:
        return default
    value = src.scalar(node)
    if not isinstance(value, int) or isinstance(value, bool) or value < low:
        raise src.fail(node, f"{what}: expected an integer >= {low}, got {shown(value)}")
    return value


def text_field(src: YamlSource, node: yaml.Node, what: str) -> str:
    """A text field: a string, number or boolean scalar; empty (null) is a mistake."""
    value = src.scalar(node)
    if value is None or isinstance(value, (list, dict)):
        got = "an empty value" if value is None else f"a {type(value).__name__}"
        raise src.fail(node, f"{what}: expected text, got {got}")
    return str(value)


def optional_text(src: YamlSource, top: Fields, key: str, default: Default) -> str | Default:
    """The text field ``key`` of ``top``, ``default`` when absent."""
    node = field_node(top, key)
    return text_field(src, node, key) if node is not None else default


def bool_field(src: YamlSource, node: yaml.Node | None, what: str, default: bool) -> bool:
    """A true/false field; ``default`` when absent."""
    if node is None:
        return default
    value = src.scalar(node)
    if not isinstance(value, bool):
        raise src.fail(node, f"{what}: expected true or false, got {shown(value)}")
    return value


def is_label_name(name: object) -> bool:
    """Whether ``name`` may name a label: a NAME not shaped like a predicate ``p<K>``."""
    return isinstance(name, str) and bool(NAME.match(name)) and not PREDICATE.match(name)


def side_moves(src: YamlSource, fields: Fields, side: str, start: int) -> Side:
    """The :class:`Side` starting at ``start`` with the ``speed`` and ``may_stay`` of ``fields``."""
    return Side(
        start=start,
        speed=int_field(src, field_node(fields, "speed"), f"{side}.speed", 1, 1),
        may_stay=bool_field(src, field_node(fields, "may_stay"), f"{side}.may_stay", False),
    )


def is_number(value: Any) -> bool:
    """Whether ``value`` is a finite int or float (not a bool, not an int beyond a float)."""
    if not isinstance(value, int | float) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an integer of hundreds of digits
        return False


def is_coordinates(value: Any, n: int) -> bool:
    """Whether ``value`` is a list of ``n`` finite numbers of at most :data:`MAX_COORDINATE`."""
    return (
        isinstance(value, list)
        and len(value) == n
        and all(is_number(v) and abs(v) <= MAX_COORDINATE for v in value)
    )


def sensor_range_field(
    src: YamlSource,
    node: yaml.Node | None,
    diagonal: float,
    unit: str,
    cell: float = 1.0,
) -> float | None:
    """``sensor: {range}`` in cells (``range / cell``), given in ``unit``.

    None (unlimited) when absent, null, or beyond the map's ``diagonal`` in cells
    (``.inf`` included).
    """
    if node is None:
        return None
    sensor = src.mapping(node, "sensor")
    check_keys(src, sensor, {"range"}, "sensor")
    range_node = field_node(sensor, "range")
    reach = src.scalar(range_node) if range_node is not None else None
    if reach is None:
        return None
    if not isinstance(reach, int | float) or isinstance(reach, bool) or not reach > 0:
        raise src.fail(range_node, f"sensor.range: expected {unit} > 0 or null, got {shown(reach)}")
    if reach >= diagonal * cell:  # compared before dividing: an integer may exceed a float
        return None
    in_cells = float(reach / cell)
    if not in_cells > 0:
        raise src.fail(range_node, f"sensor.range: {shown(reach)} {unit} is too small")
    return in_cells


@dataclass(frozen=True)
class Board:
    """The grid of a world: its shape, its obstacle cells, and what the sensor sees."""

    rows: int
    cols: int
    obstacles: Set[int]
    sensor_range: float | None = None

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
        agent_labels={k: frozenset(v) for k, v in agent.labels.items()},
        target_labels={k: frozenset(v) for k, v in target.labels.items()},
        name=name,
    )
    index = {c: i for i, c in enumerate(grid.free)}
    return World(
        grid=grid,
        partitions={
            pname: Partition(
                [bitset.from_iter(index[c] for c in block) for block in blocks], len(index)
            )
            for pname, blocks in (partitions or {}).items()
        },
        spec=spec,
        description=description,
        cell_size=cell_size,
        origin=origin,
        team=team,
        regions={name: frozenset(cells) for name, cells in (regions or {}).items()},
    )
