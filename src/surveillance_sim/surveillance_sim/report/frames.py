"""The report's frames and GIF: the grid at each step, as in the paper's Figures 8-10.

Frames are ``"P"`` (palette) images built with Pillow: the cells from a numpy index
array, markers and text with :mod:`PIL.ImageDraw` in Pillow's default font; PNG and GIF
are Pillow's encoders. Every colour is one of
:data:`~surveillance_sim.report.palette.PALETTE`, exactly.
"""

from __future__ import annotations

import functools
import io
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from surveillance_msgs_py.grid import GridGeometry
from surveillance_sim.report.palette import (
    ABSTRACT,
    AGENT,
    BLOCK,
    EDGE,
    EXACT,
    FONT_PX,
    GRID,
    GRID_PX,
    INK,
    LINE_PX,
    MARGIN,
    MAX_CELL_PX,
    MIN_CELL_PX,
    OBSTACLE,
    PALETTE,
    PNG_LEVEL,
    PREDICATES,
    REGION,
    SWATCH,
    TARGET,
    WHITE,
    WORD_GAP,
    Color,
)
from surveillance_sim.report.run import Run

LEGEND: tuple[tuple[str, Color, str], ...] = (
    ("fill", OBSTACLE, "obstacle"),
    ("fill", EXACT, "exact belief"),
    ("fill", ABSTRACT, "rest of abstract belief"),
    ("edge", EDGE, "edge of abstract belief"),
    ("block", BLOCK, "partition block boundary"),
    ("agent", AGENT, "agent"),
    ("waypoint", AGENT, "agent's next cell"),
    ("target", TARGET, "target, seen"),
    ("truth", TARGET, "target, unseen (true cell)"),
)

_IX = {color: i for i, color in enumerate(PALETTE)}
_PALETTE_BYTES = bytes(v for color in PALETTE for v in color)


def label_color(run_atoms: Sequence[str], label: str) -> Color:
    """The colour of ``label``'s cells: that of its row in the belief plot."""
    return PREDICATES[run_atoms.index(label) % len(PREDICATES)]


#: What a frame of a team adds to its legend, and what a run on time adds.
TEAM_LEGEND = (("region", REGION, "region boundary"),)
PATH_LEGEND = (("path", AGENT, "flight path since the last frame"),)
TRUTH_PATH_LEGEND = (("path", TARGET, "target's path (true)"),)


def legend_entries(
    truth: bool,
    labels: Sequence[tuple[str, Color]] = (),
    extra: Sequence[tuple[str, Color, str]] = (),
) -> list[tuple[str, Color, str]]:
    """The legend of a frame: :data:`LEGEND`, the labels' cells, ``truth``, ``extra``.

    ``truth`` only if asked; ``extra`` is a team's, a run on time's (:func:`run_legend`).
    """
    entries = [e for e in LEGEND if e[0] != "truth"]
    entries += [("label", color, f"{name} cell (reached)") for name, color in labels]
    return entries + [e for e in LEGEND if truth and e[0] == "truth"] + list(extra)


def run_legend(run: Run, truth: bool) -> list[tuple[str, Color, str]]:
    """What ``run`` adds to :data:`LEGEND`: its regions, its flight paths on time."""
    extra = list(TEAM_LEGEND) if run.regions else []
    if run.continuous and run.agent_path:
        extra += PATH_LEGEND
    if run.continuous and truth and run.target_path:
        extra += TRUTH_PATH_LEGEND
    return extra


def drone_label(name: str) -> str:
    """The words beside a team's drone in a frame: ``a`` of ``drone_a``, else its name."""
    return name.removeprefix("drone_") or name


def auto_cell_px(geometry: GridGeometry) -> int:
    """``report``'s cell size by default: a grid about :data:`GRID_PX` pixels wide.

    Cells of :data:`MIN_CELL_PX` to :data:`MAX_CELL_PX` pixels.
    """
    return max(MIN_CELL_PX, min(MAX_CELL_PX, -(-GRID_PX // geometry.cols)))


@functools.cache
def font() -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """The frames' font: Pillow's own default font at :data:`FONT_PX` pixels."""
    return ImageFont.load_default(size=FONT_PX)


@functools.lru_cache(maxsize=4096)
def text_px(text: str) -> int:
    """Width in pixels of ``text`` in :func:`font`, drawn without anti-aliasing as frames are.

    The advance, or the ink's extent if wider; measured in mode ``"1"``, whose hinting
    makes glyphs wider than the anti-aliased measure says.
    """
    f = font()
    return int(np.ceil(max(f.getlength(text, mode="1"), f.getbbox(text, mode="1")[2])))


@functools.lru_cache(maxsize=4096)
def text_mask(text: str) -> np.ndarray:
    """``text`` drawn with :mod:`PIL.ImageDraw` in :func:`font`: a boolean ink mask.

    It is :data:`LINE_PX` high and :func:`text_px` wide. A frame's caption is put
    together from such phrases; most come back often (sizes repeat), and a cached one
    costs nothing to draw again.
    """
    img = Image.new("1", (max(1, text_px(text)), LINE_PX))
    ImageDraw.Draw(img).text((0, 0), text, fill=1, font=font())
    return np.asarray(img)


def wrap(words: Sequence[str], width: int) -> list[list[str]]:
    """``words`` (phrases kept whole) in lines of at most ``width`` pixels, greedily.

    Phrases on a line are :data:`WORD_GAP` pixels apart; a phrase wider than ``width``
    gets a line of its own. A line never holds more phrases than it would if every
    phrase were wider, so a caption laid out for the widest numbers never needs more
    lines than that layout has.
    """
    lines: list[list[str]] = []
    used = 0
    for word in words:
        w = text_px(word)
        if lines and used + WORD_GAP + w <= width:
            lines[-1].append(word)
            used += WORD_GAP + w
        else:
            lines.append([word])
            used = w
    return lines


def caption_words(step: int, exact: int, abstract: int) -> list[str]:
    """The phrases of frame ``step``'s caption."""
    return [f"step {step}", f"exact {exact}", f"abstract {abstract}"]


@dataclass(frozen=True)
class FrameLayout:
    """Where a frame puts things: the caption on top, the grid below it, the legend beside.

    Every frame of a report has this layout, so the GIF's frames share one size.
    """

    geometry: GridGeometry
    cell_px: int
    truth: bool
    width: int
    height: int
    caption_lines: int
    grid_top: int
    grid_left: int
    legend_left: int
    #: The legend's entries, top to bottom (:func:`legend_entries`).
    legend: tuple[tuple[str, Color, str], ...]

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels, as Pillow gives an image's size."""
        return self.width, self.height

    def cell_box(self, cell: int) -> tuple[int, int]:
        """Top-left pixel ``(y, x)`` of ``cell`` (its grid line)."""
        row, col = divmod(cell, self.geometry.cols)
        return self.grid_top + row * self.cell_px, self.grid_left + col * self.cell_px

    def pixel(self, x: float, y: float) -> tuple[float, float]:
        """The ``(x, y)`` pixel of a position in the map frame (for drawing lines)."""
        g = self.geometry
        col = (x - g.origin[0]) / g.cell_size
        up = (y - g.origin[1]) / g.cell_size
        return self.grid_left + col * self.cell_px, self.grid_top + (g.rows - up) * self.cell_px

    def shade_pixel(self, cell: int) -> tuple[int, int]:
        """A pixel of ``cell`` that shows its shading (no line, marker or edge on it)."""
        y, x = self.cell_box(cell)
        return y + self.cell_px - 2, x + self.cell_px - 2


def frame_layout(
    geometry: GridGeometry,
    cell_px: int,
    *,
    last_step: int,
    truth: bool = False,
    labels: Sequence[tuple[str, Color]] = (),
    extra: Sequence[tuple[str, Color, str]] = (),
) -> FrameLayout:
    """The layout of every frame of a run on ``geometry`` that ends at ``last_step``.

    The canvas is as wide as the grid and the legend beside it, at least; the caption
    is wrapped to that width, with as many lines as the widest caption of the run
    needs (the text keeps its size, however small the map). ``labels`` are the spec's
    labels with their colours, for the legend.
    """
    grid_w, grid_h = geometry.cols * cell_px + 1, geometry.rows * cell_px + 1
    entries = legend_entries(truth, labels, extra)
    legend_w = SWATCH + 6 + max(text_px(words) for _, _, words in entries)
    legend_h = len(entries) * LINE_PX
    width = MARGIN + grid_w + 3 * MARGIN + legend_w + MARGIN
    cells = geometry.rows * geometry.cols
    widest = caption_words(int("8" * len(str(last_step))), cells, cells)
    lines = len(wrap(widest, width - 2 * MARGIN))
    top = MARGIN + lines * LINE_PX + MARGIN
    height = top + max(grid_h, legend_h) + MARGIN
    legend_left = MARGIN + grid_w + 3 * MARGIN
    return FrameLayout(
        geometry, cell_px, truth, width, height, lines, top, MARGIN, legend_left, tuple(entries)
    )


def _marker(draw: ImageDraw.ImageDraw, corner: tuple[int, int], px: int, kind: str) -> None:
    """The agent, waypoint or target mark in the cell of ``px`` pixels at ``corner``."""
    quarter = max(1, px // 4)
    inset = {
        "agent": quarter,
        "waypoint": max(2, px // 8),  # inside the shade pixel (px - 2) and the agent
        "target": min(quarter + 1, (px - 1) // 2),
        "truth": min(quarter + 1, (px - 1) // 2),
    }[kind]
    color = _IX[AGENT if kind in ("agent", "waypoint") else TARGET]
    y0, x0 = corner[0] + inset, corner[1] + inset
    y1, x1 = corner[0] + px - inset, corner[1] + px - inset
    if y1 <= y0:
        return
    if kind in ("agent", "target"):
        draw.rectangle((x0, y0, x1 - 1, y1 - 1), fill=color)
    else:
        draw.rectangle((x0, y0, x1 - 1, y1 - 1), outline=color, width=1)


class FramePainter:
    """Draws the frames of one run in one :class:`FrameLayout` (``"P"`` images).

    What does not change from frame to frame is worked out once: the legend and the
    outer grid lines drawn, the pixels of the partition's block boundaries
    (:meth:`Run.blocks`) and of the labelled cells' corner marks (:meth:`Run.label_cells`)
    found. Each frame fills the cells from an index array, puts those on, marks the
    edge of γ, then the markers and the caption (:mod:`PIL.ImageDraw`).
    """

    def __init__(self, run: Run, cell_px: int = 16, *, truth: bool = False) -> None:
        self.run = run
        last = run.steps[-1] if run.steps else 0
        atoms, cells_of_label = run.atoms(), run.label_cells()
        labels = [(name, label_color(atoms, name)) for name in cells_of_label]
        self.layout = lay = frame_layout(
            run.geometry,
            cell_px,
            last_step=last,
            truth=truth,
            labels=labels,
            extra=run_legend(run, truth),
        )
        g = run.geometry
        self._cells = np.full(g.rows * g.cols, _IX[WHITE], dtype=np.uint8)
        self._obstacles = np.fromiter(sorted(run.obstacles), dtype=np.intp)
        free = np.ones(g.rows * g.cols, dtype=bool)
        free[self._obstacles] = False
        self._free = free.reshape(g.rows, g.cols)
        masks = [(self._block_lines(run.blocks()), _IX[BLOCK])]
        masks += [(self._corners(cells_of_label[name]), _IX[color]) for name, color in labels]
        if run.regions:  # a team's regions: their boundaries, two pixels wide
            lines = self._block_lines(run.regions)
            lines[1:] |= lines[:-1].copy()
            lines[:, 1:] |= lines[:, :-1].copy()
            masks.append((lines, _IX[REGION]))
        self._overlays = [(np.flatnonzero(mask), color) for mask, color in masks]
        base = self._image(np.full((lay.height, lay.width), _IX[WHITE], dtype=np.uint8))
        draw = ImageDraw.Draw(base)
        bottom, right = lay.cell_box(g.rows * g.cols - 1)
        bottom, right = bottom + cell_px, right + cell_px
        draw.line((lay.grid_left, bottom, right, bottom), fill=_IX[GRID])
        draw.line((right, lay.grid_top, right, bottom), fill=_IX[GRID])
        for i, (kind, color, words) in enumerate(lay.legend):
            y, x = lay.grid_top + i * LINE_PX, lay.legend_left
            draw.rectangle((x, y, x + SWATCH - 1, y + SWATCH - 1), outline=_IX[GRID])
            if kind == "fill":
                draw.rectangle((x + 1, y + 1, x + SWATCH - 2, y + SWATCH - 2), fill=_IX[color])
            elif kind == "edge":  # free cell | edge | cell of the abstract belief
                middle = x + SWATCH // 2
                draw.rectangle((middle, y + 1, x + SWATCH - 2, y + SWATCH - 2), fill=_IX[ABSTRACT])
                draw.rectangle((middle - 1, y, middle, y + SWATCH - 1), fill=_IX[color])
            elif kind in ("block", "region"):  # two cells of different blocks / regions
                wide = 1 if kind == "block" else 2
                middle = x + SWATCH // 2
                draw.rectangle((middle, y, middle + wide - 1, y + SWATCH - 1), fill=_IX[color])
            elif kind == "path":
                draw.line((x, y + SWATCH - 2, x + SWATCH - 1, y + 1), fill=_IX[color], width=2)
            elif kind == "label":
                corner = (x + 1, y + 1)
                draw.polygon((corner, (x + 8, y + 1), (x + 1, y + 8)), fill=_IX[color])
            else:
                _marker(draw, (y, x), SWATCH, kind)
            draw.text((x + SWATCH + 6, y), words, fill=_IX[INK], font=font())
        self._base = np.asarray(base).copy()

    @staticmethod
    def _image(indices: np.ndarray) -> Image.Image:
        img = Image.fromarray(indices)  # mode "L"; the palette makes it "P"
        img.putpalette(_PALETTE_BYTES)
        return img

    def _block_lines(self, block: Sequence[int]) -> np.ndarray:
        """Pixels of the grid region on the grid line between free cells of two blocks."""
        g, px = self.run.geometry, self.layout.cell_px
        ids = np.asarray(block).reshape(g.rows, g.cols)
        free = self._free
        mask = np.zeros((g.rows * px, g.cols * px), dtype=bool)
        across = (ids[:-1] != ids[1:]) & free[:-1] & free[1:]  # row r | row r + 1
        along = (ids[:, :-1] != ids[:, 1:]) & free[:, :-1] & free[:, 1:]
        for r, c in np.argwhere(across):
            mask[(r + 1) * px, c * px : (c + 1) * px + 1] = True
        for r, c in np.argwhere(along):
            mask[r * px : (r + 1) * px + 1, (c + 1) * px] = True
        return mask

    def _corners(self, cells: frozenset[int]) -> np.ndarray:
        """Pixels of a small triangle in the top-left corner of each of ``cells``."""
        g, px = self.run.geometry, self.layout.cell_px
        side = max(2, px // 3)  # clear of the agent (px // 4 in) and the shade pixel
        dy, dx = np.mgrid[1 : side + 1, 1 : side + 1]
        keep = dy + dx <= side + 1
        dy, dx = dy[keep], dx[keep]
        mask = np.zeros((g.rows * px, g.cols * px), dtype=bool)
        for cell in cells:
            row, col = divmod(cell, g.cols)
            mask[row * px + dy, col * px + dx] = True
        return mask

    def _cells_of(self, cells: frozenset[int]) -> np.ndarray:
        return np.fromiter(cells, dtype=np.intp, count=len(cells))

    def frame(self, step: int) -> Image.Image:
        """Frame ``step``: caption, obstacles, beliefs shaded, γ's edge, agent, target."""
        run, lay = self.run, self.layout
        g, px = run.geometry, lay.cell_px
        exact = run.exact.get(step, frozenset())
        abstract = run.abstract.get(step, frozenset())
        cells = self._cells.copy()
        cells[self._cells_of(abstract)] = _IX[ABSTRACT]
        cells[self._cells_of(exact)] = _IX[EXACT]
        cells[self._obstacles] = _IX[OBSTACLE]
        grid = cells.reshape(g.rows, g.cols).repeat(px, axis=0).repeat(px, axis=1)
        grid[::px, :] = _IX[GRID]
        grid[:, ::px] = _IX[GRID]
        flat = grid.reshape(-1)  # a view: repeat() made a new, contiguous array
        for pixels, color in self._overlays:
            flat[pixels] = color
        img = self._base.copy()
        top, left = lay.grid_top, lay.grid_left
        img[top : top + g.rows * px, left : left + g.cols * px] = grid
        if abstract:
            self._edges(img, abstract)
        words = caption_words(step, len(exact), len(abstract))
        if step in run.decided_at:  # on time: seconds since the first decision
            words.append(f"{run.decided_at[step] - min(run.decided_at.values()):.1f} s")
        for i, line in enumerate(wrap(words, lay.width - 2 * MARGIN)[: lay.caption_lines]):
            y, x = MARGIN + i * LINE_PX, MARGIN
            for word in line:
                mask = text_mask(word)
                room = img[y : y + LINE_PX, x : x + mask.shape[1]]  # a view, cut at the edge
                room[mask[:, : room.shape[1]]] = _IX[INK]
                x += mask.shape[1] + WORD_GAP
        out = self._image(img)
        draw = ImageDraw.Draw(out)
        if step in run.waypoint:
            _marker(draw, lay.cell_box(run.waypoint[step]), px, "waypoint")
        for where in run.drones.values() or [run.agent]:  # a team: every drone
            if step in where:
                _marker(draw, lay.cell_box(where[step]), px, "agent")
        for name, where in run.drones.items():  # each drone named beside its cell
            if step in where:
                y, x = lay.cell_box(where[step])
                label = drone_label(name)
                last_col = where[step] % g.cols == g.cols - 1  # then left of it
                x = x - text_px(label) - 1 if last_col else x + px + 1
                draw.text((x, y), label, fill=_IX[INK], font=font())
        seen, hidden = run.seen.get(step), run.truth.get(step)
        if seen is not None:
            _marker(draw, lay.cell_box(seen), px, "target")
        elif lay.truth and hidden is not None:
            _marker(draw, lay.cell_box(hidden), px, "truth")
        if run.continuous:
            # on time: where the drone (and, with --truth, the target) flew since the
            # decision before, as positions
            trails = [(run.agent_path, AGENT)] + ([(run.target_path, TARGET)] if lay.truth else [])
            for path, colour in trails:
                points = [lay.pixel(x, y) for x, y in run.between(path, step)]
                if len(points) > 1:
                    draw.line(points, fill=_IX[colour], width=max(1, px // 8))
        return out

    def _edges(self, img: np.ndarray, abstract: frozenset[int]) -> None:
        """Two-pixel lines between a free cell in γ and a free cell out of it.

        γ is a union of partition blocks, so its edge is where blocks of the belief meet
        blocks outside it; next to an obstacle or the border there is nothing to tell.
        """
        lay, g, px = self.layout, self.run.geometry, self.layout.cell_px
        flat = np.zeros(g.rows * g.cols, dtype=bool)
        flat[self._cells_of(abstract)] = True
        inside, free = flat.reshape(g.rows, g.cols), self._free
        # between row r-1 and row r (r = 1 .. rows-1), between column c-1 and column c
        across = (inside[:-1] != inside[1:]) & free[:-1] & free[1:]
        along = (inside[:, :-1] != inside[:, 1:]) & free[:, :-1] & free[:, 1:]
        top, left, color = lay.grid_top, lay.grid_left, _IX[EDGE]
        for r, c in np.argwhere(across):
            y = top + (r + 1) * px
            img[y - 1 : y + 1, left + c * px : left + (c + 1) * px + 1] = color
        for r, c in np.argwhere(along):
            x = left + (c + 1) * px
            img[top + r * px : top + (r + 1) * px + 1, x - 1 : x + 1] = color


def render_frame(run: Run, step: int, cell_px: int = 16, *, truth: bool = False) -> Image.Image:
    """Frame ``step`` of ``run`` as a ``"P"`` image in :data:`PALETTE`.

    Caption (step, belief sizes), obstacles, the exact belief shaded orange, the rest of
    the abstract belief's γ light blue with its edge drawn, the agent, its next cell,
    the target where seen, and the legend. With ``truth`` the target's true cell is
    outlined in red when the agent does not see it (what the agent does not know, for
    whoever analyses the run). :class:`FramePainter` draws many frames faster.
    """
    return FramePainter(run, cell_px, truth=truth).frame(step)


def png_bytes(img: Image.Image) -> bytes:
    """``img`` as a PNG file."""
    out = io.BytesIO()
    img.save(out, format="PNG", compress_level=PNG_LEVEL)
    return out.getvalue()


def gif_bytes(frames: Sequence[Image.Image], delay_cs: int) -> bytes:
    """An animated GIF of ``frames`` (``"P"`` images in :data:`PALETTE`), looping.

    Each frame shows ``delay_cs`` hundredths of a second; the palette is kept as it
    is (``optimize=False``), so every colour comes back exactly.
    """
    if not frames:
        raise ValueError("gif_bytes: no frames")
    out = io.BytesIO()
    frames[0].save(
        out,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=delay_cs * 10,
        loop=0,
        optimize=False,
    )
    return out.getvalue()
