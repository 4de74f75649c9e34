"""Every converter round-trips through CDR serialisation, without a running graph."""

from __future__ import annotations

import math
from typing import Any

import pytest
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.serialization import deserialize_message, serialize_message

from surveillance_msgs_py.convert import (
    belief_cells,
    belief_msg,
    detection_cell,
    detection_msg,
    map_from_msg,
    map_msg,
    pose_cell,
    pose_msg,
)
from surveillance_msgs_py.grid import GridGeometry, MessageError

GEOMETRY = GridGeometry(rows=3, cols=4, cell_size=0.5)


def cdr(msg: Any) -> Any:
    return deserialize_message(serialize_message(msg), type(msg))


@pytest.mark.parametrize("cell", range(12))
def test_pose_round_trips(cell: int) -> None:
    msg = cdr(pose_msg(GEOMETRY, cell, 7))
    assert pose_cell(GEOMETRY, msg) == (7, cell)
    assert msg.header.frame_id == "map"


def test_the_map_is_drawn_with_y_up() -> None:
    # cell 0 is the world file's top-left cell: highest y, smallest x
    x, y = GEOMETRY.centre(0)
    assert (x, y) == (0.25, 1.25)
    assert GEOMETRY.centre(11) == (1.75, 0.25)


@pytest.mark.parametrize("cell", [None, 0, 5, 11])
def test_detection_round_trips(cell: int | None) -> None:
    msg = cdr(detection_msg(GEOMETRY, 3, cell))
    assert detection_cell(GEOMETRY, msg) == (3, cell)


def test_map_and_belief_round_trip() -> None:
    obstacles = {1, 6, 7}
    g, obs = map_from_msg(cdr(map_msg(GEOMETRY, obstacles)))
    assert g == GEOMETRY and obs == obstacles
    step, cells = belief_cells(cdr(belief_msg(GEOMETRY, obstacles, {0, 2, 11}, 9)))
    assert (step, cells) == (9, {0, 2, 11})


def bad_pose(**change: Any) -> PoseStamped:
    msg = pose_msg(GEOMETRY, 5, 2)
    for key, value in change.items():
        if key == "frame":
            msg.header.frame_id = value
        elif key == "nanosec":
            msg.header.stamp.nanosec = value
        else:
            setattr(msg.pose.position, key, value)
    return msg


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"x": math.nan}, "pose.position"),
        ({"y": math.inf}, "pose.position"),
        ({"x": -0.1}, "pose.position"),
        ({"y": 1.5}, "pose.position"),
        ({"frame": "odom"}, "header.frame_id"),
        ({"nanosec": 5}, "header.stamp"),
    ],
)
def test_bad_poses_name_the_field(change: dict[str, Any], field: str) -> None:
    with pytest.raises(MessageError, match=field.replace(".", r"\.")):
        pose_cell(GEOMETRY, cdr(bad_pose(**change)))


def test_a_half_nan_or_lifted_detection_is_malformed() -> None:
    msg = PointStamped()
    msg.header.frame_id = "map"
    msg.point.x = math.nan
    with pytest.raises(MessageError, match="point"):
        detection_cell(GEOMETRY, cdr(msg))
    lifted = detection_msg(GEOMETRY, 1, 4)
    lifted.point.z = 1.0
    with pytest.raises(MessageError, match=r"point\.z"):
        detection_cell(GEOMETRY, cdr(lifted))


def test_a_grid_of_the_wrong_size_is_malformed() -> None:
    msg = map_msg(GEOMETRY, {1})
    msg.info.width = 5
    with pytest.raises(MessageError, match="data"):
        map_from_msg(cdr(msg))
    empty = OccupancyGrid()
    empty.header.frame_id = "map"
    with pytest.raises(MessageError, match="info"):
        map_from_msg(empty)


def test_a_grid_placed_off_the_frame_origin_carries_it_into_every_message() -> None:
    """A world imported from a Nav2 map keeps the map's origin (issue 13)."""
    placed = GridGeometry(rows=3, cols=4, cell_size=0.5, origin=(-10.25, 3.5))
    msg = map_msg(placed, {5})
    assert (msg.info.origin.position.x, msg.info.origin.position.y) == (-10.25, 3.5)
    geometry, obstacles = map_from_msg(msg)
    assert geometry == placed and obstacles == {5}
    # cell 0 is the top-left cell: its centre is a quarter metre in from the top-left corner
    assert placed.centre(0) == (-10.0, 3.5 + 2.5 * 0.5)
    for cell in range(12):
        step, back = pose_cell(placed, pose_msg(placed, cell, 7))
        assert (step, back) == (7, cell)
    with pytest.raises(MessageError, match="off the 3x4 grid"):
        placed.cell_at(0.1, 0.1)  # inside the frame's first quadrant, outside this grid


def test_a_rotated_or_lifted_grid_is_malformed() -> None:
    for change in ("orientation", "z", "nan"):
        msg = map_msg(GEOMETRY, set())
        if change == "orientation":
            msg.info.origin.orientation.z = 0.7071
            msg.info.origin.orientation.w = 0.7071
        elif change == "z":
            msg.info.origin.position.z = 1.0
        else:
            msg.info.origin.position.x = math.nan
        with pytest.raises(MessageError, match=r"info\.origin"):
            map_from_msg(msg)
