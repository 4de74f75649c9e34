"""RViz markers of a run: ``visualization_msgs/MarkerArray`` on ``surveillance/markers``.

One array a step (sent at a display's pace: :class:`MarkerStream`), in the grid's frame
and stamped with the step (see :mod:`.grid`). Each kind of marker has its own
namespace, so a display can show or hide it:

- ``agent``: a blue sphere at the agent's cell;
- ``seen``: a red sphere where the target was seen this step (deleted when not seen);
- ``waypoint``: an arrow from the agent to its next cell;
- ``belief``: orange cubes, the exact belief (the target's possible cells);
- ``partition``: flat tiles under the map, one colour per abstraction block;
- ``label:<name>``: green tiles of the cells of a label (``goal``, ...), with its name
  (these two do not change in a run: :func:`layout_markers` builds them alone);
- ``target_truth``: a grey sphere, the target's true cell (the simulator's, optional).

Building them is plain Python over message types; the nodes only publish.
"""

from __future__ import annotations

import colorsys
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from surveillance_msgs_py.grid import GridGeometry, step_stamp
from surveillance_msgs_py.param_table import Param

AGENT = ColorRGBA(r=0.1, g=0.3, b=0.9, a=1.0)
SEEN = ColorRGBA(r=0.9, g=0.1, b=0.1, a=1.0)
TRUTH = ColorRGBA(r=0.4, g=0.4, b=0.4, a=0.8)
WAYPOINT = ColorRGBA(r=0.1, g=0.3, b=0.9, a=0.9)
BELIEF = ColorRGBA(r=1.0, g=0.55, b=0.0, a=0.6)
LABEL = ColorRGBA(r=0.1, g=0.7, b=0.2, a=0.5)
INK = ColorRGBA(r=0.0, g=0.0, b=0.0, a=1.0)

#: The parameter of every node that publishes markers (:class:`MarkerStream`).
MARKERS_RATE = Param(
    "markers_rate_hz",
    10.0,
    "Marker arrays a second on surveillance/markers (the latest step's); 0: every step.",
    0.0,
    1000.0,
)


def _marker(geometry: GridGeometry, step: int, ns: str, kind: int, scale: float) -> Marker:
    m = Marker()
    m.header.frame_id = geometry.frame
    m.header.stamp = step_stamp(step)
    m.ns = ns
    m.id = 0
    m.type = kind
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = scale
    m.lifetime = Duration()
    return m


def _point(geometry: GridGeometry, cell: int, z: float = 0.0) -> Point:
    x, y = geometry.centre(cell)
    return Point(x=x, y=y, z=z)


def block_colour(index: int, alpha: float = 0.35) -> ColorRGBA:
    """A distinct colour for abstraction block ``index`` (golden-ratio hues)."""
    r, g, b = colorsys.hsv_to_rgb((index * 0.618033988749895) % 1.0, 0.55, 0.95)
    return ColorRGBA(r=r, g=g, b=b, a=alpha)


def sphere(
    geometry: GridGeometry, step: int, ns: str, cell: int | None, colour: ColorRGBA
) -> Marker:
    """A sphere at ``cell``, or the deletion of namespace ``ns``'s sphere when None."""
    m = _marker(geometry, step, ns, Marker.SPHERE, 0.6 * geometry.cell_size)
    if cell is None:
        m.action = Marker.DELETE
        return m
    m.pose.position = _point(geometry, cell, 0.3 * geometry.cell_size)
    m.color = colour
    return m


def step_markers(
    geometry: GridGeometry,
    step: int,
    *,
    agent: int,
    waypoint: int,
    seen: int | None,
    belief: Iterable[int],
    blocks: Sequence[Iterable[int]] = (),
    labels: Mapping[str, Iterable[int]] | None = None,
    text: str = "",
) -> MarkerArray:
    """The executor's markers of one step (cells are grid cells, see :mod:`.grid`).

    ``text`` is written above the agent (on time: the belief sizes the game assumes and
    time allows).
    """
    s = geometry.cell_size
    out = MarkerArray()
    out.markers.append(sphere(geometry, step, "agent", agent, AGENT))
    out.markers.append(sphere(geometry, step, "seen", seen, SEEN))
    arrow = _marker(geometry, step, "waypoint", Marker.ARROW, s)
    arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.12 * s, 0.3 * s, 0.3 * s
    arrow.points = [_point(geometry, agent, 0.3 * s), _point(geometry, waypoint, 0.3 * s)]
    arrow.color = WAYPOINT
    out.markers.append(arrow)
    cubes = _marker(geometry, step, "belief", Marker.CUBE_LIST, 0.5 * s)
    cubes.points = [_point(geometry, c, 0.25 * s) for c in sorted(belief)]
    cubes.color = BELIEF
    out.markers.append(cubes)
    if text:
        note = _marker(geometry, step, "note", Marker.TEXT_VIEW_FACING, 0.4 * s)
        note.pose.position = _point(geometry, agent, 1.2 * s)
        note.text = text
        note.color = INK
        out.markers.append(note)
    out.markers += layout_markers(geometry, step, blocks=blocks, labels=labels).markers
    return out


def layout_markers(
    geometry: GridGeometry,
    step: int,
    *,
    blocks: Sequence[Iterable[int]] = (),
    labels: Mapping[str, Iterable[int]] | None = None,
) -> MarkerArray:
    """The markers that do not change in a run: partition blocks and labelled cells.

    A node publishes them once in a while, not every step: on a 100x100 grid they cost
    about 40 ms a step to build and serialize, and RViz keeps a marker until replaced.
    """
    s = geometry.cell_size
    out = MarkerArray()
    if blocks:
        tiles = _marker(geometry, step, "partition", Marker.CUBE_LIST, s)
        tiles.scale.z = 0.02 * s
        for q, block in enumerate(blocks):
            colour = block_colour(q)
            for c in sorted(block):
                tiles.points.append(_point(geometry, c, -0.02 * s))
                tiles.colors.append(colour)
        out.markers.append(tiles)
    for name, cells in sorted((labels or {}).items()):
        ordered = sorted(cells)
        tiles = _marker(geometry, step, f"label:{name}", Marker.CUBE_LIST, 0.9 * s)
        tiles.scale.z = 0.04 * s
        tiles.points = [_point(geometry, c, 0.0) for c in ordered]
        tiles.color = LABEL
        out.markers.append(tiles)
        if ordered:
            text = _marker(geometry, step, f"label:{name}", Marker.TEXT_VIEW_FACING, 0.5 * s)
            text.id = 1
            text.text = name
            text.pose.position = _point(geometry, ordered[0], 0.8 * s)
            text.color = INK
            out.markers.append(text)
    return out


def truth_markers(geometry: GridGeometry, step: int, target: int) -> MarkerArray:
    """The simulator's marker of one step: the target's true cell."""
    out = MarkerArray()
    out.markers.append(sphere(geometry, step, "target_truth", target, TRUTH))
    return out


class MarkerStream:
    """Markers at a display's pace: the latest, built and published ``rate_hz`` times a second.

    A run in lockstep decides hundreds of steps a second; RViz draws tens of frames. The
    node offers each step's markers as a builder and the stream's timer builds and
    publishes only the latest one, so a skipped step costs nothing and the last step is
    always drawn (at most one period late). ``rate_hz`` 0 publishes every offer at once.
    """

    def __init__(self, node: Any, publisher: Any, rate_hz: float) -> None:
        self.publisher = publisher
        self._pending: Callable[[], Iterable[MarkerArray]] | None = None
        self.timer = node.create_timer(1.0 / rate_hz, self.flush) if rate_hz > 0 else None
        #: arrays published so far (a builder may publish several at once)
        self.published = 0

    def offer(self, build: Callable[[], Iterable[MarkerArray]]) -> None:
        """The markers of the latest step, as a builder called when they go out."""
        self._pending = build
        if self.timer is None:
            self.flush()

    def flush(self) -> None:
        """Build and publish the pending markers, if any."""
        build, self._pending = self._pending, None
        if build is not None:
            for array in build():
                self.publisher.publish(array)
                self.published += 1
