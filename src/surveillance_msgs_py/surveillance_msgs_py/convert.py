"""Converters between the suite's messages and cells (see :mod:`surveillance_msgs_py.grid`).

- Agent pose, target ground truth and waypoints: ``geometry_msgs/PoseStamped`` at a cell
  centre, frame ``map``, stamped with the step.
- Detections: ``geometry_msgs/PointStamped``, exactly one per step. "Target seen" is the
  centre of the cell it was seen in with ``z = 0``; "target not seen" is the point with
  x, y and z all NaN. Anything else is malformed.
- The map and beliefs: ``nav_msgs/OccupancyGrid`` with ``resolution`` the cell size and
  ``info.origin`` the grid's lower-left corner (not rotated).
  In the map 100 is an obstacle and 0 free; in a belief 100 is a cell of the belief, 0
  a free cell outside it and -1 an obstacle.

Readers raise :class:`~surveillance_msgs_py.grid.MessageError` naming the field.
"""

from __future__ import annotations

import array
import math
from collections.abc import Iterable, Sequence

import numpy as np
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import OccupancyGrid

from surveillance_msgs_py.grid import FRAME, GridGeometry, MessageError, stamp_step, step_stamp

OBSTACLE = 100
FREE = 0
IN_BELIEF = 100
UNKNOWN = -1


def check_frame(frame_id: str, frame: str = FRAME) -> None:
    """:class:`MessageError` unless a message's ``frame_id`` is ``frame``."""
    if frame_id != frame:
        raise MessageError(f"header.frame_id: expected '{frame}', got '{frame_id}'")


def pose_msg(geometry: GridGeometry, cell: int, step: int) -> PoseStamped:
    """A pose at the centre of ``cell`` for step ``step``."""
    msg = PoseStamped()
    msg.header.frame_id = geometry.frame
    msg.header.stamp = step_stamp(step)
    msg.pose.position.x, msg.pose.position.y = geometry.centre(cell)
    msg.pose.orientation.w = 1.0
    return msg


def pose_cell(geometry: GridGeometry, msg: PoseStamped) -> tuple[int, int]:
    """``(step, cell)`` of a pose message."""
    check_frame(msg.header.frame_id, geometry.frame)
    step = stamp_step(msg.header.stamp)
    p = msg.pose.position
    return step, geometry.cell_at(p.x, p.y, "pose.position")


def detection_msg(geometry: GridGeometry, step: int, cell: int | None) -> PointStamped:
    """Step ``step``'s detection: the target seen in ``cell``, or not seen (``None``)."""
    msg = PointStamped()
    msg.header.frame_id = geometry.frame
    msg.header.stamp = step_stamp(step)
    if cell is None:
        msg.point.x = msg.point.y = msg.point.z = math.nan
    else:
        msg.point.x, msg.point.y = geometry.centre(cell)
        msg.point.z = 0.0
    return msg


def detection_cell(geometry: GridGeometry, msg: PointStamped) -> tuple[int, int | None]:
    """``(step, cell)`` of a detection; the cell is ``None`` for "target not seen"."""
    check_frame(msg.header.frame_id, geometry.frame)
    step = stamp_step(msg.header.stamp)
    p = msg.point
    if math.isnan(p.x) and math.isnan(p.y) and math.isnan(p.z):
        return step, None
    if p.z != 0.0:
        raise MessageError("point.z: expected 0 (seen) or x, y, z all NaN (not seen)")
    return step, geometry.cell_at(p.x, p.y, "point")


def _grid(geometry: GridGeometry, values: np.ndarray, step: int) -> OccupancyGrid:
    msg = OccupancyGrid()
    msg.header.frame_id = geometry.frame
    msg.header.stamp = step_stamp(step)
    # the step again, where a restamp (on time: the node's clock) leaves it
    msg.info.map_load_time = step_stamp(step)
    msg.info.resolution = float(geometry.cell_size)
    msg.info.width = geometry.cols
    msg.info.height = geometry.rows
    msg.info.origin.position.x, msg.info.origin.position.y = geometry.origin
    msg.info.origin.orientation.w = 1.0
    flipped = values.reshape(geometry.rows, geometry.cols)[::-1]
    msg.data = array.array("b", flipped.astype(np.int8).tobytes())
    return msg


def _cells_of(msg: OccupancyGrid, frame: str = FRAME) -> tuple[GridGeometry, np.ndarray]:
    check_frame(msg.header.frame_id, frame)
    rows, cols = int(msg.info.height), int(msg.info.width)
    if rows < 1 or cols < 1:
        raise MessageError("info: expected a non-empty grid")
    if not (math.isfinite(msg.info.resolution) and msg.info.resolution > 0):
        raise MessageError("info.resolution: expected a positive cell size")
    data = np.frombuffer(bytes(memoryview(msg.data).cast("B")), dtype=np.int8)
    if data.size != rows * cols:
        raise MessageError(f"data: expected {rows * cols} cells, got {data.size}")
    origin = msg.info.origin
    corner = (origin.position.x, origin.position.y)
    turned = (origin.orientation.x, origin.orientation.y, origin.orientation.z)
    if not all(math.isfinite(v) for v in corner):
        raise MessageError(f"info.origin.position: expected finite x and y, got {corner}")
    if origin.position.z != 0.0 or any(v != 0.0 for v in turned) or origin.orientation.w != 1.0:
        raise MessageError("info.origin: expected a grid in the frame's plane, not rotated")
    geometry = GridGeometry(rows, cols, float(msg.info.resolution), frame, corner)
    return geometry, data.reshape(rows, cols)[::-1].reshape(-1)


def map_msg(geometry: GridGeometry, obstacles: Iterable[int]) -> OccupancyGrid:
    """The world's map: obstacles 100, free cells 0 (stamped step 0)."""
    values = np.full(geometry.rows * geometry.cols, FREE, dtype=np.int8)
    values[list(obstacles)] = OBSTACLE
    return _grid(geometry, values, 0)


def map_from_msg(
    msg: OccupancyGrid, frame: str | None = FRAME
) -> tuple[GridGeometry, frozenset[int]]:
    """The geometry and the obstacle cells of a map message in ``frame``.

    ``frame`` None takes the map's own frame (a bag read afterwards: its frame is the run's).
    """
    geometry, values = _cells_of(msg, msg.header.frame_id if frame is None else frame)
    if not np.isin(values, (FREE, OBSTACLE)).all():
        raise MessageError("data: a map holds only 0 (free) and 100 (obstacle)")
    return geometry, frozenset(int(c) for c in np.flatnonzero(values == OBSTACLE))


def belief_msg(
    geometry: GridGeometry, obstacles: Iterable[int], cells: Iterable[int], step: int
) -> OccupancyGrid:
    """A belief over cells at step ``step``: 100 in it, 0 free, -1 obstacle."""
    values = np.full(geometry.rows * geometry.cols, FREE, dtype=np.int8)
    values[list(obstacles)] = UNKNOWN
    values[list(cells)] = IN_BELIEF
    return _grid(geometry, values, step)


def belief_cells(msg: OccupancyGrid, frame: str = FRAME) -> tuple[int, frozenset[int]]:
    """``(step, cells)`` of a belief message in ``frame`` (stamped with its step)."""
    cells = belief_grid_cells(msg, frame)
    return stamp_step(msg.header.stamp), cells


def belief_grid_cells(msg: OccupancyGrid, frame: str = FRAME) -> frozenset[int]:
    """The cells of a belief message in ``frame``, whatever its stamp (``clock:=time``)."""
    _, values = _cells_of(msg, frame)
    if not np.isin(values, (FREE, IN_BELIEF, UNKNOWN)).all():
        raise MessageError("data: a belief holds only 100, 0 and -1")
    return frozenset(int(c) for c in np.flatnonzero(values == IN_BELIEF))


#: The most regions a regions grid names (a cell holds its region's index, 0 to 99).
MAX_REGIONS = 100


def regions_msg(
    geometry: GridGeometry, obstacles: Iterable[int], regions: Sequence[Iterable[int]]
) -> OccupancyGrid:
    """A team's regions, stamped step 0: each region cell holds its region's index.

    The index is the region's place in ``regions`` (the drones' order); obstacles and
    cells of no region are -1.
    """
    if len(regions) > MAX_REGIONS:
        raise MessageError(f"regions: at most {MAX_REGIONS}, got {len(regions)}")
    values = np.full(geometry.rows * geometry.cols, UNKNOWN, dtype=np.int8)
    for i, cells in enumerate(regions):
        values[list(cells)] = i
    values[list(obstacles)] = UNKNOWN
    return _grid(geometry, values, 0)


def regions_from_msg(msg: OccupancyGrid, frame: str = FRAME) -> list[int]:
    """Per cell, the index of its region in a :func:`regions_msg` grid (-1: none)."""
    _, values = _cells_of(msg, frame)
    if not ((values >= UNKNOWN) & (values < MAX_REGIONS)).all():
        raise MessageError(f"data: a regions grid holds only -1 and 0 to {MAX_REGIONS - 1}")
    return [int(v) for v in values]


__all__ = [
    "MessageError",
    "belief_cells",
    "belief_grid_cells",
    "belief_msg",
    "check_frame",
    "detection_cell",
    "detection_msg",
    "map_from_msg",
    "map_msg",
    "pose_cell",
    "pose_msg",
    "regions_from_msg",
    "regions_msg",
]
