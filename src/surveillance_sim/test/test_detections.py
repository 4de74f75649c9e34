"""The time modes' detector messages in process: point, pose and pose_array frames."""

from __future__ import annotations

from typing import Any

import pytest
from geometry_msgs.msg import PointStamped, PoseArray, PoseStamped

from surveillance_msgs_py.robot import seconds_stamp, stamp_seconds
from surveillance_sim.nodes.continuous_mode import Outlets
from surveillance_sim.nodes.detector import DETECTION_TYPES, detection, pose_array
from surveillance_sim.simulator.continuous_mode import Frame, Tick, Truth


class Sink:
    """A publisher that keeps what it is given."""

    def __init__(self) -> None:
        self.messages: list[Any] = []

    def publish(self, msg: Any) -> None:
        self.messages.append(msg)


def test_a_pose_array_frame_is_empty_when_nothing_is_seen_and_one_pose_when_seen() -> None:
    empty = pose_array("map", seconds_stamp(1.25), None)
    assert isinstance(empty, PoseArray) and empty.poses == []
    assert empty.header.frame_id == "map" and stamp_seconds(empty.header.stamp) == 1.25
    one = pose_array("map", seconds_stamp(2.0), (1.5, 2.5, 1.0))
    assert len(one.poses) == 1
    p = one.poses[0]
    assert (p.position.x, p.position.y, p.position.z, p.orientation.w) == (1.5, 2.5, 1.0, 1.0)


@pytest.mark.parametrize("kind", ["point", "pose"])
def test_point_and_pose_frames_say_nothing_when_nothing_is_seen(kind: str) -> None:
    assert detection(kind, "map", seconds_stamp(1.0), None) is None
    msg = detection(kind, "map", seconds_stamp(1.0), (1.0, 2.0, 1.0))
    assert isinstance(msg, DETECTION_TYPES[kind])
    where = msg.point if kind == "point" else msg.pose.position
    assert (where.x, where.y, where.z) == (1.0, 2.0, 1.0)
    assert msg.header.frame_id == "map" and stamp_seconds(msg.header.stamp) == 1.0


@pytest.mark.parametrize(
    ("kind", "sent"), [("point", PointStamped), ("pose", PoseStamped), ("pose_array", PoseArray)]
)
def test_the_outlets_publish_one_pose_array_a_frame_and_points_only_when_seen(
    kind: str, sent: type
) -> None:
    clock, truth, pose, det = Sink(), Sink(), Sink(), Sink()
    out = Outlets("map", clock, truth, [pose], [det], kind)  # type: ignore[arg-type]
    frames = (Frame(0, 0.9, None), Frame(0, 1.0, (3.0, 4.0)))
    out.publish(Tick(1.05, (), (), Truth(1.05, 0, 0.5, 0.5), frames=frames))
    assert all(isinstance(m, sent) for m in det.messages)
    stamps = [stamp_seconds(m.header.stamp) for m in det.messages]
    assert stamps == ([0.9, 1.0] if kind == "pose_array" else [1.0])
    if kind == "pose_array":
        assert [len(m.poses) for m in det.messages] == [0, 1]
