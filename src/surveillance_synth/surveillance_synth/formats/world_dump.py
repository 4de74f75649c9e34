"""Writing ``surveillance-world/1`` files: the inverse of :mod:`.world_file`'s reader.

Labelled cells get legend characters (one per distinct set of labels), starts on a
labelled cell are written as ``start: [row, col]``, and partitions as block letters;
:func:`~surveillance_synth.formats.world_file.parse_world` reads the text back to the
same world.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import yaml

from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.world import RESERVED, WORLD_FORMAT, CellKind, World, sides_of
from surveillance_synth.model import bitset
from surveillance_synth.model.gridworld import GridWorld
from surveillance_synth.model.team import Team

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


def _grid_text(grid: GridWorld, char_at: Callable[[int], str]) -> str:
    """Rows of one character a cell, ``#`` on obstacles and ``char_at(cell)`` elsewhere."""
    return (
        "\n".join(
            "".join(
                "#" if (cell := r * grid.cols + c) in grid.obstacles else char_at(cell)
                for c in range(grid.cols)
            )
            for r in range(grid.rows)
        )
        + "\n"
    )


def _legend_chars(grid: GridWorld) -> tuple[dict[CellKind, str], dict[int, str]]:
    """A legend character per distinct kind of labelled cell, and each such cell's."""
    kinds: dict[CellKind, str] = {}
    char_of: dict[int, str] = {}
    for cell in grid.free:
        kind = CellKind(
            tuple(sorted(n for n, cells in grid.agent_labels.items() if cell in cells)),
            tuple(sorted(n for n, cells in grid.target_labels.items() if cell in cells)),
            cell in grid.target_forbidden,
        )
        if kind == CellKind():
            continue
        if kind not in kinds:
            if len(kinds) == len(LEGEND_CHARS):
                raise InputError(
                    f"world {grid.name}: more than {len(LEGEND_CHARS)} distinct sets of labels "
                    "on cells; a world file cannot name them all"
                )
            kinds[kind] = LEGEND_CHARS[len(kinds)]
        char_of[cell] = kinds[kind]
    return kinds, char_of


def _legend_doc(kinds: dict[CellKind, str]) -> dict[str, dict[str, Any]]:
    """The ``legend`` field of the legend characters of :func:`_legend_chars`."""
    legend = {}
    for kind, char in kinds.items():
        entry: dict[str, Any] = {}
        if kind.agent:
            entry["agent"] = list(kind.agent)
        if kind.target:
            entry["target"] = list(kind.target)
        if kind.forbidden:
            entry["target_may_not_enter"] = True
        legend[char] = entry
    return legend


def _sides_doc(
    grid: GridWorld, char_of: dict[int, str], team: bool
) -> tuple[dict[str, dict[str, Any]], dict[int, str]]:
    """The ``agent`` and ``target`` fields, and the start marks the map shows.

    A start on a labelled cell, or on the other side's start, is a ``start`` field. A
    team world has no ``agent`` field: its drones are in ``team``.
    """
    sides: dict[str, dict[str, Any]] = {}
    marks: dict[int, str] = {}
    for side, char, player in zip(("agent", "target"), "AT", sides_of(grid), strict=True):
        if team and side == "agent":
            continue
        sides[side] = {"speed": player.speed, "may_stay": player.may_stay}
        if player.start in char_of or player.start in marks:
            sides[side]["start"] = list(divmod(player.start, grid.cols))
        else:
            marks[player.start] = char
    return sides, marks


def _partition_text(grid: GridWorld, name: str, partition: Partition) -> str:
    """A partition as one block letter a free cell."""
    blocks = list(partition.blocks)
    if len(blocks) > len(BLOCK_CHARS):
        raise InputError(
            f"partition {name}: {len(blocks)} blocks, a world file holds at most {len(BLOCK_CHARS)}"
        )
    free = grid.free
    block_of = {}
    for b, bits in enumerate(blocks):
        for i in bitset.members(bits):
            block_of[free[i % len(free)]] = BLOCK_CHARS[b]  # a cell's copies share a block
    return _grid_text(grid, block_of.__getitem__)


def _team_doc(grid: GridWorld, team: Team) -> dict[str, Any]:
    """The ``team`` field: every drone's name, start, speed, may_stay (and region)."""
    drones = []
    for drone in team.drones:
        entry: dict[str, Any] = {
            "name": drone.name,
            "start": list(divmod(drone.start, grid.cols)),
            "speed": drone.speed,
            "may_stay": drone.may_stay,
        }
        if drone.region is not None:
            entry["region"] = drone.region
        drones.append(entry)
    return {"drones": drones, "collisions": team.collisions}


def dump_world(world: World) -> str:
    """The ``surveillance-world/1`` text of ``world``; :func:`parse_world` reads it back.

    Labelled cells get legend characters (one per distinct set of labels), starts on a
    labelled cell are written as ``start: [row, col]``, and partitions as block letters.
    """
    grid = world.grid
    kinds, char_of = _legend_chars(grid)
    sides, marks = _sides_doc(grid, char_of, world.team is not None)
    doc: dict[str, Any] = {"format": WORLD_FORMAT, "name": grid.name}
    if world.description:
        doc["description"] = world.description
    doc["map"] = _grid_text(grid, lambda cell: marks.get(cell) or char_of.get(cell, "."))
    if kinds:
        doc["legend"] = _legend_doc(kinds)
    if world.team is None:
        doc["agent"] = sides["agent"]
    else:
        doc["team"] = _team_doc(grid, world.team)
    doc["target"] = sides["target"]
    doc["sensor"] = {"range": grid.sensor_range}
    if grid.sensor_misses:
        doc["sensor"]["misses"] = grid.sensor_misses
    if world.cell_size is not None or world.origin != (0.0, 0.0):
        doc["geometry"] = {
            "cell_size": world.cell_size if world.cell_size is not None else 1.0,
            "origin": [world.origin[0], world.origin[1]],
        }
    if world.partitions:
        doc["partitions"] = {
            name: _partition_text(grid, name, partition)
            for name, partition in world.partitions.items()
        }
    if world.regions:
        region_of = {cell: name for name, cells in world.regions.items() for cell in cells}
        doc["regions"] = _grid_text(grid, region_of.__getitem__)
    if world.spec is not None:
        doc["spec"] = world.spec
    text: str = yaml.dump(
        doc, Dumper=_WorldDumper, sort_keys=False, default_flow_style=None, width=1000
    )
    return text
