"""``mavlink_bridge``: the executor's goals to a MAVLink autopilot, its position back as the pose.

Wiring only. The link's logic (frames, validation, timing) is
:class:`~surveillance_synth.runtime.mavlink_link.Link`, the offboard sequence
:class:`~surveillance_synth.runtime.offboard.OffboardSequence`, the socket
:class:`~surveillance_synth.runtime.mavlink_socket.MavlinkSocket`; all ROS-free. The
node follows the latest goal on ``surveillance/agent/waypoint`` (``PoseStamped`` in
``frame_id``, ENU) and streams it as ``SET_POSITION_TARGET_LOCAL_NED`` at
``setpoint_rate_hz``; each ``LOCAL_POSITION_NED`` (or ``ODOMETRY``) becomes a
``PoseStamped`` on ``surveillance/agent/pose``, stamped with the node's clock at
receipt. It sends its own ``HEARTBEAT`` at 1 Hz and says the link's state on
``/diagnostics`` once a second. Its timers run on the steady clock: the link is wall
time whatever ``use_sim_time`` says.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from surveillance_msgs_py import topics
from surveillance_msgs_py.diagnostics import Diagnostics
from surveillance_msgs_py.node_main import run_node
from surveillance_msgs_py.param_table import FRAME_ID, Param, ParamError
from surveillance_msgs_py.params import declare_params, frame_param
from surveillance_msgs_py.status import to_status
from surveillance_synth.runtime.mavlink_link import (
    POSITION_MESSAGES,
    Link,
    LinkConfig,
    Pose,
    command_long,
    goal_problem,
    heartbeat,
    position_target,
)
from surveillance_synth.runtime.mavlink_socket import MavlinkConnectionError, MavlinkSocket
from surveillance_synth.runtime.offboard import OffboardSequence
from surveillance_synth.runtime.status import Level

PARAMS = (
    Param(
        "connection",
        "udpin:127.0.0.1:14540",
        "pymavlink connection: udpin:HOST:PORT (listen; PX4 SITL's offboard link sends to "
        "14540), udpout:HOST:PORT or tcp:HOST:PORT. Loopback by default.",
    ),
    Param("system_id", 1, "The bridge's MAVLink system id.", 1, 255),
    Param("component_id", 191, "The bridge's component id (191: onboard computer).", 1, 255),
    Param("target_system", 1, "The autopilot's system id; other systems are refused.", 1, 255),
    Param("target_component", 1, "The autopilot's component id (0: any).", 0, 255),
    Param(
        "setpoint_rate_hz",
        10.0,
        "SET_POSITION_TARGET_LOCAL_NED a second (PX4 OFFBOARD needs more than 2).",
        2.0,
        100.0,
    ),
    Param(
        "link_timeout",
        2.0,
        "Seconds without a heartbeat or a position that lose the link (the pose stops).",
        0.1,
        60.0,
    ),
    Param("arm", False, "Arm the vehicle (after the setpoint stream and the mode)."),
    Param("offboard", False, "Switch to PX4 OFFBOARD / ArduPilot GUIDED after the stream."),
    Param(
        "stream_before_mode",
        1.0,
        "Seconds of setpoint stream before the mode switch or arming.",
        0.0,
        60.0,
    ),
    Param(
        "position_message",
        POSITION_MESSAGES[0],
        "Which autopilot message gives the pose.",
        choices=POSITION_MESSAGES,
    ),
    Param("origin_x", 0.0, "Map x (east) of the autopilot's local origin, m.", -1e6, 1e6),
    Param("origin_y", 0.0, "Map y (north) of the autopilot's local origin, m.", -1e6, 1e6),
    Param("origin_z", 0.0, "Map z (up) of the autopilot's local origin, m.", -1e6, 1e6),
    Param(
        "max_coordinate",
        10_000.0,
        "Metres from the origin a position or goal may be; further is refused.",
        1.0,
        1e7,
    ),
    Param(
        "goal_timeout",
        0.0,
        "Seconds after the last goal message the stream stops (0: the last goal streams on; "
        "set it with the executor's stale_pose_action:=stop).",
        0.0,
        3600.0,
    ),
)

#: Every parameter of the node but ``frame_id``, in the order ``--help`` lists them.
TABLE = PARAMS

SUMMARY = """\
Bridges the executor to a MAVLink autopilot (PX4, ArduPilot): its goals become
SET_POSITION_TARGET_LOCAL_NED (ENU to NED) streamed at setpoint_rate_hz, the autopilot's
LOCAL_POSITION_NED becomes the executor's pose; heartbeats both ways; a lost link stops
the pose (the executor's pose_silent). It arms or switches mode only when asked."""

#: Messages one poll reads at most (the rest wait in the socket for the next poll).
DRAIN_LIMIT = 500
#: Seconds between two polls of the socket.
POLL_SECONDS = 0.005


def link_config(values: dict[str, Any]) -> LinkConfig:
    """The link's settings from the node's parameter values."""
    return LinkConfig(
        target_system=int(values["target_system"]),
        target_component=int(values["target_component"]),
        link_timeout=float(values["link_timeout"]),
        origin=(float(values["origin_x"]), float(values["origin_y"]), float(values["origin_z"])),
        max_coordinate=float(values["max_coordinate"]),
        position_message=str(values["position_message"]),
        system_id=int(values["system_id"]),
        component_id=int(values["component_id"]),
    )


def goal_of(msg: PoseStamped) -> Pose:
    """A goal message's position and heading (from its quaternion's yaw)."""
    p, q = msg.pose.position, msg.pose.orientation
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
    return Pose(float(p.x), float(p.y), float(p.z), yaw)


class MavlinkBridge(Node):
    """Goals out as position targets, the autopilot's position in as the pose."""

    def __init__(self, **options: Any) -> None:
        super().__init__("mavlink_bridge", **options)
        values = declare_params(self, PARAMS)
        self.frame = frame_param(self)
        self.config = link_config(values)
        log = self.get_logger()
        try:
            self.socket = MavlinkSocket(
                str(values["connection"]), int(values["system_id"]), int(values["component_id"])
            )
        except MavlinkConnectionError as exc:
            raise ParamError(str(exc)) from None
        if self.socket.listens and not self.socket.host.startswith("127."):
            log.warning(f"listening on {self.socket.host}, not loopback: anyone there may speak")
        self.link = Link(self.config, log.warning)
        self.sequence = OffboardSequence(
            bool(values["offboard"]),
            bool(values["arm"]),
            log.warning,
            stream_before=float(values["stream_before_mode"]),
        )
        self.goal: Pose | None = None
        self.goal_at = 0.0
        self.goal_timeout = float(values["goal_timeout"])
        self.started = time.monotonic()
        self.setpoints = 0
        heard = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.create_subscription(PoseStamped, topics.WAYPOINT, self._on_goal, heard)
        self.pose_pub = self.create_publisher(PoseStamped, topics.AGENT_POSE, QoSProfile(depth=10))
        self.diagnostics = Diagnostics(self)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        rate = float(values["setpoint_rate_hz"])
        self.create_timer(POLL_SECONDS, self._poll, clock=steady)
        self.stream = self.create_timer(1.0 / rate, self._stream, clock=steady)
        self.create_timer(1.0, self._heartbeat, clock=steady)
        self.create_timer(1.0, self._diagnose, clock=steady)
        log.info(
            f"MAVLink on {values['connection']} as {values['system_id']}/"
            f"{values['component_id']}, autopilot {self.config.target_system}/"
            f"{self.config.target_component}; setpoints at {rate:g} Hz; arm "
            f"{values['arm']}, offboard {values['offboard']}"
        )

    # -- ROS in ---------------------------------------------------------------------
    def _on_goal(self, msg: PoseStamped) -> None:
        goal = goal_of(msg)
        why = goal_problem(goal, self.config)
        if not why and msg.header.frame_id != self.frame:
            why = f"goal in frame '{msg.header.frame_id}', expected '{self.frame}'"
        if why:
            self.link.refuse("goal", why, time.monotonic())
            return
        new = goal != self.goal
        self.goal, self.goal_at = goal, time.monotonic()
        if new:
            self._stream()
            self.stream.reset()  # a new goal at once; the stream goes on from it

    # -- MAVLink ----------------------------------------------------------------------
    def _poll(self) -> None:
        messages, more = self.socket.read(DRAIN_LIMIT)
        if more:  # read on at the next poll: a flood delays, it does not stop the node
            self.link.refuse(
                "flood", f"more than {DRAIN_LIMIT} messages in one poll", time.monotonic()
            )
        for msg, address in messages:
            now = time.monotonic()
            received = self.link.receive(msg, address, now)
            if received.pose is not None:
                self._publish_pose(received.pose)
            if received.heartbeat is not None:
                self.sequence.heartbeat(received.heartbeat, now)
            if received.ack is not None:
                self.sequence.ack(*received.ack, now)
        now = time.monotonic()
        self.link.tick(now)
        if self.socket.listens:
            self.socket.peer = self.link.address
        self.sequence.link(self.link.up, now)
        for command in self.sequence.tick(now):
            self.socket.send(
                command_long(command.command, command.params, command.confirmation, self.config)
            )

    def _publish_pose(self, pose: Pose) -> None:
        msg = PoseStamped()
        msg.header.frame_id = self.frame
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = pose.x, pose.y, pose.z
        msg.pose.orientation.z = math.sin(pose.yaw / 2)
        msg.pose.orientation.w = math.cos(pose.yaw / 2)
        self.pose_pub.publish(msg)

    def _boot_ms(self) -> int:
        return int((time.monotonic() - self.started) * 1000)

    def _stream(self) -> None:
        goal, now = self.goal, time.monotonic()
        if goal is None or (self.goal_timeout > 0 and now - self.goal_at > self.goal_timeout):
            return
        self.socket.send(position_target(goal, self.config, self._boot_ms()))
        self.setpoints += 1
        self.sequence.setpoint(now, goal.z - self.config.origin[2])

    def _heartbeat(self) -> None:
        self.socket.send(heartbeat())

    def _diagnose(self) -> None:
        level, message, values = self.link.status(time.monotonic())
        values.update(self.sequence.values())
        values["setpoints"] = self.setpoints
        if self.sequence.state == "refused":
            level = Level.ERROR
            message = "; ".join(m for m in (message, self.sequence.why) if m)
        status = to_status(self.get_name(), values, level=int(level), message=message)
        self.diagnostics.update(status)

    def fault_counts(self) -> dict[str, int]:
        """Link losses and refused input so far (kind: number), said at exit."""
        counts = {f"input:{k}": n for k, n in self.link.refused.items() if n}
        counts["link_lost"] = self.link.counts["link_lost"]
        return counts

    def destroy_node(self) -> None:
        """Close the socket with the node."""
        sock = getattr(self, "socket", None)
        if sock is not None:
            sock.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run surveillance_synth mavlink_bridge``."""
    return run_node(MavlinkBridge, args, table=(*TABLE, FRAME_ID), summary=SUMMARY)


if __name__ == "__main__":
    sys.exit(main())
