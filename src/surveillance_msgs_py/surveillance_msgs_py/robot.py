"""What a robot speaks: poses, detections and goals in ROS time (the executor's ``clock:=time``).

A drone or a ground robot has none of the simulator's step stamps:

- its pose comes as ``geometry_msgs/PoseStamped`` (MAVROS ``local_position/pose``),
  ``PoseWithCovarianceStamped`` (AMCL) or ``nav_msgs/Odometry``, at tens of Hz, stamped
  with its clock (:data:`POSE_TYPES`);
- a detector publishes ``geometry_msgs/PointStamped`` or ``PoseStamped`` of the target
  when it sees it, at any height, and nothing otherwise, or a ``PoseArray`` each time it
  looks, empty when it sees nothing (:data:`DETECTION_TYPES`; :func:`frame_positions`);
- a flight controller takes ``PoseStamped`` setpoints at an altitude with a heading,
  as a stream (PX4 OFFBOARD leaves the mode below 2 Hz); Nav2 takes one goal each.

Readers return the frame and the plane position (altitude is not the grid's); the
caller checks the frame. :class:`~surveillance_msgs_py.grid.MessageError` names the field.
"""

from __future__ import annotations

import math
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, PoseArray, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry

from surveillance_msgs_py.grid import GridGeometry, MessageError

#: ``pose_type`` parameter values and their messages.
POSE_TYPES: dict[str, type] = {
    "pose": PoseStamped,
    "pose_with_covariance": PoseWithCovarianceStamped,
    "odometry": Odometry,
}

#: ``detection_type`` parameter values and their messages.
DETECTION_TYPES: dict[str, type] = {
    "point": PointStamped,
    "pose": PoseStamped,
    "pose_array": PoseArray,
}
#: Poses of one ``PoseArray`` frame read at most (a frame of more is refused).
MAX_FRAME_POSES = 64


def stamp_seconds(stamp: Time) -> float:
    """A header stamp in seconds."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def seconds_stamp(seconds: float) -> Time:
    """Seconds as a header stamp."""
    sec = math.floor(seconds)
    return Time(sec=int(sec), nanosec=min(round((seconds - sec) * 1e9), 999_999_999))


def plane_position(msg: Any) -> tuple[str, float, float]:
    """``(frame, x, y)`` of any of :data:`POSE_TYPES` or :data:`DETECTION_TYPES`."""
    if isinstance(msg, PointStamped):
        p, field = msg.point, "point"
    elif isinstance(msg, PoseStamped):
        p, field = msg.pose.position, "pose.position"
    elif isinstance(msg, PoseWithCovarianceStamped | Odometry):
        p, field = msg.pose.pose.position, "pose.pose.position"
    else:
        raise MessageError(f"expected a pose or a point, got {type(msg).__name__}")
    if not (math.isfinite(p.x) and math.isfinite(p.y)):
        raise MessageError(f"{field}: expected finite x and y, got ({p.x}, {p.y})")
    return msg.header.frame_id, float(p.x), float(p.y)


def frame_positions(msg: PoseArray) -> tuple[str, list[tuple[float, float]]]:
    """``(frame, [(x, y), ...])`` of a detector's ``PoseArray`` frame (empty: nothing seen)."""
    if len(msg.poses) > MAX_FRAME_POSES:
        raise MessageError(f"poses: {len(msg.poses)} poses, at most {MAX_FRAME_POSES} a frame")
    out = []
    for i, pose in enumerate(msg.poses):
        p = pose.position
        if not (math.isfinite(p.x) and math.isfinite(p.y)):
            raise MessageError(f"poses[{i}].position: expected finite x and y, got ({p.x}, {p.y})")
        out.append((float(p.x), float(p.y)))
    return msg.header.frame_id, out


def goal_msg(
    geometry: GridGeometry, cell: int, stamp: Time, *, altitude: float, yaw: float
) -> PoseStamped:
    """A goal at the centre of ``cell``, ``altitude`` metres up, heading ``yaw`` (rad)."""
    msg = PoseStamped()
    msg.header.frame_id = geometry.frame
    msg.header.stamp = stamp
    msg.pose.position.x, msg.pose.position.y = geometry.centre(cell)
    msg.pose.position.z = float(altitude)
    msg.pose.orientation.z = math.sin(yaw / 2)
    msg.pose.orientation.w = math.cos(yaw / 2)
    return msg


def heading(
    geometry: GridGeometry, start: int, goal: int, fixed: float | None, previous: float = 0.0
) -> float:
    """The yaw of a move from cell ``start`` to ``goal``: along it, or ``fixed`` when given.

    A move that stays keeps the ``previous`` heading.
    """
    if fixed is not None:
        return fixed
    (x0, y0), (x1, y1) = geometry.centre(start), geometry.centre(goal)
    return math.atan2(y1 - y0, x1 - x0) if (x0, y0) != (x1, y1) else previous


def restamp(msg: Any, stamp: Time) -> Any:
    """Stamp a message, or every marker of a ``MarkerArray``, with ``stamp``; the message."""
    for m in getattr(msg, "markers", [msg]):
        m.header.stamp = stamp
    return msg
