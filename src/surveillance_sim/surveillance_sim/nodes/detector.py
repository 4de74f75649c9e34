"""The simulators' detector in parameters and messages: how it misses, what it publishes.

The misses themselves are :class:`~surveillance_sim.simulator.detector.MissingDetector`'s
(ROS-free). A detector frame's message (``detection_type``, time modes: continuous and
the harness drone):

- ``point``: a ``geometry_msgs/PointStamped`` when the target is seen, nothing otherwise;
- ``pose``: the same as a ``geometry_msgs/PoseStamped`` (orientation: identity);
- ``pose_array``: one ``geometry_msgs/PoseArray`` every frame, seen or not: ``poses``
  empty when nothing is seen, one pose (the target's position) when it is. A silence is
  said, so a reader can tell "looked and saw nothing" from "heard nothing".

The header is the frame's: stamped with the instant the frame was taken (the message
goes out ``latency`` later) and the map frame. Lockstep and rate mode publish their
``PointStamped`` per step as always (the step stamp is the pairing key).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, Pose, PoseArray, PoseStamped

from surveillance_msgs_py.param_table import Param
from surveillance_sim.simulator.detector import MissModel, episode_frames

#: What a detector frame publishes, by ``detection_type``.
DETECTION_TYPES: dict[str, type] = {
    "point": PointStamped,
    "pose": PoseStamped,
    "pose_array": PoseArray,
}

#: The detector's misses (every mode of both simulators).
PARAMS = (
    Param(
        "miss_probability",
        0.0,
        "Probability that the detector misses a target in sight, each detector frame "
        "(a step in lockstep and rate mode).",
        0.0,
        1.0,
    ),
    Param(
        "miss_episode_probability",
        0.0,
        "Each time the target changes cell, the probability that the detector goes "
        "blind for miss_episode_seconds.",
        0.0,
        1.0,
    ),
    Param(
        "miss_episode_seconds",
        0.0,
        "How long a blind episode lasts, simulated seconds (lockstep: ceil(seconds) "
        "steps; rate mode: ceil(seconds * rate_hz) steps).",
        0.0,
        1e6,
    ),
)

#: The message type of the time modes' detector.
TYPE_PARAM = Param(
    "detection_type",
    "point",
    "continuous: each detector frame's message: 'point' (PointStamped when seen), 'pose' "
    "(PoseStamped when seen) or 'pose_array' (a PoseArray every frame, empty when "
    "nothing is seen).",
    choices=tuple(DETECTION_TYPES),
)


def step_model(values: Mapping[str, Any], steps_per_second: float = 1.0) -> MissModel:
    """The misses of a step mode's detector: an episode lasts whole steps."""
    return MissModel(
        float(values["miss_probability"]),
        float(values["miss_episode_probability"]),
        episode_frames(float(values["miss_episode_seconds"]), steps_per_second),
    )


def time_model(values: Mapping[str, Any]) -> MissModel:
    """The misses of a time mode's detector: an episode lasts its seconds."""
    return MissModel(
        float(values["miss_probability"]),
        float(values["miss_episode_probability"]),
        float(values["miss_episode_seconds"]),
    )


def pose_array(frame: str, stamp: Time, seen: tuple[float, float, float] | None) -> PoseArray:
    """A detector frame as a ``PoseArray``: no pose when nothing is seen, one when seen."""
    msg = PoseArray()
    msg.header.frame_id = frame
    msg.header.stamp = stamp
    if seen is not None:
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = seen
        pose.orientation.w = 1.0
        msg.poses = [pose]
    return msg


def detection(
    kind: str, frame: str, stamp: Time, seen: tuple[float, float, float] | None
) -> Any | None:
    """The message of a detector frame of type ``kind`` (None: nothing to publish)."""
    if kind == "pose_array":
        return pose_array(frame, stamp, seen)
    if seen is None:
        return None
    if kind == "pose":
        pose = PoseStamped()
        pose.header.frame_id = frame
        pose.header.stamp = stamp
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = seen
        pose.pose.orientation.w = 1.0
        return pose
    if kind != "point":
        raise ValueError(f"detection_type: expected one of {', '.join(DETECTION_TYPES)}")
    point = PointStamped()
    point.header.frame_id = frame
    point.header.stamp = stamp
    point.point.x, point.point.y, point.point.z = seen
    return point
