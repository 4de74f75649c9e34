"""``report``: a recorded run turned into pictures and a summary.

A bag of a run (:mod:`surveillance_sim.nodes.recorder_node`) in; files out, in ``--out``:

- ``frames/step_NNNNN.png``: the grid at each step, as in the paper's Figures 8-10:
  obstacles dark, the exact belief of the executor at that step shaded orange, the rest
  of the abstract belief's concretization γ light blue, the edge of γ (where it meets
  free cells outside it) as a dark teal line, the partition's block boundaries as grey
  lines, the cells of each label of the spec (``goal``) where it held with a corner in
  the label's colour, the agent a blue square and its next cell (the executor's
  waypoint) a blue outline, the target a red square where the agent saw it (with
  ``--truth`` a red outline where it was when unseen); a caption with the step and
  the belief sizes above, a legend of all of it beside the grid. The bag holds neither
  the partition nor the labels' cells: the blocks are what the run's abstract beliefs
  tell apart (:meth:`Run.blocks`), the labelled cells those the agent was sent to
  while the label held (:meth:`Run.label_cells`);
- ``run.gif``: the same frames, animated, in the same palette;
- ``belief.png``: abstract belief size, exact belief size and its part outside the
  agent's sight (what ``G pK`` bounds) over the steps, the threshold K as a labelled
  dashed red line, and one row per predicate of the spec marking the steps where it
  held, in the colour its cells have in the frames (matplotlib);
- ``summary.txt`` and ``summary.json``: steps, largest beliefs, visits and longest gaps,
  faults, whether the spec held (:func:`surveillance_sim.report.summary.summarize`), and what
  the bag holds.

Frames are ``"P"`` (palette) images built with Pillow: the cells from a numpy index
array, markers and text with :mod:`PIL.ImageDraw` in Pillow's default font; PNG and GIF
are Pillow's encoders. Every colour is one of :data:`PALETTE`, exactly.

Frame t shows the messages stamped with step t: the simulator's agent pose and
detection, and the executor's beliefs after its decision at t. A bag that is not a
complete recording of a run is refused with one line and exit status 2.
"""

from __future__ import annotations

import argparse
import atexit
import functools
import io
import json
import os
import re
import shutil
import stat
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from surveillance_msgs_py import exit_status, topics
from surveillance_msgs_py.convert import belief_cells, detection_cell, map_from_msg, pose_cell
from surveillance_msgs_py.grid import GridGeometry, MessageError
from surveillance_sim.recording.bag import Bag, BagError, BagMessage, read_bag
from surveillance_sim.report.summary import summarize
from surveillance_synth.formats.bounded import write_atomic

EXIT_BAD_INPUT = exit_status.BAD_INPUT

Color = tuple[int, int, int]

WHITE: Color = (255, 255, 255)
GRID = (205, 205, 205)
OBSTACLE = (70, 70, 70)
ABSTRACT = (170, 205, 240)
EXACT = (245, 160, 60)
AGENT = (30, 70, 200)
TARGET = (210, 30, 30)
INK = (0, 0, 0)
EDGE = (20, 110, 120)
BLOCK = (120, 120, 120)
THRESHOLD = (220, 40, 40)
VISIT = (40, 160, 60)
UNKNOWN = (150, 80, 20)
#: The plot's colours for the spec's predicates, in turn.
PREDICATES = (VISIT, (130, 60, 170), (20, 140, 160), (90, 90, 90))

#: The frames' palette (the GIF's): every colour a frame uses, in index order.
PALETTE: tuple[Color, ...] = (
    *(WHITE, GRID, OBSTACLE, ABSTRACT, EXACT, AGENT, TARGET, INK, EDGE, BLOCK),
    *PREDICATES,
)
_IX = {color: i for i, color in enumerate(PALETTE)}
_PALETTE_BYTES = bytes(v for color in PALETTE for v in color)

#: Size in pixels of the frames' text (Pillow's default font), and its line height.
FONT_PX = 11
LINE_PX = 14
#: Blank border around a frame, and the side of a legend swatch.
MARGIN = 4
SWATCH = 13
#: Pixels between the phrases of a caption line.
WORD_GAP = 12
#: zlib level of the frames' PNG files (1: fastest; the frames are flat colour).
PNG_LEVEL = 1


@dataclass
class Run:
    """What a bag says about a run, by step."""

    geometry: GridGeometry
    obstacles: frozenset[int]
    agent: dict[int, int] = field(default_factory=dict)
    seen: dict[int, int | None] = field(default_factory=dict)
    truth: dict[int, int] = field(default_factory=dict)
    waypoint: dict[int, int] = field(default_factory=dict)
    exact: dict[int, frozenset[int]] = field(default_factory=dict)
    abstract: dict[int, frozenset[int]] = field(default_factory=dict)
    sim: dict[int, dict[str, str]] = field(default_factory=dict)
    executor: dict[int, dict[str, str]] = field(default_factory=dict)
    synthesis: dict[str, str] | None = None

    @property
    def steps(self) -> list[int]:
        """Every step the simulator reported, in order."""
        return sorted(self.sim)

    def threshold(self) -> int | None:
        """The K of the spec's ``G pK`` the executor reports, if any."""
        for values in self.executor.values():
            if values.get("threshold"):
                return int(values["threshold"])
        return None

    def atoms(self) -> list[str]:
        """The spec's predicates the executor reports on (``holds:ATOM``), in its order."""
        keys = dict.fromkeys(key for values in self.executor.values() for key in values)
        return [key.removeprefix("holds:") for key in keys if key.startswith("holds:")]

    def label_cells(self) -> dict[str, frozenset[int]]:
        """For each agent label of the spec (``goal``), the cells where it held in the run.

        A label holds at a decision when its waypoint is in the label, so these are the
        label's cells the agent was sent to; the bag has no list of the label's cells.
        ``pK`` (a belief size) and negated labels say nothing of a cell.
        """
        out: dict[str, frozenset[int]] = {}
        for atom in self.atoms():
            if atom.startswith("!") or re.fullmatch(r"p\d+", atom):
                continue
            out[atom] = frozenset(
                int(values["waypoint"])
                for values in self.executor.values()
                if values.get(f"holds:{atom}") == "True" and values.get("waypoint", "")
            )
        return out

    def blocks(self) -> list[int]:
        """Per cell, a number for the partition block the run's abstract beliefs put it in.

        The bag does not hold the partition, but every abstract belief is a union of its
        blocks: cells that are in the same abstract beliefs throughout the run are one
        block as far as the run shows (blocks always seen together stay one). Obstacles
        are -1.
        """
        cells = self.geometry.rows * self.geometry.cols
        beliefs = sorted({b for b in self.abstract.values() if b}, key=sorted)
        member = np.zeros((len(beliefs), cells), dtype=bool)
        for i, belief in enumerate(beliefs):
            member[i, list(belief)] = True
        _, block = np.unique(member, axis=1, return_inverse=True)
        out = [int(b) for b in np.asarray(block).reshape(-1)]
        for cell in self.obstacles:
            out[cell] = -1
        return out


def _topic(bag: Bag, name: str) -> str | None:
    """The bag's topic for the suite's ``name`` (in the root or in one namespace)."""
    exact = "/" + name
    if exact in bag.topics:
        return exact
    found = sorted(t for t in bag.topics if t.endswith(exact))
    return found[0] if found else None


def _messages(bag: Bag, name: str) -> list[BagMessage]:
    topic = _topic(bag, name)
    return [] if topic is None else bag.on(topic)


def _decode(bag: Bag, msg: BagMessage) -> Any:
    try:
        return msg.decode()
    except Exception as exc:  # the CDR reader raises struct/index errors on damage
        why = " ".join(str(exc).split())
        raise BagError(
            f"{bag.path}: {msg.topic}: damaged message, it does not decode: {why}"
        ) from exc


def load_run(bag: Bag) -> Run:
    """The run a bag recorded; :class:`BagError` when it is not a recording of a run."""
    if not bag.messages:
        raise BagError(f"{bag.path}: the bag has no messages")
    maps = _messages(bag, topics.MAP)
    if not maps:
        raise BagError(
            f"{bag.path}: no message on {topics.MAP}: record the simulator's topics "
            f"(the bag has {', '.join(sorted(bag.topics)) or 'no topics'})"
        )
    statuses = _messages(bag, topics.SIM_STATUS)
    if not statuses:
        raise BagError(f"{bag.path}: no message on {topics.SIM_STATUS}: the run has no steps")
    current = topics.MAP
    try:
        geometry, obstacles = map_from_msg(_decode(bag, maps[-1]), frame=None)
        run = Run(geometry, obstacles)

        def status(msg: Any) -> tuple[int, dict[str, str]]:
            values = _key_values(msg)
            return int(values["step"]), values

        readers: list[tuple[str, dict[int, Any], Callable[[Any], tuple[int, Any]]]] = [
            (topics.SIM_STATUS, run.sim, status),
            (topics.EXECUTOR_STATUS, run.executor, status),
            (topics.AGENT_POSE, run.agent, lambda m: pose_cell(geometry, m)),
            (topics.TARGET_TRUTH, run.truth, lambda m: pose_cell(geometry, m)),
            (topics.WAYPOINT, run.waypoint, lambda m: pose_cell(geometry, m)),
            (topics.DETECTION, run.seen, lambda m: detection_cell(geometry, m)),
            (topics.BELIEF_EXACT, run.exact, lambda m: belief_cells(m, geometry.frame)),
            (topics.BELIEF_ABSTRACT, run.abstract, lambda m: belief_cells(m, geometry.frame)),
        ]
        for current, into, read in readers:
            for m in _messages(bag, current):
                step, value = read(_decode(bag, m))
                into[step] = value  # the last message of a step wins
        current = topics.SYNTHESIS_SUMMARY
        summaries = _messages(bag, current)
        if summaries:
            run.synthesis = _key_values(_decode(bag, summaries[-1]), stepped=False)
    except (MessageError, KeyError, ValueError) as exc:
        raise BagError(f"{bag.path}: {current}: {exc}") from exc
    return run


def _key_values(msg: Any, *, stepped: bool = True) -> dict[str, str]:
    values = {str(kv.key): str(kv.value) for kv in msg.values}
    if stepped and "step" not in values:
        raise MessageError("values: expected a 'step' key")
    return values


#: What the legend shows, in order: (marker, colour, words); then one ``label`` entry
#: per label of the spec, and ``truth`` only with --truth.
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


def label_color(run_atoms: Sequence[str], label: str) -> Color:
    """The colour of ``label``'s cells: that of its row in the belief plot."""
    return PREDICATES[run_atoms.index(label) % len(PREDICATES)]


def legend_entries(
    truth: bool, labels: Sequence[tuple[str, Color]] = ()
) -> list[tuple[str, Color, str]]:
    """The legend of a frame: :data:`LEGEND`, the labels' cells, ``truth`` if asked."""
    entries = [e for e in LEGEND if e[0] != "truth"]
    entries += [("label", color, f"{name} cell (reached)") for name, color in labels]
    return entries + [e for e in LEGEND if truth and e[0] == "truth"]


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
) -> FrameLayout:
    """The layout of every frame of a run on ``geometry`` that ends at ``last_step``.

    The canvas is as wide as the grid and the legend beside it, at least; the caption
    is wrapped to that width, with as many lines as the widest caption of the run
    needs (the text keeps its size, however small the map). ``labels`` are the spec's
    labels with their colours, for the legend.
    """
    grid_w, grid_h = geometry.cols * cell_px + 1, geometry.rows * cell_px + 1
    entries = legend_entries(truth, labels)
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
            run.geometry, cell_px, last_step=last, truth=truth, labels=labels
        )
        g = run.geometry
        self._cells = np.full(g.rows * g.cols, _IX[WHITE], dtype=np.uint8)
        self._obstacles = np.fromiter(sorted(run.obstacles), dtype=np.intp)
        free = np.ones(g.rows * g.cols, dtype=bool)
        free[self._obstacles] = False
        self._free = free.reshape(g.rows, g.cols)
        masks = [(self._block_lines(run.blocks()), _IX[BLOCK])]
        masks += [(self._corners(cells_of_label[name]), _IX[color]) for name, color in labels]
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
            elif kind == "block":  # two cells of different blocks
                draw.line((x + SWATCH // 2, y, x + SWATCH // 2, y + SWATCH - 1), fill=_IX[color])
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
        if step in run.agent:
            _marker(draw, lay.cell_box(run.agent[step]), px, "agent")
        seen, hidden = run.seen.get(step), run.truth.get(step)
        if seen is not None:
            _marker(draw, lay.cell_box(seen), px, "target")
        elif lay.truth and hidden is not None:
            _marker(draw, lay.cell_box(hidden), px, "truth")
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


def matplotlib_folder() -> str:
    """The folder the report gives matplotlib for its config and cache.

    matplotlib keeps the list of the machine's fonts there (``~/.cache/matplotlib`` by
    default); the report leaves the user's home alone and uses
    ``$TMPDIR/surveillance-report-matplotlib-UID`` instead, made private (0700), so the
    list is made once, not on every run (half a second on a loaded machine,
    bench/report.md). A folder of that name that is not a private folder of this user
    is not trusted (matplotlib reads a ``matplotlibrc`` from it): then a new temporary
    folder, removed at exit, serves this run.
    """
    folder = Path(tempfile.gettempdir()) / f"surveillance-report-matplotlib-{os.getuid()}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        info = folder.lstat()
        mine = stat.S_ISDIR(info.st_mode) and info.st_uid == os.getuid()
        if mine and info.st_mode & 0o077 == 0:
            return str(folder)
    except OSError:
        pass
    private = tempfile.mkdtemp(prefix="report-matplotlib-")
    atexit.register(shutil.rmtree, private, ignore_errors=True)
    return private


def _matplotlib_config() -> None:
    """Give matplotlib :func:`matplotlib_folder`, unless ``MPLCONFIGDIR`` names one."""
    if "MPLCONFIGDIR" not in os.environ:
        os.environ["MPLCONFIGDIR"] = matplotlib_folder()


def _rgb(color: Color) -> tuple[float, float, float]:
    return color[0] / 255, color[1] / 255, color[2] / 255


def _runs(steps: Sequence[int]) -> list[tuple[int, int]]:
    """Consecutive steps as ``(first, count)`` spans."""
    spans: list[tuple[int, int]] = []
    for k in steps:
        if spans and spans[-1][0] + spans[-1][1] == k:
            spans[-1] = (spans[-1][0], spans[-1][1] + 1)
        else:
            spans.append((k, 1))
    return spans


def render_plot(run: Run, width: int = 720, height: int = 320) -> bytes:
    """Belief sizes over the steps against K, and where each predicate held, as a PNG.

    Drawn with matplotlib's Agg canvas (no pyplot, no global figure): the abstract
    belief's size, the exact belief's and its part out of the agent's sight per step,
    the threshold K of ``G pK`` as a labelled horizontal line, and below them one row per
    predicate of the spec marking the steps where it held; one legend for all of it.
    """
    _matplotlib_config()
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415 (see above)
    from matplotlib.figure import Figure  # noqa: PLC0415

    steps = [k for k in run.steps if k in run.executor]
    keys = dict.fromkeys(key for values in run.executor.values() for key in values)
    atoms = run.atoms()
    buchi = {key.removeprefix("visits:") for key in keys if key.startswith("visits:")}
    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ratios = [4, max(1.0, 0.6 * len(atoms))] if atoms else [1.0]
    axes = fig.subplots(len(ratios), 1, sharex=True, height_ratios=ratios, squeeze=False)[:, 0]
    ax = axes[0]
    series = (
        ("abstract belief", AGENT, "abstract_size", 1.5),
        ("exact belief", EXACT, "exact_size", 2.5),
        ("exact, out of sight", UNKNOWN, "exact_unknown", 1.2),
    )
    for label, color, key, line_width in series:
        values = [int(run.executor[k].get(key) or 0) for k in steps]
        ax.plot(steps, values, color=_rgb(color), linewidth=line_width, label=label)
    k_value = run.threshold()
    if k_value is not None:
        ax.axhline(k_value, color=_rgb(THRESHOLD), linewidth=2, linestyle="--", label="threshold K")
        ax.annotate(
            f"K = {k_value}",
            (1, k_value),
            xycoords=("axes fraction", "data"),
            xytext=(-4, 3),
            textcoords="offset points",
            ha="right",
            color=_rgb(THRESHOLD),
            fontsize=8,
        )
    ax.set_ylabel("cells")
    ax.set_ylim(bottom=0)
    ax.margins(x=0)
    if atoms:
        marks = axes[1]
        names = [f"GF {a}" if a in buchi else f"G {a}" for a in atoms]
        for i, (atom, name) in enumerate(zip(atoms, names, strict=True)):
            held = [k for k in steps if run.executor[k].get(f"holds:{atom}") == "True"]
            spans = [(k - 0.5, n) for k, n in _runs(held)]
            shade = _rgb(label_color(atoms, atom))  # as its cells in the frames
            marks.broken_barh(spans, (i - 0.35, 0.7), color=shade, label=f"{name} held")
        marks.set_yticks(range(len(atoms)), names)
        marks.set_ylim(len(atoms) - 0.4, -0.6)
        marks.tick_params(axis="y", labelsize=7, length=0)
    axes[-1].set_xlabel("step")
    if steps:
        axes[-1].set_xlim(steps[0] - 0.5, max(steps[-1], steps[0] + 1) + 0.5)
    handles = [h for a in axes for h in a.get_legend_handles_labels()[0]]
    ncols = min(len(handles), 6)
    fig.legend(handles=handles, loc="outside upper center", ncols=ncols, fontsize=8, frameon=False)
    out = io.BytesIO()
    fig.savefig(out, format="png", dpi=dpi)
    return out.getvalue()


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote."""

    frames: list[Path]
    gif: Path
    plot: Path
    summary_text: Path
    summary_json: Path
    summary: dict[str, Any]


def report_summary(bag: Bag, run: Run) -> dict[str, Any]:
    """The run's summary with the bag's facts and the synthesis answer if recorded."""
    out: dict[str, Any] = {"bag": str(bag.path), "storage": bag.storage}
    out["messages"] = {t: info.count for t, info in sorted(bag.topics.items())}
    out["recorded_seconds"] = round(bag.duration_ns / 1e9, 3)
    if run.synthesis is not None:
        for key in ("spec", "answer", "partition_size", "strategy_nodes"):
            if key in run.synthesis:
                out[f"synthesis_{key}"] = run.synthesis[key]
    out["threshold"] = run.threshold()
    out.update(summarize(run.sim, run.executor))
    return out


def write_report(
    bag_path: Path | str,
    out: Path | str,
    *,
    cell_px: int = 16,
    every: int = 1,
    delay_cs: int = 10,
    truth: bool = False,
) -> ReportFiles:
    """Read the bag at ``bag_path`` and write its report into the folder ``out``."""
    bag = read_bag(bag_path)
    run = load_run(bag)
    out = Path(out)
    frames_dir = out / "frames"
    frames_dir.mkdir(parents=True, exist_ok=True)
    for old in frames_dir.glob("step_*.png"):
        old.unlink()
    written: list[Path] = []
    gif_frames: list[Image.Image] = []
    painter = FramePainter(run, cell_px, truth=truth)
    for step in run.steps[::every]:
        img = painter.frame(step)
        path = frames_dir / f"step_{step:05d}.png"
        write_atomic(path, png_bytes(img), sync=False)
        written.append(path)
        gif_frames.append(img)
    gif = out / "run.gif"
    write_atomic(gif, gif_bytes(gif_frames, delay_cs))
    plot = out / "belief.png"
    write_atomic(plot, render_plot(run))
    summary = report_summary(bag, run)
    text_path = out / "summary.txt"
    lines = [f"{key}: {value}" for key, value in summary.items() if key != "messages"]
    lines += [f"messages {topic}: {n}" for topic, n in summary["messages"].items()]
    write_atomic(text_path, "\n".join(lines) + "\n")
    json_path = out / "summary.json"
    write_atomic(json_path, json.dumps(summary, indent=2) + "\n")
    return ReportFiles(written, gif, plot, text_path, json_path, summary)


def main(argv: Sequence[str] | None = None) -> int:
    """``report BAG [--out DIR]``: exit 0, or 2 with one line for a bag that is not a run."""
    parser = argparse.ArgumentParser(prog="report", description=__doc__.splitlines()[0])
    parser.add_argument("bag", help="the bag's folder (or its metadata.yaml)")
    parser.add_argument("--out", help="folder for the report (default: BAG-report)")
    parser.add_argument("--cell-px", type=int, default=16, help="pixels per cell (4 to 64)")
    parser.add_argument("--every", type=int, default=1, help="draw every K-th step")
    parser.add_argument("--delay", type=int, default=10, help="GIF frame time, 1/100 s")
    parser.add_argument(
        "--truth", action="store_true", help="outline the target's true cell when unseen"
    )
    args = parser.parse_args(argv)
    if not 4 <= args.cell_px <= 64:
        parser.error("--cell-px: expected 4 to 64")
    if args.every < 1:
        parser.error("--every: expected a positive number")
    most_cs = 2**16 - 1  # a GIF keeps a frame's time in 16 bits of 1/100 s
    if not 1 <= args.delay <= most_cs:
        parser.error(f"--delay: expected 1 to {most_cs} (hundredths of a second)")
    out = Path(args.out) if args.out else Path(str(Path(args.bag)).rstrip("/") + "-report")
    try:
        files = write_report(
            args.bag,
            out,
            cell_px=args.cell_px,
            every=args.every,
            delay_cs=args.delay,
            truth=args.truth,
        )
    except BagError as exc:
        print(f"report: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        where = exc.filename or out
        print(
            f"report: error: {where}: cannot write the report: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    s = files.summary
    print(
        f"report: {len(files.frames)} frames, {files.gif}, {files.plot}, {files.summary_text}: "
        f"{s['steps']} steps, largest exact belief {s['largest_exact']}, "
        f"spec {'held' if s['spec_held'] else 'NOT held'}, {s['faults']} faults"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
