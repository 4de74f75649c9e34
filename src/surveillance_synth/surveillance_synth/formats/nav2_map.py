"""Maps a user already has: a Nav2 / map_server map and an overlay, made a grid world.

**The map** is map_server's pair of files: a YAML file (``image``, ``resolution``,
``origin``, ``negate``, ``occupied_thresh``, ``free_thresh``, optional ``mode``) and its
PGM, PNG or BMP image (read with Pillow: 8-bit, or 16-bit grey on its own scale). Each
pixel is classed as map_server does: its shade is the mean of its colour channels (and,
in ``trinary`` mode, of its alpha) on a 0-1 scale, its occupancy ``p`` is
``1 - shade`` (``shade`` with ``negate``), and

- ``trinary`` (the default): occupied when ``p > occupied_thresh``, free when
  ``p < free_thresh``, unknown otherwise;
- ``scale``: a pixel that is not opaque is unknown; otherwise as ``trinary``, and the
  values map_server would scale between the thresholds are unknown here;
- ``raw``: the value ``round(255 shade)`` is an occupancy in percent (map_server's raw
  value); above ``100 occupied_thresh`` occupied, below ``100 free_thresh`` free, and
  everything else unknown.

``origin`` is the map-frame position of the lower-left pixel's corner (a rotated map,
yaw not 0, is refused).

**Down-sampling** to cells of ``cell`` metres (a whole number ``n`` of pixels): the grid's
lower-left cell starts at the map's origin, and cells past the image's top or right edge
are padded with pixels outside the map. A cell is blocked when more than
``block_fraction`` of its ``n x n`` pixels are *bad*: occupied, unknown (unless the user
says unknown space is free), or outside the image. The default fraction 0 blocks a cell
with any bad pixel: a robot never plans through a wall it cannot see. Only the free
component (4-connected) the agent starts in is kept; free cells elsewhere become
obstacles, since neither side can reach them.

**The overlay** (``surveillance-overlay/1``, YAML beside the map) places everything a
world needs in map coordinates, metres in the map frame::

    format: surveillance-overlay/1
    name: lab                          # optional; the map file's name by default
    agent:  {start: [1.5, 2.5], speed: 1, may_stay: false}   # speed: cells per step
    target: {start: [8.0, 3.0], speed: 1, may_stay: true}
    sensor: {range: 6.0, misses: 0}    # metres; null or absent: unlimited; misses:
                                       # consecutive detections the detector may miss
    labels:                            # the agent's labels (GF goal, ...)
      goal: [[9.5, 9.5]]               # a point: the cell containing it
    target_labels:
      den: [{box: [[0, 0], [2, 2]]}]   # a box: every free cell whose centre is inside
    target_may_not_enter: [{box: [[4, 4], [5, 6]]}]
    regions:                           # one drone a region (regions --kstar); a free
      a: [{box: [[0, 0], [5, 10]]}]      #   cell in no box joins the nearest region
      b: [{box: [[5, 0], [10, 10]]}]
    partitions:                        # initial partitions: blocks of regions; free
      rooms: [[{box: [[0, 0], [5, 10]]}], [{box: [[5, 0], [10, 10]]}]]   # cells left over
    spec: "G p10 & GF goal"            #   form one more block

:func:`import_map` returns the :class:`~surveillance_synth.formats.world_file.World` with the map's
geometry (cell size and origin), which :func:`~surveillance_synth.formats.world_file.dump_world`
writes as a ``surveillance-world/1`` file.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from surveillance_synth.formats.errors import InputError, shown
from surveillance_synth.formats.fields import (
    SIDE_FIELDS,
    YamlSource,
    check_format,
    check_keys,
    field_node,
    is_coordinates,
    is_label_name,
    optional_text,
    sensor_misses_field,
    sensor_range_field,
    side_moves,
)
from surveillance_synth.formats.files.limits import MAX_WORLD_BYTES, max_sight_work
from surveillance_synth.formats.files.reading import read_text
from surveillance_synth.formats.map_starts import Starts, given_cell, start_cells, starts_line
from surveillance_synth.formats.occupancy_map import (
    CellGrid,
    MapError,
    OccupancyMap,
    down_sample,
    free_component,
    load_map,
)
from surveillance_synth.formats.world import Board, Side, World, build_world

__all__ = ["CellGrid", "MapError", "OccupancyMap", "down_sample", "import_map", "load_map"]

OVERLAY_FORMAT = "surveillance-overlay/1"


class _Overlay:
    """An overlay file's fields, with positions for its errors (None: no overlay)."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        text = (
            f"format: {OVERLAY_FORMAT}\n"
            if path is None
            else read_text(path, "overlay file", MapError, limit=MAX_WORLD_BYTES)
        )
        self.src = YamlSource(text, "(no overlay)" if path is None else str(path))
        self.top = self.src.mapping(self.src.root, "overlay")
        check_keys(
            self.src,
            self.top,
            {
                "format",
                "name",
                "description",
                "agent",
                "target",
                "sensor",
                "labels",
                "target_labels",
                "target_may_not_enter",
                "partitions",
                "regions",
                "spec",
            },
            "overlay",
        )
        check_format(self.src, self.top, OVERLAY_FORMAT)

    def point(self, value: Any, node: yaml.Node, what: str) -> tuple[float, float]:
        if not is_coordinates(value, 2):
            raise self.src.fail(node, f"{what}: expected [x, y] in metres, got {shown(value)}")
        return float(value[0]), float(value[1])

    def cells(self, grid: CellGrid, node: yaml.Node, what: str, free: set[int]) -> set[int]:
        """The free cells of a list of regions (points and boxes)."""
        regions = self.src.scalar(node)
        if not isinstance(regions, list) or not regions:
            raise self.src.fail(
                node, f"{what}: expected a list of regions ([x, y] or {{box: ...}})"
            )
        items = node.value if isinstance(node, yaml.SequenceNode) else [node] * len(regions)
        reachable = np.zeros((grid.rows, grid.cols), dtype=bool)
        reachable.flat[list(free)] = True
        chosen = np.zeros_like(reachable)
        for i, (region, at) in enumerate(zip(regions, items, strict=True)):
            where = f"{what}[{i}]"
            if isinstance(region, dict):
                if set(region) != {"box"}:
                    raise self.src.fail(
                        at, f"{where}: expected [x, y] or {{box: [[x0, y0], [x1, y1]]}}"
                    )
                box = region["box"]
                if not isinstance(box, list) or len(box) != 2:
                    raise self.src.fail(at, f"{where}.box: expected [[x0, y0], [x1, y1]]")
                (x0, y0), (x1, y1) = (self.point(b, at, f"{where}.box") for b in box)
                inside = _box(grid, sorted((x0, x1)), sorted((y0, y1))) & reachable
                if not inside.any():
                    raise self.src.fail(
                        at, f"{where}: the box holds no centre of a free cell the agent can reach"
                    )
                chosen |= inside
            else:
                x, y = self.point(region, at, where)
                cell = grid.cell_at(x, y)
                if cell is None:
                    raise self.src.fail(at, f"{where}: ({x:g}, {y:g}) is off the map")
                if cell not in free:
                    raise self.src.fail(
                        at,
                        f"{where}: ({x:g}, {y:g}) is in a blocked cell, or one the agent "
                        "cannot reach",
                    )
                chosen.flat[cell] = True
        return {int(c) for c in np.flatnonzero(chosen)}


def _box(grid: CellGrid, xs: list[float], ys: list[float]) -> npt.NDArray[np.bool_]:
    """The cells whose centres lie in the box ``xs`` x ``ys`` (closed), as a grid mask."""
    cols = grid.origin[0] + (np.arange(grid.cols) + 0.5) * grid.cell_size
    ups = grid.origin[1] + (np.arange(grid.rows) + 0.5) * grid.cell_size
    in_x = (xs[0] <= cols) & (cols <= xs[1])
    in_y = ((ys[0] <= ups) & (ups <= ys[1]))[::-1]  # grid row 0 is the top
    return np.outer(in_y, in_x)


def _labels(ov: _Overlay, grid: CellGrid, key: str, free: set[int]) -> dict[str, frozenset[int]]:
    node = field_node(ov.top, key)
    if node is None:
        return {}
    out = {}
    for name, (name_node, value) in ov.src.mapping(node, key).items():
        if not is_label_name(name):
            raise ov.src.fail(name_node, f"{key}: {shown(name)} is not a label name")
        out[name] = frozenset(ov.cells(grid, value, f"{key}.{name}", free))
    return out


def _side(ov: _Overlay, grid: CellGrid, side: str, given: int | None = None) -> Side:
    """``agent`` or ``target``: its start (a point of a free cell), speed and may_stay.

    ``given``: the start cell of an option (``--agent-start``), instead of the overlay's.
    """
    src = ov.src
    node = field_node(ov.top, side)
    if node is None:
        raise src.fail(src.root, f"{side}: missing field ({{start: [x, y]}})")
    fields = src.mapping(node, side)
    check_keys(src, fields, SIDE_FIELDS, side)
    if given is not None:
        return side_moves(src, fields, side, given)
    start_node = field_node(fields, "start")
    if start_node is None:
        raise src.fail(node, f"{side}.start: missing field ([x, y] in metres)")
    x, y = ov.point(src.scalar(start_node), start_node, f"{side}.start")
    cell_no = grid.cell_at(x, y)
    if cell_no is None:
        raise src.fail(start_node, f"{side}.start: ({x:g}, {y:g}) is off the map")
    if grid.blocked[cell_no]:
        raise src.fail(start_node, f"{side}.start: ({x:g}, {y:g}) is in a blocked cell")
    return side_moves(src, fields, side, cell_no)


def _forbidden(ov: _Overlay, grid: CellGrid, free: set[int], target: Side) -> set[int]:
    """``target_may_not_enter``: free cells the target may not enter (not its start)."""
    node = field_node(ov.top, "target_may_not_enter")
    if node is None:
        return set()
    forbidden = ov.cells(grid, node, "target_may_not_enter", free)
    if target.start in forbidden:
        raise ov.src.fail(node, "target_may_not_enter: the target starts there")
    return forbidden


def _partitions(ov: _Overlay, grid: CellGrid, free: set[int]) -> dict[str, list[set[int]]]:
    """``partitions``: blocks of regions, and one more block of the free cells left over."""
    src = ov.src
    node = field_node(ov.top, "partitions")
    if node is None:
        return {}
    partitions = {}
    for pname, (_, value) in src.mapping(node, "partitions").items():
        blocks = src.scalar(value)
        if not isinstance(blocks, list) or not all(isinstance(b, list) for b in blocks):
            raise src.fail(
                value, f"partitions.{pname}: expected a list of blocks (lists of regions)"
            )
        taken: set[int] = set()
        cells_of = []
        for b in range(len(blocks)):
            cells = ov.cells(grid, value.value[b], f"partitions.{pname}[{b}]", free)
            if cells & taken:
                raise src.fail(
                    value.value[b],
                    f"partitions.{pname}[{b}]: {len(cells & taken)} cells are in an "
                    "earlier block too (blocks must not overlap)",
                )
            taken |= cells
            cells_of.append(cells)
        cells_of.append(free - taken)
        partitions[pname] = cells_of
    return partitions


def _regions(ov: _Overlay, grid: CellGrid, free: set[int]) -> dict[str, set[int]]:
    """``regions``: a letter each, with its boxes and points; the rest goes to the nearest.

    A free cell that no region's box holds joins the region its 4-connected steps reach
    first (ties: the region named first), so the regions cover the map and stay
    connected pieces of it.
    """
    src = ov.src
    node = field_node(ov.top, "regions")
    if node is None:
        return {}
    regions: dict[str, set[int]] = {}
    taken: set[int] = set()
    for name, (key, value) in src.mapping(node, "regions").items():
        if len(name) != 1 or not (name.isascii() and name.isalnum()):
            raise src.fail(key, f"regions: {shown(name)} is not one letter or digit")
        cells = ov.cells(grid, value, f"regions.{name}", free)
        if cells & taken:
            raise src.fail(
                value, f"regions.{name}: {len(cells & taken)} cells are in an earlier region too"
            )
        if not cells:
            raise src.fail(value, f"regions.{name}: no free cell lies in it")
        taken |= cells
        regions[name] = cells
    region_of = {c: name for name, cells in regions.items() for c in cells}
    queue = deque(c for cells in regions.values() for c in sorted(cells))
    while queue:
        v = queue.popleft()
        r, c = divmod(v, grid.cols)
        steps = ((r - 1, c), (r, c - 1), (r, c + 1), (r + 1, c))
        for w in (rr * grid.cols + cc for rr, cc in steps if 0 <= cc < grid.cols):
            if w in free and w not in region_of:
                region_of[w] = region_of[v]
                regions[region_of[v]].add(w)
                queue.append(w)
    return regions


def _overlay_world(
    ov: _Overlay,
    grid: CellGrid,
    free: set[int],
    sides: tuple[Side, Side],
    *,
    cell: float,
    map_path: Path | str,
    overlay_path: Path | str | None,
) -> World:
    """The world of the map's cells and the overlay's fields (Section II-A's game parts)."""
    src = ov.src
    reach = sensor_range_field(
        src, field_node(ov.top, "sensor"), math.hypot(grid.rows, grid.cols), "metres", cell
    )
    misses = sensor_misses_field(src, field_node(ov.top, "sensor"))
    forbidden = _forbidden(ov, grid, free, sides[1])
    obstacles = frozenset(c for c in range(grid.rows * grid.cols) if c not in free)
    name = optional_text(src, ov.top, "name", Path(map_path).stem)
    agent = replace(sides[0], labels=_labels(ov, grid, "labels", free))
    target = replace(sides[1], labels=_labels(ov, grid, "target_labels", free))
    board = Board(grid.rows, grid.cols, obstacles, reach, misses)
    work = board.sight_work()
    if work > max_sight_work():
        raise MapError(
            f"{overlay_path or map_path}: line of sight for {len(free)} free cells is about "
            f"{work:.1e} steps of work, at most {max_sight_work():.1e}: give a smaller "
            "sensor.range or a larger --cell"
        )
    partitions = _partitions(ov, grid, free)
    regions = _regions(ov, grid, free)
    description = optional_text(
        src,
        ov.top,
        "description",
        f"Imported from {Path(map_path).name} with {Path(overlay_path).name}, {cell:g} m cells."
        if overlay_path is not None
        else f"Imported from {Path(map_path).name} without an overlay, {cell:g} m cells.",
    )
    return build_world(
        name,
        board,
        agent,
        target,
        target_forbidden=forbidden,
        partitions=partitions,
        regions=regions,
        spec=optional_text(src, ov.top, "spec", None),
        description=description,
        cell_size=float(cell),
        origin=grid.origin,
    )


def import_map(
    map_path: Path | str,
    overlay_path: Path | str | None,
    cell: float,
    *,
    block_fraction: float = 0.0,
    unknown_free: bool = False,
    starts: Starts | None = None,
) -> tuple[World, dict[str, Any]]:
    """The grid world of a map_server map and an overlay, and counts of what was dropped.

    The counts: ``pixels`` of the map, ``blocked`` cells, and ``unreachable`` free cells
    outside the agent's component (made obstacles); ``starts``, one line saying where
    the agent and the target start and why. Without an overlay the starts are
    :mod:`~surveillance_synth.formats.map_starts`'s (``starts``' points, or its
    defaults); with one, ``starts``' points replace the overlay's.
    """
    occupancy = load_map(map_path)
    grid = down_sample(occupancy, cell, block_fraction=block_fraction, unknown_free=unknown_free)
    starts = starts or Starts()
    ov = _Overlay(None if overlay_path is None else Path(overlay_path))
    if overlay_path is None:
        agent_cell, target_cell, said = start_cells(grid, starts)
        agent, target = Side(agent_cell), Side(target_cell)
    else:
        agent, target, said = _overlay_sides(ov, grid, starts)
    free = free_component(grid, agent.start)
    if target.start not in free and starts.target is not None:
        x, y = starts.target
        raise InputError(
            f"--target-start: ({x:g}, {y:g}) cannot be reached from the agent's start "
            "(another free component)"
        )
    if target.start not in free:
        raise ov.src.fail(
            field_node(ov.top, "target"),
            "target.start: the agent cannot reach the target's cell (another free component)",
        )
    counts = {
        "pixels": occupancy.width * occupancy.height,
        "blocked": int(grid.blocked.sum()),
        "unreachable": int((~grid.blocked).sum()) - len(free),
        "starts": said,
    }
    world = _overlay_world(
        ov, grid, free, (agent, target), cell=cell, map_path=map_path, overlay_path=overlay_path
    )
    return world, counts


def _overlay_sides(ov: _Overlay, grid: CellGrid, starts: Starts) -> tuple[Side, Side, str]:
    """The overlay's agent and target, their starts replaced by ``starts``' points."""
    given = {
        side: None if point is None else given_cell(grid, point, f"--{side}-start")
        for side, point in (("agent", starts.agent), ("target", starts.target))
    }
    agent = _side(ov, grid, "agent", given["agent"])
    target = _side(ov, grid, "target", given["target"])
    how = {side: "overlay" if c is None else f"--{side}-start" for side, c in given.items()}
    said = starts_line(grid, (agent.start, how["agent"]), (target.start, how["target"]))
    return agent, target, said
