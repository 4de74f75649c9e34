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
    sensor: {range: null}                        # cells, Euclidean; null: unlimited
    geometry: {cell_size: 0.5, origin: [-3.0, -2.5]}  # optional: metres a cell and the
                                                 #   map-frame corner of the lower-left cell
    partitions:                                  # optional, one letter per free cell
      rows: |
        aaaaa
        ...

The map may also be a list of strings. Cells are numbered row-major. ``start: [row,
col]`` under ``agent`` or ``target`` replaces the ``A`` or ``T`` of the map (for a
start on a labelled cell). Every mistake is reported with the file, line and column.
"""

from __future__ import annotations

import math
import re
import stat
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.formats.bounded import (
    MAX_WORLD_BYTES,
    check_locations,
    compose_yaml,
    max_sight_work,
    read_text,
)
from surveillance_synth.formats.errors import InputError, shown
from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.gridworld import GridWorld

FORMAT = "surveillance-world/1"
RESERVED = "#.AT"
NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
PREDICATE = re.compile(r"p_?[0-9]+\Z")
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

    def to_game(self) -> SurveillanceGame:
        """The ``surveillance-game/1`` game of the world."""
        return self.grid.to_game()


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

    def mapping(self, node: yaml.Node | None, what: str) -> dict[str, tuple[yaml.Node, yaml.Node]]:
        """The fields of a mapping node by name, as (key node, value node)."""
        if not isinstance(node, yaml.MappingNode):
            raise self.fail(node, f"{what}: expected a mapping")
        out: dict[str, tuple[yaml.Node, yaml.Node]] = {}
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


def field_node(fields: dict[str, tuple[yaml.Node, yaml.Node]], key: str) -> yaml.Node | None:
    """The value node of ``key`` in ``fields``, None when absent."""
    return fields[key][1] if key in fields else None


def check_keys(
    src: YamlSource, fields: dict[str, tuple[yaml.Node, yaml.Node]], allowed: set[str], what: str
) -> None:
    """Refuse a field not in ``allowed`` (one line naming it and the ones expected)."""
    for name, (key, _) in fields.items():
        if name not in allowed:
            raise src.fail(
                key,
                f"{what}: unknown field {shown(name)} "
                f"(expected one of {', '.join(sorted(allowed))})",
            )


def _rows(src: YamlSource, node: yaml.Node | None, what: str) -> list[tuple[str, int, int]]:
    """The rows of a map as (text, line, column of the first cell)."""
    if node is None:
        raise src.fail(None, f"{what}: missing field")
    if isinstance(node, yaml.ScalarNode) and isinstance(node.value, str):
        if node.style in ("|", ">"):
            first = node.start_mark.line + 1
            rows = []
            for i, text in enumerate(node.value.rstrip("\n").split("\n")):
                raw = src.lines[first + i] if first + i < len(src.lines) else text
                rows.append((text, first + i, len(raw) - len(raw.lstrip(" "))))
            return rows
        return [(node.value, node.start_mark.line, node.start_mark.column)]
    if isinstance(node, yaml.SequenceNode):
        rows = []
        for item in node.value:
            if not isinstance(item, yaml.ScalarNode) or not isinstance(item.value, str):
                raise src.fail(item, f"{what}: expected a string per row")
            quoted = 1 if item.style in ("'", '"') else 0
            rows.append((item.value, item.start_mark.line, item.start_mark.column + quoted))
        return rows
    raise src.fail(node, f"{what}: expected a block of rows or a list of strings")


def _cells(
    src: YamlSource, rows: list[tuple[str, int, int]], n_cols: int, what: str
) -> Iterator[tuple[int, str, int, int]]:
    """Every cell of a map as (cell number, character, line, column); rows must be even."""
    for r, (row, line, col0) in enumerate(rows):
        if len(row) != n_cols:
            raise src.fail(
                None,
                f"{what}: row {r} has {len(row)} cells, expected {n_cols} (ragged rows)",
                line,
                col0 + min(len(row), n_cols),
            )
        for c, ch in enumerate(row):
            yield r * n_cols + c, ch, line, col0 + c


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


def bool_field(src: YamlSource, node: yaml.Node | None, what: str, default: bool) -> bool:
    """A true/false field; ``default`` when absent."""
    if node is None:
        return default
    value = src.scalar(node)
    if not isinstance(value, bool):
        raise src.fail(node, f"{what}: expected true or false, got {shown(value)}")
    return value


def _names(src: YamlSource, node: yaml.Node | None, what: str) -> list[str]:
    if node is None:
        return []
    value = src.scalar(node)
    items = value if isinstance(value, list) else [value]
    for name in items:
        if not isinstance(name, str) or not NAME.match(name) or PREDICATE.match(name):
            raise src.fail(
                node, f"{what}: {shown(name)} is not a label name (a NAME not shaped like p<K>)"
            )
    return items


def parse_world(text: str, path: str = "<world>") -> World:
    """Parse a ``surveillance-world/1`` document."""
    src = YamlSource(text, path)
    top = src.mapping(src.root, "world")
    check_keys(
        src,
        top,
        {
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
        },
        "world",
    )
    fmt_node = field_node(top, "format")
    if fmt_node is None or src.scalar(fmt_node) != FORMAT:
        raise src.fail(fmt_node, f"format: expected {FORMAT!r}")
    name_node = field_node(top, "name")
    name = text_field(src, name_node, "name") if name_node is not None else Path(path).stem

    legend: dict[str, dict[str, Any]] = {}
    legend_node = field_node(top, "legend")
    if legend_node is not None:
        for char, (key, value) in src.mapping(legend_node, "legend").items():
            if len(char) != 1 or char in RESERVED or char.isspace():
                raise src.fail(
                    key, f"legend: {char!r} must be one character other than {RESERVED!r}"
                )
            entry = src.mapping(value, f"legend.{char}")
            check_keys(src, entry, {"agent", "target", "target_may_not_enter"}, f"legend.{char}")
            legend[char] = {
                "agent": _names(src, field_node(entry, "agent"), f"legend.{char}.agent"),
                "target": _names(src, field_node(entry, "target"), f"legend.{char}.target"),
                "forbidden": bool_field(
                    src,
                    field_node(entry, "target_may_not_enter"),
                    f"legend.{char}.target_may_not_enter",
                    False,
                ),
            }

    rows = _rows(src, field_node(top, "map"), "map")
    if not rows or not rows[0][0]:
        raise src.fail(field_node(top, "map"), "map: expected at least one row")
    n_cols = len(rows[0][0])
    try:
        check_locations(len(rows) * n_cols, f"map: {len(rows)}x{n_cols} cells", WorldError)
    except WorldError as exc:
        raise src.fail(field_node(top, "map"), str(exc)) from None
    obstacles: set[int] = set()
    starts: dict[str, list[tuple[int, int, int]]] = {"A": [], "T": []}
    agent_labels: dict[str, set[int]] = {}
    target_labels: dict[str, set[int]] = {}
    forbidden: set[int] = set()
    for cell, ch, line, col in _cells(src, rows, n_cols, "map"):
        if ch == "#":
            obstacles.add(cell)
        elif ch in "AT":
            starts[ch].append((cell, line, col))
        elif ch in legend:
            for lab in legend[ch]["agent"]:
                agent_labels.setdefault(lab, set()).add(cell)
            for lab in legend[ch]["target"]:
                target_labels.setdefault(lab, set()).add(cell)
            if legend[ch]["forbidden"]:
                forbidden.add(cell)
        elif ch != ".":
            raise src.fail(
                None,
                f"map: unknown character {ch!r} (not '#', '.', 'A', 'T' or in the legend)",
                line,
                col,
            )
    n_rows = len(rows)

    sides: dict[str, dict[str, Any]] = {}
    for side, char in (("agent", "A"), ("target", "T")):
        node = field_node(top, side)
        fields = src.mapping(node, side) if node is not None else {}
        check_keys(src, fields, {"speed", "may_stay", "start"}, side)
        start_node = field_node(fields, "start")
        marks = starts[char]
        if start_node is not None:
            if marks:
                _, line, col = marks[0]
                raise src.fail(
                    None,
                    f"map: {side} start {char!r} and {side}.start both given (two starts)",
                    line,
                    col,
                )
            value = src.scalar(start_node)
            if (
                not isinstance(value, list)
                or len(value) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
                or not (0 <= value[0] < n_rows and 0 <= value[1] < n_cols)
            ):
                raise src.fail(
                    start_node,
                    f"{side}.start: expected [row, col] inside the {n_rows}x{n_cols} map",
                )
            cell = value[0] * n_cols + value[1]
            if cell in obstacles:
                raise src.fail(start_node, f"{side}.start: cell {value} is an obstacle")
        else:
            if not marks:
                raise src.fail(field_node(top, "map"), f"map: no {side} start {char!r}")
            if len(marks) > 1:
                _, line, col = marks[1]
                raise src.fail(
                    None, f"map: a second {side} start {char!r} (one expected)", line, col
                )
            cell = marks[0][0]
        sides[side] = {
            "start": cell,
            "speed": int_field(src, field_node(fields, "speed"), f"{side}.speed", 1, 1),
            "may_stay": bool_field(src, field_node(fields, "may_stay"), f"{side}.may_stay", False),
        }

    sensor_range = sensor_range_field(
        src, field_node(top, "sensor"), math.hypot(n_rows, n_cols), "a number of cells"
    )

    grid = GridWorld(
        rows=n_rows,
        cols=n_cols,
        obstacles=frozenset(obstacles),
        agent_start=sides["agent"]["start"],
        target_start=sides["target"]["start"],
        agent_speed=sides["agent"]["speed"],
        target_speed=sides["target"]["speed"],
        agent_may_stay=sides["agent"]["may_stay"],
        target_may_stay=sides["target"]["may_stay"],
        target_forbidden=frozenset(forbidden),
        sensor_range=sensor_range,
        agent_labels={k: frozenset(v) for k, v in agent_labels.items()},
        target_labels={k: frozenset(v) for k, v in target_labels.items()},
        name=name,
    )
    if sides["target"]["start"] in forbidden:
        raise src.fail(None, "target: the target starts on a cell it may not enter")
    work = sight_work(n_rows * n_cols - len(obstacles), n_rows, n_cols, sensor_range)
    if work > max_sight_work():
        raise src.fail(
            field_node(top, "map"),
            f"map: line of sight for {n_rows * n_cols - len(obstacles)} free cells "
            f"{'with unlimited range' if sensor_range is None else f'within {sensor_range:g}'} "
            f"is about {work:.1e} steps of work, at most {max_sight_work():.1e}: give a "
            "smaller sensor.range (SURVEILLANCE_MAX_SIGHT_WORK raises the bound)",
        )

    partitions: dict[str, Partition] = {}
    parts_node = field_node(top, "partitions")
    if parts_node is not None:
        index = {c: i for i, c in enumerate(grid.free)}
        for pname, (key, value) in src.mapping(parts_node, "partitions").items():
            groups: dict[str, int] = {}
            prow = _rows(src, value, f"partitions.{pname}")
            if len(prow) != n_rows:
                raise src.fail(key, f"partitions.{pname}: {len(prow)} rows, expected {n_rows}")
            for cell, ch, line, col in _cells(src, prow, n_cols, f"partitions.{pname}"):
                if cell in obstacles:
                    if ch != "#":
                        raise src.fail(
                            None,
                            f"partitions.{pname}: {ch!r} on an obstacle, expected '#'",
                            line,
                            col,
                        )
                    continue
                if not ch.isalnum():
                    raise src.fail(
                        None,
                        f"partitions.{pname}: free cell marked {ch!r}, expected a block letter "
                        "(the partition must cover every free cell)",
                        line,
                        col,
                    )
                groups[ch] = groups.get(ch, 0) | 1 << index[cell]
            partitions[pname] = Partition(groups.values(), len(index))

    spec_node = field_node(top, "spec")
    desc_node = field_node(top, "description")
    cell_size, origin = _geometry(src, field_node(top, "geometry"))
    return World(
        grid=grid,
        partitions=partitions,
        spec=text_field(src, spec_node, "spec") if spec_node is not None else None,
        description=text_field(src, desc_node, "description") if desc_node is not None else "",
        cell_size=cell_size,
        origin=origin,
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
    """Whether ``path`` looks like a world file (YAML) rather than a game file (JSON)."""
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
    return not head.startswith("{") and "surveillance-world/1" in head


#: Characters a written world uses for labelled cells (legend) and for partition blocks.
LEGEND_CHARS = "".join(
    c for c in "abcdefghijklmnopqrstuvwxyzBCDEFGHIJKLMNOPQRSUVWXYZ0123456789" if c not in RESERVED
)
BLOCK_CHARS = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789"


class _WorldDumper(yaml.SafeDumper):
    """A dumper that writes text with line breaks as a literal block (maps stay readable)."""


def _text_block(dumper: yaml.SafeDumper, value: str) -> yaml.ScalarNode:
    style = "|" if "\n" in value else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


_WorldDumper.add_representer(str, _text_block)


def dump_world(world: World) -> str:
    """The ``surveillance-world/1`` text of ``world``; :func:`parse_world` reads it back.

    Labelled cells get legend characters (one per distinct set of labels), starts on a
    labelled cell are written as ``start: [row, col]``, and partitions as block letters.
    """
    grid = world.grid
    free = grid.free
    kinds: dict[tuple[tuple[str, ...], tuple[str, ...], bool], str] = {}
    char_of: dict[int, str] = {}
    for cell in free:
        kind = (
            tuple(sorted(n for n, cells in grid.agent_labels.items() if cell in cells)),
            tuple(sorted(n for n, cells in grid.target_labels.items() if cell in cells)),
            cell in grid.target_forbidden,
        )
        if kind == ((), (), False):
            continue
        if kind not in kinds:
            if len(kinds) == len(LEGEND_CHARS):
                raise InputError(
                    f"world {grid.name}: more than {len(LEGEND_CHARS)} distinct sets of labels "
                    "on cells; a world file cannot name them all"
                )
            kinds[kind] = LEGEND_CHARS[len(kinds)]
        char_of[cell] = kinds[kind]
    sides: dict[str, dict[str, Any]] = {}
    marks: dict[int, str] = {}
    for side, char, start, speed, stay in (
        ("agent", "A", grid.agent_start, grid.agent_speed, grid.agent_may_stay),
        ("target", "T", grid.target_start, grid.target_speed, grid.target_may_stay),
    ):
        sides[side] = {"speed": speed, "may_stay": stay}
        if start in char_of or start in marks:
            sides[side]["start"] = list(divmod(start, grid.cols))
        else:
            marks[start] = char
    lines = []
    for r in range(grid.rows):
        row = []
        for c in range(grid.cols):
            cell = r * grid.cols + c
            if cell in grid.obstacles:
                row.append("#")
            else:
                row.append(marks.get(cell) or char_of.get(cell, "."))
        lines.append("".join(row))
    doc: dict[str, Any] = {"format": FORMAT, "name": grid.name}
    if world.description:
        doc["description"] = world.description
    doc["map"] = "\n".join(lines) + "\n"
    if kinds:
        legend = {}
        for (agent, target, forbidden), char in kinds.items():
            entry: dict[str, Any] = {}
            if agent:
                entry["agent"] = list(agent)
            if target:
                entry["target"] = list(target)
            if forbidden:
                entry["target_may_not_enter"] = True
            legend[char] = entry
        doc["legend"] = legend
    doc["agent"] = sides["agent"]
    doc["target"] = sides["target"]
    doc["sensor"] = {"range": grid.sensor_range}
    if world.cell_size is not None or world.origin != (0.0, 0.0):
        doc["geometry"] = {
            "cell_size": world.cell_size if world.cell_size is not None else 1.0,
            "origin": [world.origin[0], world.origin[1]],
        }
    if world.partitions:
        parts = {}
        for name, partition in world.partitions.items():
            blocks = list(partition.blocks)
            if len(blocks) > len(BLOCK_CHARS):
                raise InputError(
                    f"partition {name}: {len(blocks)} blocks, a world file holds at most "
                    f"{len(BLOCK_CHARS)}"
                )
            block_of = {}
            for b, bits in enumerate(blocks):
                for i in bitset.members(bits):
                    block_of[free[i]] = BLOCK_CHARS[b]
            parts[name] = (
                "\n".join(
                    "".join(
                        "#" if (cell := r * grid.cols + c) in grid.obstacles else block_of[cell]
                        for c in range(grid.cols)
                    )
                    for r in range(grid.rows)
                )
                + "\n"
            )
        doc["partitions"] = parts
    if world.spec is not None:
        doc["spec"] = world.spec
    text: str = yaml.dump(
        doc, Dumper=_WorldDumper, sort_keys=False, default_flow_style=None, width=1000
    )
    return text
