"""The report's colours and sizes: every colour a frame uses is one of :data:`PALETTE`."""

from __future__ import annotations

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
#: A team's region boundaries.
REGION = (200, 30, 160)
#: The plot's colours for the spec's predicates, in turn.
PREDICATES = (VISIT, (130, 60, 170), (20, 140, 160), (90, 90, 90))

#: The frames' palette (the GIF's): every colour a frame uses, in index order.
PALETTE: tuple[Color, ...] = (
    *(WHITE, GRID, OBSTACLE, ABSTRACT, EXACT, AGENT, TARGET, INK, EDGE, BLOCK),
    *PREDICATES,
    REGION,
)

#: Size in pixels of the frames' text (Pillow's default font), and its line height.
FONT_PX = 11
LINE_PX = 14
#: ``report --cell-px`` by default: cells this many pixels at least, and as many more
#: (up to :data:`MAX_CELL_PX`) as a grid :data:`GRID_PX` wide needs, so the smallest
#: map's frame (the paper's 5x5: 88-pixel cells) is some 600 pixels wide
MIN_CELL_PX, MAX_CELL_PX, GRID_PX = 16, 96, 440
#: Blank border around a frame, and the side of a legend swatch.
MARGIN = 4
SWATCH = 13
#: Pixels between the phrases of a caption line.
WORD_GAP = 12
#: zlib level of the frames' PNG files (1: fastest; the frames are flat colour).
PNG_LEVEL = 1
