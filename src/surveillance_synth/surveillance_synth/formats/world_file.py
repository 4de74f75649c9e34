"""Grid-world files (``surveillance-world/1``, YAML) that a person writes by hand.

::

    format: surveillance-world/1
    name: paper-5x5
    map: |              # one character per cell, row 0 at the top
      ....A             #   '#' obstacle, '.' free, 'A' agent start, 'T' target start,
      .....             #   any other character: a free cell described in the legend
      .###.
      ...T.
      .....
    legend:             # optional
      G: {agent: [goal], target_may_not_enter: true}
      D: {target: [den]}
    agent:  {speed: 1, may_stay: false}          # cells per step (4-connected path)
    target: {speed: 1, may_stay: false}
    sensor: {range: null, misses: 0}             # cells, Euclidean; null: unlimited;
                                                 # misses: consecutive missed detections
    geometry: {cell_size: 0.5, origin: [-3.0, -2.5]}  # optional: metres a cell and the
                                                 #   map-frame corner of the lower-left cell
    partitions:                                  # optional, one letter per free cell
      rows: |
        aaaaa
        ...

The map (and a partition's or the regions' letters) is a string of rows split at its line
breaks, in any of YAML's scalar styles: a block literal as above, folded, single or double
quoted, plain, or a JSON string, so that a world written by any YAML emitter (or
``json.dump``) reads as the same world; or a list of strings, a row each. A mistake in it
names the line and column the character was written at. Cells are numbered row-major.
``start: [row, col]`` under ``agent`` or ``target`` replaces the ``A`` or ``T`` of the map
(for a start on a labelled cell). Every mistake is reported with the file, line and column.
:func:`dump_world` (:mod:`.world_dump`) writes a world back as such a file.
"""

from __future__ import annotations

import math
import re
import stat
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from surveillance_synth.formats.errors import shown
from surveillance_synth.formats.fields import (
    SIDE_FIELDS,
    Fields,
    TextRows,
    YamlSource,
    bool_field,
    check_format,
    check_keys,
    field_node,
    is_coordinates,
    is_label_name,
    is_number,
    optional_text,
    sensor_misses_field,
    sensor_range_field,
    side_moves,
    text_field,
)
from surveillance_synth.formats.files.limits import MAX_WORLD_BYTES, check_locations, max_sight_work
from surveillance_synth.formats.files.reading import read_text
from surveillance_synth.formats.world import (
    MAX_CELL_SIZE,
    MAX_COORDINATE,
    MIN_CELL_SIZE,
    RESERVED,
    WORLD_FORMAT,
    Board,
    CellKind,
    Side,
    World,
    WorldError,
    build_world,
)
from surveillance_synth.formats.world_dump import dump_world
from surveillance_synth.model.team import Drone, Team

__all__ = ["World", "WorldError", "dump_world", "is_world_file", "load_world", "parse_world"]

TOP_FIELDS = {
    "format",
    "name",
    "description",
    "map",
    "legend",
    "agent",
    "target",
    "sensor",
    "partitions",
    "spec",
    "geometry",
    "team",
    "regions",
}
#: The fields of a team's drone, and the most drones a team world may name.
DRONE_FIELDS = {"name", "start", "speed", "may_stay", "region"}
MAX_DRONES = 16
#: The ``format`` field of a world in JSON or flow style (quoted or not).
_FLOW_WORLD = re.compile(r"""["']?format["']?\s*:\s*["']?surveillance-world/1\b""")


@dataclass
class _Map:
    """The ``map`` field read: its shape, obstacles, start marks and labelled cells.

    ``starts`` holds each ``A`` and ``T`` as (cell, row, column) of ``written``.
    """

    node: yaml.Node | None
    written: TextRows
    rows: int
    cols: int
    obstacles: set[int] = field(default_factory=set)
    starts: dict[str, list[tuple[int, int, int]]] = field(
        default_factory=lambda: {"A": [], "T": []}
    )
    labels: dict[str, dict[str, set[int]]] = field(
        default_factory=lambda: {"agent": {}, "target": {}}
    )
    forbidden: set[int] = field(default_factory=set)

    def mark(self, cell: int, kind: CellKind) -> None:
        """Record the labels and the no-entry of a legend character on ``cell``."""
        for side, names in (("agent", kind.agent), ("target", kind.target)):
            for lab in names:
                self.labels[side].setdefault(lab, set()).add(cell)
        if kind.forbidden:
            self.forbidden.add(cell)


def _cells(
    src: YamlSource, rows: TextRows, n_cols: int, what: str
) -> Iterator[tuple[int, str, int, int]]:
    """Every cell of a map as (cell number, character, row, column); rows must be even."""
    for r, row in enumerate(rows.texts):
        if len(row) != n_cols:
            raise src.fail(
                None,
                f"{what}: row {r} has {len(row)} cells, expected {n_cols} (ragged rows)",
                *rows.at(r, min(len(row), n_cols)),
            )
        for c, ch in enumerate(row):
            yield r * n_cols + c, ch, r, c


def _names(src: YamlSource, node: yaml.Node | None, what: str) -> tuple[str, ...]:
    """A label name or a list of them (none when absent)."""
    if node is None:
        return ()
    value = src.scalar(node)
    items = value if isinstance(value, list) else [value]
    for name in items:
        if not is_label_name(name):
            raise src.fail(
                node, f"{what}: {shown(name)} is not a label name (a NAME not shaped like p<K>)"
            )
    return tuple(items)


def _legend(src: YamlSource, node: yaml.Node | None) -> dict[str, CellKind]:
    """``legend``: what each of the map's own characters says of its cells."""
    legend: dict[str, CellKind] = {}
    if node is None:
        return legend
    for char, (key, value) in src.mapping(node, "legend").items():
        if len(char) != 1 or char in RESERVED or char.isspace():
            raise src.fail(key, f"legend: {char!r} must be one character other than {RESERVED!r}")
        what = f"legend.{char}"
        entry = src.mapping(value, what)
        check_keys(src, entry, {"agent", "target", "target_may_not_enter"}, what)
        legend[char] = CellKind(
            _names(src, field_node(entry, "agent"), f"{what}.agent"),
            _names(src, field_node(entry, "target"), f"{what}.target"),
            bool_field(
                src,
                field_node(entry, "target_may_not_enter"),
                f"{what}.target_may_not_enter",
                False,
            ),
        )
    return legend


def _read_map(src: YamlSource, node: yaml.Node | None, legend: dict[str, CellKind]) -> _Map:
    """``map``: one character a cell, read with the legend."""
    rows = src.rows(node, "map")
    if not rows.texts or not rows.texts[0]:
        raise src.fail(node, "map: expected at least one row")
    n_rows, n_cols = len(rows.texts), len(rows.texts[0])
    try:
        check_locations(n_rows * n_cols, f"map: {n_rows}x{n_cols} cells", WorldError)
    except WorldError as exc:
        raise src.fail(node, str(exc)) from None
    grid = _Map(node, rows, n_rows, n_cols)
    for cell, ch, r, c in _cells(src, rows, n_cols, "map"):
        if ch == "#":
            grid.obstacles.add(cell)
        elif ch in "AT":
            grid.starts[ch].append((cell, r, c))
        elif ch in legend:
            grid.mark(cell, legend[ch])
        elif ch != ".":
            raise src.fail(
                None,
                f"map: unknown character {ch!r} (not '#', '.', 'A', 'T' or in the legend)",
                *rows.at(r, c),
            )
    return grid


def _given_start(src: YamlSource, node: yaml.Node, grid: _Map, side: str) -> int:
    """``<side>.start: [row, col]``: a free cell of the map."""
    value = src.scalar(node)
    if (
        not isinstance(value, list)
        or len(value) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
        or not (0 <= value[0] < grid.rows and 0 <= value[1] < grid.cols)
    ):
        raise src.fail(
            node, f"{side}.start: expected [row, col] inside the {grid.rows}x{grid.cols} map"
        )
    cell: int = value[0] * grid.cols + value[1]
    if cell in grid.obstacles:
        raise src.fail(node, f"{side}.start: cell {value} is an obstacle")
    return cell


def _start(src: YamlSource, fields: Fields, grid: _Map, side: str, char: str) -> int:
    """A side's start: its one mark on the map, or its ``start`` field (not both)."""
    start_node = field_node(fields, "start")
    marks = grid.starts[char]
    if start_node is not None:
        if marks:
            _, r, c = marks[0]
            raise src.fail(
                None,
                f"map: {side} start {char!r} and {side}.start both given (two starts)",
                *grid.written.at(r, c),
            )
        return _given_start(src, start_node, grid, side)
    if not marks:
        raise src.fail(grid.node, f"map: no {side} start {char!r}")
    if len(marks) > 1:
        _, r, c = marks[1]
        raise src.fail(
            None, f"map: a second {side} start {char!r} (one expected)", *grid.written.at(r, c)
        )
    return marks[0][0]


def _side(src: YamlSource, top: Fields, grid: _Map, side: str, char: str) -> Side:
    """``agent`` or ``target``: the side's start, speed and may_stay, its labels from the map."""
    node = field_node(top, side)
    fields = src.mapping(node, side) if node is not None else {}
    check_keys(src, fields, SIDE_FIELDS, side)
    moves = side_moves(src, fields, side, _start(src, fields, grid, side, char))
    return Side(moves.start, moves.speed, moves.may_stay, grid.labels[side])


def _check_sight(src: YamlSource, node: yaml.Node | None, board: Board) -> None:
    """Refuse a world whose line of sight is too much work to compute."""
    work = board.sight_work()
    if work > max_sight_work():
        reach = board.sensor_range
        raise src.fail(
            node,
            f"map: line of sight for {board.free_cells} free cells "
            f"{'with unlimited range' if reach is None else f'within {reach:g}'} "
            f"is about {work:.1e} steps of work, at most {max_sight_work():.1e}: give a "
            "smaller sensor.range (SURVEILLANCE_MAX_SIGHT_WORK raises the bound)",
        )


def _blocks(
    src: YamlSource, key: yaml.Node, value: yaml.Node, grid: _Map, what: str
) -> dict[str, set[int]]:
    """Block letters, one per free cell (a partition's or the regions'): cells per letter."""
    groups: dict[str, set[int]] = {}
    prow = src.rows(value, what)
    if len(prow.texts) != grid.rows:
        raise src.fail(key, f"{what}: {len(prow.texts)} rows, expected {grid.rows}")
    for cell, ch, r, c in _cells(src, prow, grid.cols, what):
        if cell in grid.obstacles:
            if ch != "#":
                raise src.fail(None, f"{what}: {ch!r} on an obstacle, expected '#'", *prow.at(r, c))
            continue
        if not (ch.isascii() and ch.isalnum()):
            raise src.fail(
                None,
                f"{what}: free cell marked {ch!r}, expected a block letter (a-z, A-Z, 0-9) "
                "(the partition must cover every free cell)",
                *prow.at(r, c),
            )
        groups.setdefault(ch, set()).add(cell)
    return groups


def _partitions(src: YamlSource, node: yaml.Node | None, grid: _Map) -> dict[str, list[set[int]]]:
    """``partitions``: named initial partitions (Section III), as blocks of cells."""
    if node is None:
        return {}
    return {
        pname: list(_blocks(src, key, value, grid, f"partitions.{pname}").values())
        for pname, (key, value) in src.mapping(node, "partitions").items()
    }


def _regions(src: YamlSource, top: Fields, grid: _Map) -> dict[str, set[int]]:
    """``regions``: a region letter on every free cell (:mod:`~surveillance_synth.model.region`)."""
    if "regions" not in top:
        return {}
    key, value = top["regions"]
    return dict(sorted(_blocks(src, key, value, grid, "regions").items()))


def _drone(src: YamlSource, item: yaml.Node, grid: _Map, what: str, number: int) -> Drone:
    """One entry of ``team.drones``: its name, start, speed, may_stay and region."""
    entry = src.mapping(item, what)
    check_keys(src, entry, DRONE_FIELDS, what)
    name_node = field_node(entry, "name")
    name = text_field(src, name_node, f"{what}.name") if name_node is not None else f"d{number}"
    if not is_label_name(name):
        raise src.fail(
            name_node,
            f"{what}.name: {shown(name)} is not a NAME (letters, digits, _) not shaped like p<K>",
        )
    start_node = field_node(entry, "start")
    if start_node is None:
        raise src.fail(item, f"{what}.start: missing field (the drone's [row, col])")
    moves = side_moves(src, entry, what, _given_start(src, start_node, grid, what))
    region_node = field_node(entry, "region")
    region = text_field(src, region_node, f"{what}.region") if region_node is not None else None
    return Drone(name, moves.start, moves.speed, moves.may_stay, region)


def _team(src: YamlSource, top: Fields, grid: _Map, regions: dict[str, set[int]]) -> Team | None:
    """``team: {drones: [...], collisions}``: the drones of a team world (:class:`Team`)."""
    node = field_node(top, "team")
    if node is None:
        return None
    if "agent" in top or grid.starts["A"]:
        where = top["agent"][0] if "agent" in top else None
        raise src.fail(
            where or node,
            "team: a team world gives its drones in team.drones, "
            "not an agent field or an 'A' on the map",
        )
    fields = src.mapping(node, "team")
    check_keys(src, fields, {"drones", "collisions"}, "team")
    items = field_node(fields, "drones")
    if not isinstance(items, yaml.SequenceNode) or not 1 <= len(items.value) <= MAX_DRONES:
        raise src.fail(items or node, f"team.drones: expected a list of 1 to {MAX_DRONES} drones")
    collisions = bool_field(src, field_node(fields, "collisions"), "team.collisions", False)
    drones: list[Drone] = []
    for i, item in enumerate(items.value):
        what = f"team.drones[{i}]"
        drone = _drone(src, item, grid, what, i + 1)
        if drone.name in {d.name for d in drones}:
            raise src.fail(item, f"{what}.name: {drone.name!r} names two drones")
        if not collisions and drone.start in {d.start for d in drones}:
            raise src.fail(item, f"{what}.start: another drone starts there (collisions: false)")
        if drone.region is not None and drone.region in {d.region for d in drones}:
            raise src.fail(item, f"{what}.region: region {drone.region!r} has a drone already")
        if drone.region is not None and drone.region not in regions:
            raise src.fail(
                item,
                f"{what}.region: {drone.region!r} is not a region of the world "
                f"({', '.join(regions) or 'none'})",
            )
        drones.append(drone)
    return Team(tuple(drones), collisions)


def parse_world(text: str, path: str = "<world>") -> World:
    """Parse a ``surveillance-world/1`` document."""
    src = YamlSource(text, path)
    top = src.mapping(src.root, "world")
    check_keys(src, top, TOP_FIELDS, "world")
    check_format(src, top, WORLD_FORMAT)
    name = optional_text(src, top, "name", Path(path).stem)
    legend = _legend(src, field_node(top, "legend"))
    grid = _read_map(src, field_node(top, "map"), legend)
    regions = _regions(src, top, grid)
    team = _team(src, top, grid, regions)
    if team is None:
        agent = _side(src, top, grid, "agent", "A")
    else:
        first = team.drones[0]
        agent = Side(first.start, first.speed, first.may_stay, grid.labels["agent"])
    target = _side(src, top, grid, "target", "T")
    diagonal = math.hypot(grid.rows, grid.cols)
    reach = sensor_range_field(src, field_node(top, "sensor"), diagonal, "a number of cells")
    misses = sensor_misses_field(src, field_node(top, "sensor"))
    board = Board(grid.rows, grid.cols, grid.obstacles, reach, misses)
    if target.start in grid.forbidden:
        raise src.fail(None, "target: the target starts on a cell it may not enter")
    _check_sight(src, grid.node, board)
    partitions = _partitions(src, field_node(top, "partitions"), grid)
    cell_size, origin = _geometry(src, field_node(top, "geometry"))
    return build_world(
        name,
        board,
        agent,
        target,
        target_forbidden=grid.forbidden,
        partitions=partitions,
        spec=optional_text(src, top, "spec", None),
        description=optional_text(src, top, "description", ""),
        cell_size=cell_size,
        origin=origin,
        team=team,
        regions=regions,
    )


def _geometry(src: YamlSource, node: yaml.Node | None) -> tuple[float | None, tuple[float, float]]:
    """``geometry: {cell_size, origin}``: metres a cell, and the lower-left cell's corner."""
    if node is None:
        return None, (0.0, 0.0)
    fields = src.mapping(node, "geometry")
    check_keys(src, fields, {"cell_size", "origin"}, "geometry")
    size_node = field_node(fields, "cell_size")
    cell_size = None
    if size_node is not None:
        value = src.scalar(size_node)
        if not is_number(value) or not MIN_CELL_SIZE <= value <= MAX_CELL_SIZE:
            raise src.fail(
                size_node,
                f"geometry.cell_size: expected metres in [{MIN_CELL_SIZE:g}, "
                f"{MAX_CELL_SIZE:g}], got {shown(value)}",
            )
        cell_size = float(value)
    origin_node = field_node(fields, "origin")
    origin = (0.0, 0.0)
    if origin_node is not None:
        value = src.scalar(origin_node)
        if not is_coordinates(value, 2):
            raise src.fail(
                origin_node,
                f"geometry.origin: expected [x, y] in metres (at most {MAX_COORDINATE:g} "
                f"in size), got {shown(value)}",
            )
        origin = (float(value[0]), float(value[1]))
    return cell_size, origin


def load_world(path: Path | str) -> World:
    """Load a world file; every mistake names the file, line and column."""
    return parse_world(read_text(path, "world file", WorldError, limit=MAX_WORLD_BYTES), str(path))


def is_world_file(path: Path | str) -> bool:
    """Whether ``path`` looks like a world file (YAML) rather than a game file (JSON).

    A ``.yaml`` or ``.yml`` file is a world; so is another whose first 4 KB name
    ``surveillance-world/1`` (as its ``format`` when it is in JSON or flow style, whose
    ``{`` a game file starts with too).
    """
    p = Path(path)
    if p.suffix in (".yaml", ".yml"):
        return True
    try:
        if not stat.S_ISREG(p.stat().st_mode):
            return False  # a FIFO or a device is not opened here (the loader refuses it)
        with p.open("rb") as stream:
            head = stream.read(4096).decode("utf-8", errors="replace").lstrip()
    except OSError:
        return False
    if head.startswith("{"):
        return _FLOW_WORLD.search(head) is not None
    return "surveillance-world/1" in head
