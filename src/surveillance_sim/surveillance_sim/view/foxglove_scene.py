"""A run's messages as Foxglove's well-known schemas (ROS-free).

The live view (``foxglove_view``) and its recording show a run with the schemas every
Foxglove panel knows: ``foxglove.Grid`` for the map and the beliefs (RGBA cells, so the
3D panel draws them in their colours with ``rgba-fields``), ``foxglove.SceneUpdate`` for
the drones (a named cube each), the target's truth and the regions' outlines (line
lists along the cells' edges), and JSON for each drone's status.

Messages are read by their ROS field names only (``info.width``, ``data``,
``pose.position``, ``values``), so a ``nav_msgs/OccupancyGrid`` from rclpy and the same
message decoded by ``rosbags`` give the same scene. Grids follow the suite's convention
(:mod:`surveillance_msgs_py.grid`): row ``i`` of a grid's data is at ``y = origin.y + i
* resolution``, which is what ``foxglove.Grid`` expects too (rows along +y).
"""

from __future__ import annotations

from collections.abc import Mapping, Set
from dataclasses import dataclass
from typing import Any

import numpy as np
from foxglove.messages import (
    Color,
    CubePrimitive,
    Grid,
    LinePrimitive,
    LinePrimitiveLineType,
    PackedElementField,
    PackedElementFieldNumericType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector2,
    Vector3,
)

#: Largest grid drawn (cells); a bigger one is refused (a 4000x4000 Nav2 map is 16 M).
MAX_CELLS = 16_000_000

#: RGBA of a grid's cells: obstacles, free cells (the map); a drone's exact belief, the rest
#: of its abstract belief's γ (the beliefs; cells outside them are transparent).
OBSTACLE = (64, 64, 64, 255)
FREE = (245, 245, 245, 255)
EXACT = (255, 140, 0, 200)
ABSTRACT = (140, 190, 230, 150)
#: Height of a belief's grid above the map (m), by its colour: the exact belief on top.
BELIEF_Z = {EXACT: 0.02, ABSTRACT: 0.01}
#: The drones' cubes, in turn, and the target's truth.
DRONE_COLOURS = ((31, 119, 180), (44, 160, 44), (148, 103, 189), (23, 190, 207), (188, 189, 34))
TARGET = (214, 39, 40)
#: A region's outline: line width (m) and height above the grid (m).
OUTLINE_WIDTH = 0.06
OUTLINE_Z = 0.02


class SceneError(ValueError):
    """A message that cannot be drawn; the text names the field."""


@dataclass(frozen=True)
class GridFrame:
    """Where a grid lies: ``rows`` x ``cols`` cells of ``resolution`` m, corner at ``origin``."""

    frame: str
    rows: int
    cols: int
    resolution: float
    origin: tuple[float, float]

    def corner(self, row: int, col: int) -> tuple[float, float]:
        """The lower-left corner of world cell ``(row, col)`` (row 0 is the map's top line)."""
        return (
            self.origin[0] + col * self.resolution,
            self.origin[1] + (self.rows - 1 - row) * self.resolution,
        )


def stamp(header: Any) -> Timestamp:
    """A ROS header's stamp as a Foxglove timestamp."""
    return Timestamp(sec=int(header.stamp.sec), nsec=int(header.stamp.nanosec))


def grid_values(msg: Any) -> tuple[GridFrame, np.ndarray]:
    """An OccupancyGrid's frame and its values as a ``rows x cols`` int8 array (row 0 at y0)."""
    info = msg.info
    rows, cols = int(info.height), int(info.width)
    if rows <= 0 or cols <= 0 or rows * cols > MAX_CELLS:
        raise SceneError(f"info: expected 1 to {MAX_CELLS} cells, got {rows}x{cols}")
    values = np.asarray(msg.data, dtype=np.int8)
    if values.size != rows * cols:
        raise SceneError(f"data: expected {rows * cols} values, got {values.size}")
    resolution = float(info.resolution)
    if not np.isfinite(resolution) or resolution <= 0:
        raise SceneError(f"info.resolution: expected a positive number, got {resolution}")
    p = info.origin.position
    where = GridFrame(str(msg.header.frame_id), rows, cols, resolution, (float(p.x), float(p.y)))
    return where, values.reshape(rows, cols)


def _rgba_grid(msg: Any, where: GridFrame, rgba: np.ndarray, z: float = 0.0) -> Grid:
    """A ``foxglove.Grid`` of ``rows x cols x 4`` uint8 colours, placed as ``msg``'s grid.

    ``z`` lifts it above the map (the beliefs are drawn over it, the exact one on top).
    """
    fields = [
        PackedElementField(name=name, offset=k, type=PackedElementFieldNumericType.Uint8)
        for k, name in enumerate(("red", "green", "blue", "alpha"))
    ]
    return Grid(
        timestamp=stamp(msg.header),
        frame_id=where.frame,
        pose=Pose(
            position=Vector3(x=where.origin[0], y=where.origin[1], z=z),
            orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
        ),
        column_count=where.cols,
        cell_size=Vector2(x=where.resolution, y=where.resolution),
        row_stride=where.cols * 4,
        cell_stride=4,
        fields=fields,
        data=np.ascontiguousarray(rgba, dtype=np.uint8).tobytes(),
    )


def map_grid(msg: Any) -> Grid:
    """The world's map (100 obstacle, 0 free, -1 unknown) as a grey grid: obstacles dark."""
    where, values = grid_values(msg)
    rgba = np.zeros((*values.shape, 4), dtype=np.uint8)
    rgba[values == 0] = FREE
    rgba[values > 0] = OBSTACLE
    return _rgba_grid(msg, where, rgba)


def belief_grid(msg: Any, colour: tuple[int, int, int, int]) -> Grid:
    """A belief (100 in it, 0 free, -1 obstacle) as a grid: its cells ``colour``, the rest clear."""
    where, values = grid_values(msg)
    rgba = np.zeros((*values.shape, 4), dtype=np.uint8)
    rgba[values == 100] = colour
    return _rgba_grid(msg, where, rgba, BELIEF_Z.get(colour, 0.01))


def _rgba(rgb: tuple[int, int, int], alpha: float = 1.0) -> Color:
    return Color(r=rgb[0] / 255, g=rgb[1] / 255, b=rgb[2] / 255, a=alpha)


def _position(pose_msg: Any) -> tuple[float, float, float] | None:
    """A PoseStamped's position, or None when it is not finite (the target unseen)."""
    p = pose_msg.pose.position
    xyz = (float(p.x), float(p.y), float(p.z))
    return xyz if all(np.isfinite(xyz)) else None


def _pose_at(x: float, y: float, z: float) -> Pose:
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=0, y=0, z=0, w=1))


def drone_colour(index: int) -> tuple[int, int, int]:
    """The colour of the ``index``-th drone (the list wraps round)."""
    return DRONE_COLOURS[index % len(DRONE_COLOURS)]


def drones_scene(
    poses: Mapping[str, Any], target: Any | None, cell_size: float, order: list[str]
) -> SceneUpdate:
    """The drones (a cube and its name each) and the target's truth, as one scene update.

    ``poses`` maps a drone's name to its latest ``PoseStamped``; ``order`` gives each its
    colour; ``target`` is the latest truth (or None). Entities keep their ids from update to
    update (``drone:<name>``, ``target``), so each replaces the last.
    """
    entities = []
    for name, msg in poses.items():
        xyz = _position(msg)
        if xyz is None:
            continue
        colour = _rgba(drone_colour(order.index(name) if name in order else 0))
        size = 0.7 * cell_size
        entities.append(
            SceneEntity(
                timestamp=stamp(msg.header),
                frame_id=str(msg.header.frame_id),
                id=f"drone:{name}",
                cubes=[
                    CubePrimitive(
                        pose=_pose_at(xyz[0], xyz[1], size / 2),
                        size=Vector3(x=size, y=size, z=size),
                        color=colour,
                    )
                ],
                texts=[
                    TextPrimitive(
                        pose=_pose_at(xyz[0], xyz[1], size * 1.4),
                        billboard=True,
                        font_size=14.0,
                        scale_invariant=True,
                        color=colour,
                        text=name,
                    )
                ],
            )
        )
    if target is not None and (xyz := _position(target)) is not None:
        size = 0.5 * cell_size
        entities.append(
            SceneEntity(
                timestamp=stamp(target.header),
                frame_id=str(target.header.frame_id),
                id="target",
                spheres=[
                    SpherePrimitive(
                        pose=_pose_at(xyz[0], xyz[1], size / 2),
                        size=Vector3(x=size, y=size, z=size),
                        color=_rgba(TARGET, 0.9),
                    )
                ],
            )
        )
    return SceneUpdate(entities=entities)


def outline_segments(where: GridFrame, cells: Set[int]) -> list[tuple[float, float]]:
    """The edges between ``cells`` and the cells outside them, as pairs of end points.

    Cells are numbered row-major as in the world file (row 0 the map's top line); an edge
    on the map's border counts as outside.
    """
    points: list[tuple[float, float]] = []
    s = where.resolution
    for cell in sorted(cells):
        row, col = divmod(cell, where.cols)
        x, y = where.corner(row, col)
        sides = (
            (row - 1, col, (x, y + s), (x + s, y + s)),  # above
            (row + 1, col, (x, y), (x + s, y)),  # below
            (row, col - 1, (x, y), (x, y + s)),  # left
            (row, col + 1, (x + s, y), (x + s, y + s)),  # right
        )
        for r, c, a, b in sides:
            inside = 0 <= r < where.rows and 0 <= c < where.cols and r * where.cols + c in cells
            if not inside:
                points += [a, b]
    return points


def regions_scene(
    where: GridFrame, regions: Mapping[str, Set[int]], order: list[str], timestamp: Timestamp
) -> SceneUpdate:
    """Each region's outline (a line list, its drone's colour) and its name at its centre.

    ``order`` lists the regions in the drones' order, so a region's outline has the colour
    of its drone's cube.
    """
    entities = []
    for name, cells in regions.items():
        if not cells:
            continue
        colour = _rgba(drone_colour(order.index(name) if name in order else 0))
        segments = outline_segments(where, cells)
        centre = np.mean([where.corner(*divmod(c, where.cols)) for c in cells], axis=0)
        half = where.resolution / 2
        entities.append(
            SceneEntity(
                timestamp=timestamp,
                frame_id=where.frame,
                id=f"region:{name}",
                lines=[
                    LinePrimitive(
                        type=LinePrimitiveLineType.LineList,
                        pose=_pose_at(0.0, 0.0, OUTLINE_Z),
                        thickness=OUTLINE_WIDTH,
                        color=colour,
                        points=[Point3(x=x, y=y, z=0.0) for x, y in segments],
                    )
                ],
                texts=[
                    TextPrimitive(
                        pose=_pose_at(float(centre[0]) + half, float(centre[1]) + half, 0.1),
                        billboard=True,
                        font_size=12.0,
                        scale_invariant=True,
                        color=colour,
                        text=f"region {name}",
                    )
                ],
            )
        )
    return SceneUpdate(entities=entities)


def status_record(drone: str, source: str, msg: Any) -> dict[str, Any]:
    """A ``diagnostic_msgs/DiagnosticStatus`` as the JSON the status channel carries.

    ``{"drone", "source", "name", "level", "message", "values": {key: value}}``; the
    values stay the strings the status holds (:mod:`surveillance_msgs_py.status`).
    """
    level = msg.level
    level = int.from_bytes(level, "little") if isinstance(level, bytes) else int(level)
    return {
        "drone": drone,
        "source": source,
        "name": str(msg.name),
        "level": level,
        "message": str(msg.message),
        "values": {str(kv.key): str(kv.value) for kv in msg.values},
    }


__all__ = [
    "ABSTRACT",
    "EXACT",
    "GridFrame",
    "SceneError",
    "belief_grid",
    "drones_scene",
    "grid_values",
    "map_grid",
    "outline_segments",
    "regions_scene",
    "status_record",
]
