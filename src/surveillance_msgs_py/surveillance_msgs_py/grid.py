"""Grid geometry of a surveillance world in the ``map`` frame, and step stamps.

Cells are numbered row-major as in the world file's ASCII map (row 0 is the map's first
line). In the ``map`` frame the grid's lower-left corner is at ``origin`` (``(0, 0)``
unless the world, say one imported from a Nav2 map, gives its own), x to the right and y
up, so a map drawn in a world file looks the same in RViz: cell ``(row, col)`` has its
centre at ``origin + ((col + 0.5) s, (rows - 1 - row + 0.5) s)`` for cell size ``s``.
OccupancyGrid rows follow y, so grid row ``i`` of a message is map line ``rows - 1 - i``,
and ``info.origin`` is ``origin``, as map_server publishes a map.

Steps: a simulated run stamps every message of step ``k`` with ``k`` seconds (header
``stamp.sec = k``, ``nanosec = 0``); that stamp is the step number the nodes pair on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from builtin_interfaces.msg import Time

#: The frame every pose, detection and grid of the suite is expressed in.
FRAME = "map"


class MessageError(ValueError):
    """A message that breaks the suite's conventions; the text names the field."""


@dataclass(frozen=True)
class GridGeometry:
    """``rows`` x ``cols`` cells of ``cell_size`` metres, the lower-left corner at ``origin``.

    ``frame`` is the frame every message of the grid is expressed in (a node's
    ``frame_id`` parameter, :data:`FRAME` by default: several drones in one TF tree each
    have their own).
    """

    rows: int
    cols: int
    cell_size: float = 1.0
    frame: str = FRAME
    origin: tuple[float, float] = (0.0, 0.0)

    def centre(self, cell: int) -> tuple[float, float]:
        """The ``map``-frame centre of ``cell``."""
        row, col = divmod(cell, self.cols)
        return (
            self.origin[0] + (col + 0.5) * self.cell_size,
            self.origin[1] + (self.rows - 1 - row + 0.5) * self.cell_size,
        )

    def cell_at(self, x: float, y: float, field: str = "position") -> int:
        """The cell containing ``(x, y)``; :class:`MessageError` when off the grid or not finite."""
        if not (math.isfinite(x) and math.isfinite(y)):
            raise MessageError(f"{field}: expected finite x and y, got ({x}, {y})")
        col = math.floor((x - self.origin[0]) / self.cell_size)
        up = math.floor((y - self.origin[1]) / self.cell_size)
        if not (0 <= col < self.cols and 0 <= up < self.rows):
            raise MessageError(
                f"{field}: ({x:g}, {y:g}) is off the {self.rows}x{self.cols} grid "
                f"of {self.cell_size:g} m cells"
            )
        return (self.rows - 1 - up) * self.cols + col


def step_stamp(step: int) -> Time:
    """The header stamp of step ``step``."""
    if step < 0:
        raise ValueError("steps are non-negative")
    return Time(sec=step, nanosec=0)


def stamp_step(stamp: Time, field: str = "header.stamp") -> int:
    """The step a header stamp carries; :class:`MessageError` if it is not a step stamp."""
    if stamp.nanosec != 0 or stamp.sec < 0:
        raise MessageError(f"{field}: expected a step stamp (sec = step, nanosec = 0)")
    return int(stamp.sec)
