"""The executor node on a robot's clock (``clock:=time``): messages in, a run's outputs out.

What it adapts is ROS-free and tested in process
(:class:`~surveillance_synth.runtime.timed_run.TimedRun`). This module only reads a pose
of ``pose_type`` on ``surveillance/agent/pose`` and detections of ``detection_type`` on
``surveillance/detection`` (and a team's peers'), ticks the clock, and publishes each
decision with its goal on ``surveillance/agent/waypoint`` at ``altitude``, streamed at
``setpoint_rate_hz``. It reports from the first second what it waits for.
"""

from __future__ import annotations

import functools
import time
from typing import Any

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from surveillance_msgs_py import topics
from surveillance_msgs_py.graph import PublisherWatch
from surveillance_msgs_py.grid import MessageError
from surveillance_msgs_py.param_table import Param
from surveillance_msgs_py.rcl_take import library_problem
from surveillance_msgs_py.robot import (
    DETECTION_TYPES,
    POSE_TYPES,
    frame_positions,
    goal_msg,
    plane_position,
    seconds_stamp,
    stamp_seconds,
)
from surveillance_msgs_py.sources import Drained, Kind, SourceGate, sourced_subscription
from surveillance_synth.nodes.decision_topics import DecisionTopics
from surveillance_synth.runtime.live_status import STALE_POSE_ACTIONS
from surveillance_synth.runtime.status import Level
from surveillance_synth.runtime.timed_run import Position, TimedOutput, TimedRun

#: The executor's parameters for ``clock:=time``.
PARAMS = (
    Param(
        "pose_type",
        "pose",
        "clock:=time: the pose message.",
        choices=tuple(POSE_TYPES),
    ),
    Param(
        "detection_type",
        "point",
        "clock:=time: the detection message.",
        choices=tuple(DETECTION_TYPES),
    ),
    Param(
        "arrive_radius",
        0.0,
        "clock:=time: metres from a cell centre that count as in the cell (0: a quarter cell).",
        0.0,
        1e4,
    ),
    Param(
        "detection_timeout",
        0.5,
        "clock:=time: seconds without a detection after an arrival that mean 'not seen' "
        "(longer than the detector's period plus its latency; point and pose detectors).",
        0.001,
        3600.0,
    ),
    Param(
        "detector_timeout",
        1.0,
        "clock:=time, pose_array: seconds without a frame that make the detector silent "
        "(detector_silent: the step tells nothing).",
        0.001,
        3600.0,
    ),
    Param(
        "confirm_frames",
        1,
        "clock:=time: detections of one cell in a step that make a sighting; fewer is a "
        "miss (needs sensor.misses >= 1 when > 1).",
        1,
        100,
    ),
    Param(
        "max_clock_offset",
        1.0,
        "clock:=time: seconds a detection's stamp may be off the executor's clock "
        "(further: refused, its step tells nothing).",
        0.0,
        3600.0,
    ),
    Param(
        "pose_timeout",
        0.5,
        "clock:=time: seconds without a pose that make the pose stream silent (pose_silent).",
        0.001,
        3600.0,
    ),
    Param(
        "stale_pose_action",
        "hold",
        "clock:=time: setpoints while the pose is silent: keep streaming ('hold'), stop "
        "('stop': the autopilot's failsafe takes over), or hold for stale_pose_hold s, then stop.",
        choices=STALE_POSE_ACTIONS,
    ),
    Param(
        "stale_pose_hold",
        2.0,
        "clock:=time, hold_then_stop: seconds of holding before the stream stops.",
        0.0,
        3600.0,
    ),
    Param(
        "status_rate_hz",
        2.0,
        "clock:=time: the status between decisions, this often (its guarantee and margin "
        "of now) on /diagnostics and surveillance/executor/live; 0: none.",
        0.0,
        100.0,
    ),
    Param(
        "settle_seconds",
        1.0,
        "clock:=time: seconds in a cell it was not sent to before the agent counts as there.",
        0.0,
        3600.0,
    ),
    Param(
        "target_max_speed",
        0.0,
        "clock:=time: the target's top speed, m/s; steps longer than the game allows are "
        "faults (0: not monitored).",
        0.0,
        1e4,
    ),
    Param("altitude", 0.0, "clock:=time: the goals' z, metres.", -1e4, 1e4),
    Param(
        "yaw_mode",
        "move",
        "clock:=time: goals head along the move, or at a fixed yaw.",
        choices=("move", "fixed"),
    ),
    Param("yaw", 0.0, "clock:=time: the heading of yaw_mode:=fixed, radians.", -7.0, 7.0),
    Param(
        "setpoint_rate_hz",
        0.0,
        "clock:=time: re-publish the goal this often (PX4/MAVROS need >= 2 Hz); 0: once.",
        0.0,
        1000.0,
    ),
    Param(
        "start",
        "initial",
        "clock:=time: the run starts at the game's initial state, or joins one under way "
        "(the target may be anywhere).",
        choices=("initial", "unknown"),
    ),
)

#: The clock's tick: "not seen" is decided at most this late.
TICK_SECONDS = 0.02
#: Seconds between two log lines of refused input.
WARN_EVERY = 2.0
#: Messages one drain of an input takes at most (more than its queue holds).
DRAIN_LIMIT = 256
#: Seconds a message of a publisher the graph does not name yet waits to be admitted.
PENDING_SECONDS = 0.5


class OnTimeInputs:
    """The on-time subscriptions, timers and goal stream of an executor node."""

    def __init__(
        self,
        node: Node,
        timed: TimedRun,
        out: DecisionTopics,
        watch: PublisherWatch,
        values: dict[str, Any],
    ) -> None:
        self.node, self.timed, self.out, self.watch = node, timed, out, watch
        self.altitude = float(values["altitude"])
        self.goal: PoseStamped | None = None
        self.detection_type = DETECTION_TYPES[str(values["detection_type"])]
        # a robot's streams are often best effort (MAVROS, sensor drivers): hear both
        self.heard = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        pose_type = POSE_TYPES[str(values["pose_type"])]
        self.sources = [str(n) for n in values["sources"] if str(n)]
        inputs = (topics.AGENT_POSE, topics.DETECTION)
        self.gate = SourceGate(node, inputs, self.sources)
        self.peer_gates: list[SourceGate] = []
        #: per input, messages of publishers not named yet: (since, bytes, gid)
        self.pending: dict[str, list[tuple[float, bytes, bytes | None]]] = {}
        # named: who publishes there now, and every stranger whose messages were dropped
        timed.strangers = self.strangers
        self._subscribe(pose_type, topics.AGENT_POSE, self._on_pose, self.gate, "pose")
        self._subscribe(
            self.detection_type, topics.DETECTION, self._on_detection, self.gate, "detection"
        )
        node.create_timer(TICK_SECONDS, self._on_tick)
        node.create_timer(1.0, self._report_waiting)
        rate = float(values["setpoint_rate_hz"])
        self.stream = node.create_timer(1.0 / rate, self._stream) if rate > 0 else None
        self.frames = self.detection_type is DETECTION_TYPES["pose_array"]
        self.streaming = True
        live = float(values["status_rate_hz"])
        if live > 0:
            node.create_timer(1.0 / live, self._live)
        self.map_topic = node.resolve_topic_name(topics.MAP)
        self.pose_topic = node.resolve_topic_name(topics.AGENT_POSE)
        node.get_logger().info(
            f"on time: {values['pose_type']} poses, {values['detection_type']} detections, "
            f"goals at {self.altitude:g} m"
            + (f", streamed at {rate:g} Hz" if rate > 0 else ", each once")
        )

    def now(self) -> float:
        """The node's clock (sim or wall), in seconds."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def listen_to_peers(self, peers: list[str]) -> None:
        """Hear each peer's detections (``/<peer>/surveillance/detection``) as evidence.

        Only from that peer's sources: the executor's ``sources``, a relative name
        resolved in the peer's namespace.
        """
        self.timed.listen_to_peers(len(peers))
        for i, name in enumerate(peers):
            base = "/" + name.strip("/")
            topic = f"{base}/{topics.DETECTION}"
            expected = [n if n.startswith("/") else f"{base}/{n}" for n in self.sources]
            gate = SourceGate(self.node, [topic], expected)
            self.peer_gates.append(gate)
            callback = functools.partial(self._on_peer_detection, i)
            self._subscribe(self.detection_type, topic, callback, gate, "peer_detection")

    def strangers(self) -> list[str]:
        """The strangers on the inputs: publishing now (the graph's), or dropped so far."""
        dropped = {n for gate in (self.gate, *self.peer_gates) for n in gate.strangers()}
        return sorted(set(self.watch.others()) | dropped)

    def _subscribe(
        self, msg_type: type, topic: str, on_message: Any, gate: SourceGate, what: str
    ) -> None:
        """Subscribe so that only the gate's sources are heard (their messages by gid).

        Where messages cannot be taken with their publisher's gid (another rmw or ROS
        distribution: :func:`~surveillance_msgs_py.rcl_take.library_problem`), every
        message is heard and strangers are only named (the status says so).
        """
        sub = sourced_subscription(
            self.node,
            msg_type,
            topic,
            self.heard,
            gate=gate,
            callback=functools.partial(self._drained, msg_type, on_message, what, gate),
            limit=DRAIN_LIMIT,
        )
        if sub is None:
            self.timed.ungated(f"{topic}: {library_problem()}")
            self.node.create_subscription(msg_type, topic, on_message, self.heard)

    def _drained(
        self, msg_type: type, on_message: Any, what: str, gate: SourceGate, drained: Drained
    ) -> None:
        """A drain's admitted messages, deserialized and taken in; the dropped counted.

        A message of a publisher the graph does not name yet is kept aside for at most
        :data:`PENDING_SECONDS` and admitted again (discovery names a node a moment
        after its first messages may come), before the drain's own.
        """
        self.timed.dropped(
            what, drained.stranger, drained.unknown, drained.flood + drained.oversize
        )
        now = time.monotonic()
        waiting, self.pending[what] = self.pending.get(what, []), []
        taken = []
        for since, data, gid in waiting + [(now, d, g) for d, g in drained.pending]:
            kind = gate.admit(gid).kind
            if kind is Kind.NAMED:
                taken.append(data)
            elif kind is Kind.UNKNOWN and now - since < PENDING_SECONDS:
                self.pending[what].append((since, data, gid))
            else:
                stranger = kind is Kind.STRANGER
                self.timed.dropped(what, int(stranger), int(not stranger), 0)
        for data in [*taken, *(d for d, _ in drained.messages)]:
            try:
                msg = deserialize_message(data, msg_type)
            except Exception as exc:  # bytes that are no such message
                self.timed.refuse(f"malformed_{what}", f"malformed {what}: {exc}")
                continue
            on_message(msg)

    def _read(self, msg: Any, what: str) -> Position | None:
        try:
            return Position(*plane_position(msg))
        except MessageError as exc:
            self.timed.refuse(f"malformed_{what}", f"malformed {what}: {exc}")
            return None

    def _on_pose(self, msg: Any) -> None:
        read = self._read(msg, "pose")
        if read is not None:
            self._act(self.timed.pose(self.now(), read))

    def _on_detection(self, msg: Any) -> None:
        if self.frames:
            self._on_frame(msg)
            return
        read = self._read(msg, "detection")
        if read is not None:
            stamp = stamp_seconds(msg.header.stamp)
            self._act(self.timed.detection(self.now(), read, stamp))

    def _on_frame(self, msg: Any) -> None:
        try:
            frame, points = frame_positions(msg)
        except MessageError as exc:
            self.timed.refuse("malformed_detection", f"malformed detection: {exc}")
            return
        seen = [Position(frame, x, y) for x, y in points]
        stamp = stamp_seconds(msg.header.stamp)
        self._act(self.timed.frame(self.now(), seen, stamp, frame))

    def _on_peer_detection(self, peer: int, msg: Any) -> None:
        stamp = stamp_seconds(msg.header.stamp)
        if self.frames:  # a peer's frame: each pose in it a sighting
            try:
                frame, points = frame_positions(msg)
            except MessageError as exc:
                self.timed.refuse("malformed_peer_detection", f"malformed peer detection: {exc}")
                return
            for x, y in points:
                self.timed.peer_detection(peer, self.now(), Position(frame, x, y), stamp)
            return
        read = self._read(msg, "peer_detection")
        if read is not None:
            self.timed.peer_detection(peer, self.now(), read, stamp)

    def _on_tick(self) -> None:
        self._act(self.timed.tick(self.now()))

    def _act(self, outputs: list[TimedOutput]) -> None:
        run = self.timed.run
        g = run.geometry
        for timed in outputs:
            assert g is not None
            stamp = seconds_stamp(self.now())
            goal = timed.goal
            self.goal = goal_msg(g, goal.cell, stamp, altitude=self.altitude, yaw=goal.yaw)
            self.out.waypoint.publish(self.goal)
            if self.stream is not None:
                self.stream.reset()  # a new goal at once; the stream goes on from it
            self.out.publish(timed.output, g, run.obstacles, stamp)

    def _live(self) -> None:
        """Between decisions: the last decision's status as it stands now."""
        status = self.timed.live(self.now())
        if status is not None:
            self.out.live(status.values(), status.level, status.message)

    def _stream(self) -> None:
        """Re-publish the goal with a fresh stamp: a flight controller's setpoint stream.

        While the pose is silent, ``stale_pose_action`` may stop it (the autopilot's own
        failsafe then takes over).
        """
        streaming = self.timed.streaming(self.now())
        if streaming != self.streaming:
            self.streaming = streaming
            if streaming:
                self.node.get_logger().info("setpoint stream resumed: the pose speaks again")
            else:
                self.node.get_logger().error("setpoint stream stopped: the pose is silent")
        if self.goal is not None and streaming:
            self.goal.header.stamp = seconds_stamp(self.now())
            self.out.waypoint.publish(self.goal)

    def _report_waiting(self) -> None:
        """Until the first decision, once a second: what the executor waits for."""
        waiting = self.timed.waiting(self.now(), self.map_topic, self.pose_topic)
        if waiting is not None:
            self.out.diagnose(waiting.values(), Level.WARN, waiting.message)
