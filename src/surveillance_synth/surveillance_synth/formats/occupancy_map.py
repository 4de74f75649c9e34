"""map_server maps: the image read and classed pixel by pixel, then down-sampled to cells.

The rules (map_server's pixel classes, when a cell is blocked, the free component kept)
are those of :mod:`.nav2_map`'s module text, which documents the whole import.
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

from surveillance_synth.formats.errors import InputError, shown
from surveillance_synth.formats.fields import (
    YamlSource,
    field_node,
    is_coordinates,
    is_number,
    text_field,
)
from surveillance_synth.formats.files.limits import MAX_WORLD_BYTES, check_locations
from surveillance_synth.formats.files.reading import read_bytes, read_text
from surveillance_synth.formats.world import MAX_CELL_SIZE, MIN_CELL_SIZE

#: The import's logger: a map's warnings keep the name they had before this module was
#: split from :mod:`.nav2_map` (the command line's log lines show it).
logger = logging.getLogger(__name__)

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
    """Each pixel's class, as map_server reads the image (see :mod:`.nav2_map`).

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
    """Read a map_server map YAML and its image (map_server's semantics: :mod:`.nav2_map`)."""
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
    """Cells of ``cell`` metres over the map (:mod:`.nav2_map`'s text: when a cell is blocked)."""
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


def free_component(grid: CellGrid, start: int) -> set[int]:
    """The free cells 4-connected to ``start``."""
    return set(free_steps(grid, start))


def free_steps(grid: CellGrid, start: int) -> dict[int, int]:
    """Each free cell 4-connected to ``start``, with its fewest steps from it (BFS)."""
    steps = {start: 0}
    queue = deque([start])
    while queue:
        v = queue.popleft()
        r, c = divmod(v, grid.cols)
        for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            w = rr * grid.cols + cc
            inside = 0 <= rr < grid.rows and 0 <= cc < grid.cols
            if inside and w not in steps and not grid.blocked[w]:
                steps[w] = steps[v] + 1
                queue.append(w)
    return steps
