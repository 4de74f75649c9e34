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
    sensor: {range: 6.0}               # metres; null or absent: unlimited
    labels:                            # the agent's labels (GF goal, ...)
      goal: [[9.5, 9.5]]               # a point: the cell containing it
    target_labels:
      den: [{box: [[0, 0], [2, 2]]}]   # a box: every free cell whose centre is inside
    target_may_not_enter: [{box: [[4, 4], [5, 6]]}]
    partitions:                        # initial partitions: blocks of regions; free
      rooms: [[{box: [[0, 0], [5, 10]]}], [{box: [[5, 0], [10, 10]]}]]   # cells left over
    spec: "G p10 & GF goal"            #   form one more block

:func:`import_map` returns the :class:`~surveillance_synth.formats.world_file.World` with the map's
geometry (cell size and origin), which :func:`~surveillance_synth.formats.world_file.dump_world`
writes as a ``surveillance-world/1`` file.
"""

from __future__ import annotations

import io
import logging
import math
import os
import warnings
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.formats.bounded import (
    MAX_WORLD_BYTES,
    check_locations,
    max_sight_work,
    read_bytes,
    read_text,
)
from surveillance_synth.formats.errors import InputError, shown
from surveillance_synth.formats.world_file import (
    MAX_CELL_SIZE,
    MIN_CELL_SIZE,
    NAME,
    PREDICATE,
    World,
    YamlSource,
    bool_field,
    check_keys,
    field_node,
    int_field,
    is_coordinates,
    is_number,
    sensor_range_field,
    sight_work,
    text_field,
)
from surveillance_synth.model import bitset
from surveillance_synth.model.gridworld import GridWorld

logger = logging.getLogger(__name__)

OVERLAY_FORMAT = "surveillance-overlay/1"
MODES = ("trinary", "scale", "raw")
#: The most pixels a map image may have (8192 x 8192), checked before it is decoded.
MAX_MAP_PIXELS = 8192 * 8192
#: Image formats map_server's documentation names (PGM is Pillow's "PPM" family).
IMAGE_FORMATS = {"PPM": "PGM/PPM", "PNG": "PNG", "BMP": "BMP"}
#: Pillow's modes of a 16-bit grey image (PGM with maxval above 255, PNG)
SIXTEEN_BIT = ("I;16", "I;16B", "I;16L", "I")
#: Pixel classes.
FREE, OCCUPIED, UNKNOWN = 0, 100, -1


class MapError(InputError):
    """A map, an image or an overlay that cannot be read; the text names the file and field."""


@dataclass(frozen=True)
class OccupancyMap:
    """A map_server map: a class per pixel (image order, row 0 at the top) and its frame."""

    path: str
    pixels: npt.NDArray[np.int8]
    resolution: float
    origin: tuple[float, float]

    @property
    def height(self) -> int:
        """Pixel rows."""
        return int(self.pixels.shape[0])

    @property
    def width(self) -> int:
        """Pixel columns."""
        return int(self.pixels.shape[1])


def _number(src: YamlSource, node: yaml.Node | None, what: str, low: float, high: float) -> float:
    if node is None:
        raise src.fail(src.root, f"{what}: missing field")
    value = src.scalar(node)
    if not is_number(value) or not low <= value <= high:
        raise src.fail(
            node, f"{what}: expected a number in [{low:g}, {high:g}], got {shown(value)}"
        )
    return float(value)


def _classify(image: Any, mode: str, negate: bool, occupied: float, free: float) -> np.ndarray:
    """Each pixel's class, as map_server reads the image (see the module's text).

    A pixel's shade depends only on the sum of its channels, so each possible sum is
    classed once (a table of at most 65 536 entries) and the image is looked up in it:
    one byte a channel and two for the sum, not a float array the size of the map. A
    16-bit grey image is looked up by its value (Pillow scales a PGM's maxval to 65 535).
    """
    has_alpha = image.mode in ("LA", "RGBA", "PA") or "transparency" in image.info
    rgba: npt.NDArray[np.uint8] | None = None
    total: npt.NDArray[np.uint16]
    if image.mode in SIXTEEN_BIT:
        has_alpha = False
        total = np.clip(np.asarray(image), 0, 65535).astype(np.uint16)
        top = 65535
    else:
        rgba = np.asarray(image.convert("RGBA"))
        channels = 4 if mode == "trinary" and has_alpha else 3
        total = rgba[..., 0].astype(np.uint16)
        for c in range(1, channels):
            total += rgba[..., c]
        top = channels * 255
    shade = np.arange(top + 1, dtype=np.float64) / top
    table = np.full(shade.shape, UNKNOWN, dtype=np.int8)
    if mode == "raw":
        percent = np.rint(shade * 255.0)
        table[(percent > 100.0 * occupied) & (percent <= 100)] = OCCUPIED
        table[percent < 100.0 * free] = FREE
    else:
        p = shade if negate else 1.0 - shade
        table[p > occupied] = OCCUPIED
        table[p < free] = FREE
    classes: npt.NDArray[np.int8] = table[total]
    if mode == "scale" and has_alpha and rgba is not None:
        classes[rgba[..., 3] < 255] = UNKNOWN
    return classes


def _read_image(path: Path, what: str) -> Any:
    """The decoded 8-bit image at ``path`` (Pillow), bounded before decoding."""
    from PIL import Image  # noqa: PLC0415 - only maps need Pillow

    data = read_bytes(path, what, MapError)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            image = Image.open(io.BytesIO(data))
            if image.format not in IMAGE_FORMATS:
                raise MapError(
                    f"{path}: {what} is {image.format or 'not an image'}, expected "
                    f"{', '.join(IMAGE_FORMATS.values())}"
                )
            width, height = image.size
            if width * height > MAX_MAP_PIXELS:
                raise MapError(
                    f"{path}: {what} is {width}x{height} pixels, at most {MAX_MAP_PIXELS} pixels"
                )
            if image.mode not in ("1", "L", "LA", "P", "PA", "RGB", "RGBA", *SIXTEEN_BIT):
                raise MapError(
                    f"{path}: {what} has pixel mode {image.mode}, expected an 8-bit grey or "
                    "colour image or a 16-bit grey one"
                )
            image.load()
    except MapError:
        raise
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise MapError(
            f"{path}: {what} has more than {MAX_MAP_PIXELS} pixels (a decompression bomb?)"
        ) from None
    except Image.UnidentifiedImageError:
        raise MapError(
            f"{path}: {what} is not an image (expected {', '.join(IMAGE_FORMATS.values())})"
        ) from None
    except (OSError, SyntaxError, ValueError, Warning) as exc:
        raise MapError(f"{path}: {what} cannot be decoded ({shown(str(exc), 60)})") from None
    return image


def load_map(path: Path | str) -> OccupancyMap:
    """Read a map_server map YAML and its image (module text: map_server's semantics)."""
    p = Path(path)
    src = YamlSource(read_text(p, "map file", MapError, limit=MAX_WORLD_BYTES), str(p))
    top = src.mapping(src.root, "map file")
    known = {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"}
    unknown = sorted(set(top) - known)
    image_node = field_node(top, "image")
    if image_node is None:
        raise src.fail(src.root, "image: missing field (the map's image file)")
    image_name = text_field(src, image_node, "image")
    image_path = Path(os.path.expanduser(image_name))
    if not image_path.is_absolute():
        image_path = p.parent / image_path
    resolution = _number(src, field_node(top, "resolution"), "resolution", 1e-6, 1e3)
    origin_node = field_node(top, "origin")
    if origin_node is None:
        raise src.fail(src.root, "origin: missing field ([x, y, yaw] of the lower-left pixel)")
    origin = src.scalar(origin_node)
    if not is_coordinates(origin, 3):
        raise src.fail(origin_node, f"origin: expected [x, y, yaw] in metres, got {shown(origin)}")
    if origin[2] != 0:
        raise src.fail(
            origin_node, f"origin: yaw {origin[2]:g} rad: a rotated map is not supported"
        )
    negate_node = field_node(top, "negate")
    negate = False
    if negate_node is not None:
        value = src.scalar(negate_node)
        if value not in (0, 1) or not isinstance(value, int):
            raise src.fail(negate_node, f"negate: expected 0, 1, true or false, got {shown(value)}")
        negate = bool(value)
    occupied = _number(src, field_node(top, "occupied_thresh"), "occupied_thresh", 0.0, 1.0)
    free = _number(src, field_node(top, "free_thresh"), "free_thresh", 0.0, 1.0)
    if not free < occupied:
        raise src.fail(
            field_node(top, "free_thresh"),
            f"free_thresh: {free:g} must be below occupied_thresh {occupied:g}",
        )
    mode_node = field_node(top, "mode")
    mode = "trinary" if mode_node is None else text_field(src, mode_node, "mode")
    if mode not in MODES:
        raise src.fail(mode_node, f"mode: expected one of {', '.join(MODES)}, got {shown(mode)}")
    image = _read_image(image_path, "map image")
    pixels = _classify(image, mode, negate, occupied, free)
    if unknown:
        more = f" and {len(unknown) - 3} more" if len(unknown) > 3 else ""
        logger.warning(
            "%s: not map_server's, ignored: %s%s",
            p,
            ", ".join(shown(n) for n in unknown[:3]),
            more,
        )
    return OccupancyMap(str(p), pixels, resolution, (float(origin[0]), float(origin[1])))


@dataclass(frozen=True)
class CellGrid:
    """The grid a map down-samples to: ``blocked`` row-major, row 0 at the top (world order)."""

    rows: int
    cols: int
    cell_size: float
    origin: tuple[float, float]
    blocked: npt.NDArray[np.bool_]

    def cell_at(self, x: float, y: float) -> int | None:
        """The cell containing map point ``(x, y)``, None off the grid."""
        col = math.floor((x - self.origin[0]) / self.cell_size)
        up = math.floor((y - self.origin[1]) / self.cell_size)
        if not (0 <= col < self.cols and 0 <= up < self.rows):
            return None
        return (self.rows - 1 - up) * self.cols + col


def down_sample(
    occupancy: OccupancyMap,
    cell: float,
    *,
    block_fraction: float = 0.0,
    unknown_free: bool = False,
) -> CellGrid:
    """Cells of ``cell`` metres over the map (module text: when a cell is blocked)."""
    if not MIN_CELL_SIZE <= cell <= MAX_CELL_SIZE:
        raise MapError(
            f"--cell {cell:g}: expected metres in [{MIN_CELL_SIZE:g}, {MAX_CELL_SIZE:g}]"
        )
    ratio = cell / occupancy.resolution
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-6 * ratio:
        raise MapError(
            f"--cell {cell:g}: expected a whole multiple of the map's resolution "
            f"{occupancy.resolution:g} m"
        )
    if not 0.0 <= block_fraction < 1.0:
        raise MapError(f"--block-fraction {block_fraction:g}: expected a fraction in [0, 1)")
    rows = -(-occupancy.height // n)
    cols = -(-occupancy.width // n)
    check_locations(rows * cols, f"{occupancy.path}: {rows}x{cols} cells of {cell:g} m", MapError)
    if rows * cols * n * n > 2 * MAX_MAP_PIXELS:
        raise MapError(
            f"--cell {cell:g}: {n}x{n} pixels a cell pad the {occupancy.width}x"
            f"{occupancy.height} map to more than {2 * MAX_MAP_PIXELS} pixels: give a smaller cell"
        )
    bad = occupancy.pixels == OCCUPIED
    if not unknown_free:
        bad |= occupancy.pixels == UNKNOWN
    # bottom-up, padded above and to the right with pixels outside the map (bad)
    padded = np.ones((rows * n, cols * n), dtype=bool)
    padded[: occupancy.height, : occupancy.width] = bad[::-1]
    counts = padded.reshape(rows, n, cols, n).sum(axis=(1, 3))
    blocked = (counts > block_fraction * n * n)[::-1].reshape(-1)
    return CellGrid(rows, cols, float(cell), occupancy.origin, blocked)


def _component(grid: CellGrid, start: int) -> set[int]:
    """The free cells 4-connected to ``start``."""
    seen = {start}
    queue = deque([start])
    while queue:
        v = queue.popleft()
        r, c = divmod(v, grid.cols)
        for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            w = rr * grid.cols + cc
            inside = 0 <= rr < grid.rows and 0 <= cc < grid.cols
            if inside and w not in seen and not grid.blocked[w]:
                seen.add(w)
                queue.append(w)
    return seen


class _Overlay:
    """An overlay file's fields, with positions for its errors."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.src = YamlSource(
            read_text(path, "overlay file", MapError, limit=MAX_WORLD_BYTES), str(path)
        )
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
                "spec",
            },
            "overlay",
        )
        fmt = field_node(self.top, "format")
        if fmt is None or self.src.scalar(fmt) != OVERLAY_FORMAT:
            raise self.src.fail(fmt, f"format: expected {OVERLAY_FORMAT!r}")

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
        if not NAME.match(name) or PREDICATE.match(name):
            raise ov.src.fail(name_node, f"{key}: {shown(name)} is not a label name")
        out[name] = frozenset(ov.cells(grid, value, f"{key}.{name}", free))
    return out


def import_map(
    map_path: Path | str,
    overlay_path: Path | str,
    cell: float,
    *,
    block_fraction: float = 0.0,
    unknown_free: bool = False,
) -> tuple[World, dict[str, int]]:
    """The grid world of a map_server map and an overlay, and counts of what was dropped.

    The counts: ``pixels`` of the map, ``blocked`` cells, and ``unreachable`` free cells
    outside the agent's component (made obstacles).
    """
    occupancy = load_map(map_path)
    grid = down_sample(occupancy, cell, block_fraction=block_fraction, unknown_free=unknown_free)
    ov = _Overlay(Path(overlay_path))
    src = ov.src
    starts: dict[str, int] = {}
    sides: dict[str, dict[str, Any]] = {}
    for side in ("agent", "target"):
        node = field_node(ov.top, side)
        if node is None:
            raise src.fail(src.root, f"{side}: missing field ({{start: [x, y]}})")
        fields = src.mapping(node, side)
        check_keys(src, fields, {"start", "speed", "may_stay"}, side)
        start_node = field_node(fields, "start")
        if start_node is None:
            raise src.fail(node, f"{side}.start: missing field ([x, y] in metres)")
        x, y = ov.point(src.scalar(start_node), start_node, f"{side}.start")
        cell_no = grid.cell_at(x, y)
        if cell_no is None:
            raise src.fail(start_node, f"{side}.start: ({x:g}, {y:g}) is off the map")
        if grid.blocked[cell_no]:
            raise src.fail(start_node, f"{side}.start: ({x:g}, {y:g}) is in a blocked cell")
        starts[side] = cell_no
        sides[side] = {
            "speed": int_field(src, field_node(fields, "speed"), f"{side}.speed", 1, 1),
            "may_stay": bool_field(src, field_node(fields, "may_stay"), f"{side}.may_stay", False),
        }
    free = _component(grid, starts["agent"])
    if starts["target"] not in free:
        raise src.fail(
            field_node(ov.top, "target"),
            "target.start: the agent cannot reach the target's cell (another free component)",
        )
    counts = {
        "pixels": occupancy.width * occupancy.height,
        "blocked": int(grid.blocked.sum()),
        "unreachable": int((~grid.blocked).sum()) - len(free),
    }
    sensor_range = sensor_range_field(
        src, field_node(ov.top, "sensor"), math.hypot(grid.rows, grid.cols), "metres", cell
    )
    forbidden: set[int] = set()
    forbid_node = field_node(ov.top, "target_may_not_enter")
    if forbid_node is not None:
        forbidden = ov.cells(grid, forbid_node, "target_may_not_enter", free)
        if starts["target"] in forbidden:
            raise src.fail(forbid_node, "target_may_not_enter: the target starts there")
    obstacles = frozenset(c for c in range(grid.rows * grid.cols) if c not in free)
    name_node = field_node(ov.top, "name")
    name = text_field(src, name_node, "name") if name_node is not None else Path(map_path).stem
    world_grid = GridWorld(
        rows=grid.rows,
        cols=grid.cols,
        obstacles=obstacles,
        agent_start=starts["agent"],
        target_start=starts["target"],
        agent_speed=sides["agent"]["speed"],
        target_speed=sides["target"]["speed"],
        agent_may_stay=sides["agent"]["may_stay"],
        target_may_stay=sides["target"]["may_stay"],
        target_forbidden=frozenset(forbidden),
        sensor_range=sensor_range,
        agent_labels=_labels(ov, grid, "labels", free),
        target_labels=_labels(ov, grid, "target_labels", free),
        name=name,
    )
    work = sight_work(len(free), grid.rows, grid.cols, sensor_range)
    if work > max_sight_work():
        raise MapError(
            f"{overlay_path}: line of sight for {len(free)} free cells is about {work:.1e} "
            f"steps of work, at most {max_sight_work():.1e}: give a smaller sensor.range or "
            "a larger --cell"
        )
    partitions = {}
    parts_node = field_node(ov.top, "partitions")
    if parts_node is not None:
        index = {c: i for i, c in enumerate(world_grid.free)}
        for pname, (_, value) in src.mapping(parts_node, "partitions").items():
            blocks = src.scalar(value)
            if not isinstance(blocks, list) or not all(isinstance(b, list) for b in blocks):
                raise src.fail(
                    value, f"partitions.{pname}: expected a list of blocks (lists of regions)"
                )
            taken: set[int] = set()
            masks = []
            for b in range(len(blocks)):
                cells = ov.cells(grid, value.value[b], f"partitions.{pname}[{b}]", free)
                if cells & taken:
                    raise src.fail(
                        value.value[b],
                        f"partitions.{pname}[{b}]: {len(cells & taken)} cells are in an "
                        "earlier block too (blocks must not overlap)",
                    )
                taken |= cells
                masks.append(bitset.from_iter(index[c] for c in cells))
            masks.append(bitset.from_iter(index[c] for c in free - taken))
            partitions[pname] = Partition(masks, len(index))
    spec_node = field_node(ov.top, "spec")
    desc_node = field_node(ov.top, "description")
    description = (
        text_field(src, desc_node, "description")
        if desc_node is not None
        else f"Imported from {Path(map_path).name} with {Path(overlay_path).name}, "
        f"{cell:g} m cells."
    )
    world = World(
        grid=world_grid,
        partitions=partitions,
        spec=text_field(src, spec_node, "spec") if spec_node is not None else None,
        description=description,
        cell_size=float(cell),
        origin=grid.origin,
    )
    return world, counts
