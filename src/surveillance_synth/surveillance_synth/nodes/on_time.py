"""The executor node on a robot's clock (``clock:=time``): a thin adapter.

What it adapts is ROS-free and tested in process:
:class:`~surveillance_synth.runtime.timed_steps.TimedSteps` makes the game's steps from
arrivals and the detector's silences, :class:`~surveillance_synth.runtime.timed_steps.
CellTracker` puts the pose in a cell, and a lost executor's way back is computed in a
:class:`~surveillance_synth.runtime.recovery.BackgroundRecovery` thread while the drone
flies a search. This module only turns messages into those calls and decisions into
goals: a pose of ``pose_type`` on ``surveillance/agent/pose``, detections of
``detection_type`` on ``surveillance/detection``, goals on ``surveillance/agent/waypoint``
at ``altitude`` with a heading, streamed at ``setpoint_rate_hz``. It reports from the
first second what it waits for.
"""

from __future__ import annotations

import functools
import math
import time
from collections import Counter
from typing import TYPE_CHECKING, Any

from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy

from surveillance_msgs_py import topics
from surveillance_msgs_py.grid import MessageError
from surveillance_msgs_py.param_table import Param
from surveillance_msgs_py.robot import (
    DETECTION_TYPES,
    POSE_TYPES,
    goal_msg,
    heading,
    plane_position,
    seconds_stamp,
    stamp_seconds,
)
from surveillance_msgs_py.status import WARN, to_status
from surveillance_synth.formats.errors import InputError
from surveillance_synth.runtime.region_execution import PeerSightings
from surveillance_synth.runtime.timed_steps import (
    NOT_ERRORS,
    CellTracker,
    TimeAssumption,
    TimedDecision,
    TimedSteps,
    time_needs,
)

if TYPE_CHECKING:
    from surveillance_synth.nodes.executor_node import ExecutorNode

#: The executor's parameters for ``clock:=time``.
PARAMS = (
    Param("pose_type", "pose", f"clock:=time: the pose message, one of {', '.join(POSE_TYPES)}."),
    Param(
        "detection_type",
        "point",
        f"clock:=time: the detection message, one of {', '.join(DETECTION_TYPES)}.",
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
        "(longer than the detector's period plus its latency).",
        0.001,
        3600.0,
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
    Param("yaw_mode", "move", "clock:=time: goals head 'move' (along the move) or 'fixed'."),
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
        "clock:=time: 'initial' (the run starts at the game's initial state) or 'unknown' "
        "(joining a run: the target may be anywhere).",
    ),
)

#: Counts that are no input error: what a robot in flight does too.
INFO = NOT_ERRORS | {"pose_over_obstacle", "pose_outside_area", "detection_outside_region"}
#: Seconds a detection's stamp may be off the node's clock before it is not believed.
STAMP_TOLERANCE = 10.0
#: The clock's tick: "not seen" is decided at most this late.
TICK_SECONDS = 0.02


class OnTime:
    """The executor node's inputs and outputs on time (module docstring)."""

    def __init__(self, node: ExecutorNode, values: dict[str, Any]) -> None:
        self.node = node
        ex = node.runner
        why = time_needs(ex.game)
        if why:
            raise InputError(f"clock: time: {why}")
        for key, table in (("pose_type", POSE_TYPES), ("detection_type", DETECTION_TYPES)):
            if values[key] not in table:
                raise InputError(f"{key}: expected one of {', '.join(table)}, got {values[key]!r}")
        if values["yaw_mode"] not in ("move", "fixed"):
            raise InputError(f"yaw_mode: expected 'move' or 'fixed', got {values['yaw_mode']!r}")
        if values["start"] not in ("initial", "unknown"):
            raise InputError(f"start: expected 'initial' or 'unknown', got {values['start']!r}")
        self.altitude = float(values["altitude"])
        self.fixed_yaw = float(values["yaw"]) if values["yaw_mode"] == "fixed" else None
        self.radius = float(values["arrive_radius"])
        self.target_max_speed = float(values["target_max_speed"])
        self.steps = TimedSteps(
            ex,
            TimeAssumption(),  # its cell size comes with the geometry
            float(values["detection_timeout"]),
            start_known=values["start"] == "initial",
            settle=float(values["settle_seconds"]),
        )
        self.tracker: CellTracker | None = None
        self.counts: Counter[str] = Counter()
        self.goal: PoseStamped | None = None
        self.yaw = self.fixed_yaw or 0.0
        self.poses = self.detections = 0
        self.refusing = ""
        self._refused_at = -math.inf
        self._latency: list[float] = []
        pose_type = POSE_TYPES[str(values["pose_type"])]
        self.detection_type = DETECTION_TYPES[str(values["detection_type"])]
        self.sightings: PeerSightings | None = None
        # a robot's streams are often best effort (MAVROS, sensor drivers): hear both
        heard = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        node.create_subscription(pose_type, topics.AGENT_POSE, self._on_pose, heard)
        node.create_subscription(self.detection_type, topics.DETECTION, self._on_detection, heard)
        node.create_timer(TICK_SECONDS, self._on_tick)
        node.create_timer(1.0, self._report_waiting)
        rate = float(values["setpoint_rate_hz"])
        self.stream = node.create_timer(1.0 / rate, self._stream) if rate > 0 else None
        node.get_logger().info(
            f"on time: {values['pose_type']} poses, {values['detection_type']} detections, "
            f"goals at {self.altitude:g} m"
            + (f", streamed at {rate:g} Hz" if rate > 0 else ", each once")
        )

    # -- clock and geometry ---------------------------------------------------------
    def now(self) -> float:
        """The node's clock (sim or wall), in seconds."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _ready(self) -> bool:
        """Whether the geometry is known (a world, or the map); sets up the tracker."""
        g = self.node.geometry
        if g is None:
            return False
        if self.tracker is None:
            self.tracker = CellTracker(self._locate, self._centre, self.radius or g.cell_size / 4)
            speed = self.node.target_speed_cells or self._target_reach()
            self.steps.assumption = TimeAssumption(g.cell_size, speed, self.target_max_speed)
        return True

    def _target_reach(self) -> int:
        """The target's cells a step read off its moves (grid distance; without a world).

        The grid distance is at most the path distance the world's speed counts, so the
        steps this allows are never longer than the world's would.
        """
        g = self.node.geometry
        assert g is not None
        cells, reach = self.node.cells, 1
        for t, moves in enumerate(self.node.runner.game.target_moves[: len(cells)]):
            r0, c0 = divmod(cells[t], g.cols)
            for m in moves:
                if m < len(cells):  # a region's 'out' has no cell
                    r, c = divmod(cells[m], g.cols)
                    reach = max(reach, abs(r - r0) + abs(c - c0))
        return reach

    def _locate(self, x: float, y: float, *, target: bool = False) -> int | None:
        """The agent's location holding a point (``target``: the target's; None: none).

        A region's drone is located in its area, a sighting in its region's cells.
        """
        g = self.node.geometry
        assert g is not None
        table = self.node.location if target else self.node.agent_location
        try:
            return table.get(g.cell_at(x, y))
        except MessageError:
            return None

    def _centre(self, loc: int) -> tuple[float, float]:
        g = self.node.geometry
        assert g is not None
        return g.centre(self.node.agent_cells[loc])

    # -- input ----------------------------------------------------------------------
    def _refuse(self, key: str, why: str) -> None:
        self.counts[key] += 1
        self.refusing = why
        self._refused_at = time.monotonic()
        self.node.get_logger().warning(why, throttle_duration_sec=2.0)

    def _position(self, msg: Any, what: str) -> tuple[float, float] | None:
        try:
            frame, x, y = plane_position(msg)
        except MessageError as exc:
            self._refuse(f"malformed_{what}", f"malformed {what}: {exc}")
            return None
        if frame != self.node.frame:
            self._refuse(
                f"{what}_wrong_frame",
                f"{what} in frame '{frame}' refused: expected '{self.node.frame}' "
                "(remap, or set frame_id)",
            )
            return None
        return x, y

    def _on_pose(self, msg: Any) -> None:
        if not self._ready():
            self.counts["before_map"] += 1
            return
        xy = self._position(msg, "pose")
        if xy is None:
            return
        self.poses += 1
        assert self.tracker is not None
        g = self.node.geometry
        assert g is not None
        try:
            g.cell_at(*xy, "pose")
        except MessageError as exc:
            self._refuse("pose_off_grid", str(exc))
            return
        if self._locate(*xy) is None:  # between cells, in flight (or out of its area)
            outside = self.node.region and self._on_free_cell(*xy)
            self.counts["pose_outside_area" if outside else "pose_over_obstacle"] += 1
        start = time.perf_counter()
        self.node.take_recovery()
        self._act(self.steps.pose(self.now(), self.tracker.update(*xy)), start)

    def _on_detection(self, msg: Any) -> None:
        if not self._ready():
            self.counts["before_map"] += 1
            return
        xy = self._position(msg, "detection")
        if xy is None:
            return
        self.detections += 1
        loc = self._locate(*xy, target=True)
        if loc is None and self.node.region and self._on_free_cell(*xy):
            # outside its region: in the region's game the target is at 'out', unseen
            self.counts["detection_outside_region"] += 1
            return
        if loc is None:
            self._refuse(
                "detection_off_free_cells", f"detection ({xy[0]:g}, {xy[1]:g}) is on no free cell"
            )
            return
        now, stamp = self.now(), stamp_seconds(msg.header.stamp)
        if not abs(now - stamp) <= STAMP_TOLERANCE:
            self.counts["detection_stamp_off_clock"] += 1
            stamp = now
        start = time.perf_counter()
        self.node.take_recovery()
        self._act(self.steps.detection(stamp, loc), start)

    def listen_to(self, peers: list[str]) -> PeerSightings:
        """Hear each peer's detections (``/<peer>/surveillance/detection``) as evidence.

        A sighting narrows the belief by the target's reach since (:class:`PeerSightings`),
        which needs the target's top speed.
        """
        if self.target_max_speed <= 0:
            raise InputError(
                "peers: on time a peer's sighting needs the target's top speed "
                "(target_max_speed > 0)"
            )
        node = self.node
        self.sightings = PeerSightings(node.runner, node.layout, self._target_steps, len(peers))
        heard = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        for i, name in enumerate(peers):
            topic = f"/{name.strip('/')}/{topics.DETECTION}"
            callback = functools.partial(self._on_peer_detection, i)
            node.create_subscription(self.detection_type, topic, callback, heard)
        return self.sightings

    def _target_steps(self, seconds: float) -> int:
        """The time assumption's (set once the geometry is known)."""
        return self.steps.assumption.target_steps(seconds)

    def _on_peer_detection(self, peer: int, msg: Any) -> None:
        if not self._ready():
            self.counts["before_map"] += 1
            return
        xy = self._position(msg, "peer_detection")
        if xy is None:
            return
        assert self.sightings is not None
        if not self._on_free_cell(*xy):
            why = f"a peer's detection ({xy[0]:g}, {xy[1]:g}) is on no free cell"
            self._refuse("peer_detection_off_free_cells", why)
            return
        g = self.node.geometry
        assert g is not None
        now, stamp = self.now(), stamp_seconds(msg.header.stamp)
        if not abs(now - stamp) <= STAMP_TOLERANCE:
            self.counts["peer_detection_stamp_off_clock"] += 1
            return
        self.sightings.sighting(peer, stamp, g.cell_at(*xy))

    def _on_free_cell(self, x: float, y: float) -> bool:
        g = self.node.geometry
        assert g is not None
        try:
            return g.cell_at(x, y) not in self.node.obstacles
        except MessageError:
            return False

    def _on_tick(self) -> None:
        if self._ready():
            self.node.take_recovery()
            self._act(self.steps.tick(self.now()), time.perf_counter())

    # -- output ---------------------------------------------------------------------
    def _act(self, decisions: list[TimedDecision], start: float) -> None:
        for timed in decisions:
            d = timed.decision
            if self.sightings is not None and timed is decisions[-1]:
                # the peers' latest sightings narrow the belief before it goes out
                self.sightings.decided(timed.since, timed.at)
                d.exact = self.node.runner.exact
            g = self.node.geometry
            assert g is not None
            cells = self.node.agent_cells
            self.yaw = heading(g, cells[d.agent], cells[d.waypoint], self.fixed_yaw, self.yaw)
            stamp = seconds_stamp(self.now())
            self.goal = goal_msg(g, cells[d.waypoint], stamp, altitude=self.altitude, yaw=self.yaw)
            self.node.pub_waypoint.publish(self.goal)
            if self.stream is not None:
                self.stream.reset()  # a new goal at once; the stream goes on from it
            latency = time.perf_counter() - start
            self._latency.append(latency)
            self.node.publish_decision(
                d, stamp=stamp, decide_s=latency, evidence_s=latency, extra=self._values(timed)
            )

    def _stream(self) -> None:
        """Re-publish the goal with a fresh stamp: a flight controller's setpoint stream."""
        if self.goal is not None:
            self.goal.header.stamp = seconds_stamp(self.now())
            self.node.pub_waypoint.publish(self.goal)

    def _values(self, timed: TimedDecision) -> dict[str, Any]:
        d = timed.decision
        flying = "strategy" if d.node is not None else (d.recovery or "hold")
        values: dict[str, Any] = {
            "clock": "time",
            "observed_since": f"{timed.since:.3f}",
            "observed_at": f"{timed.at:.3f}",
            "step_seconds": f"{timed.seconds:.3f}",
            "time_margin_s": "" if math.isinf(timed.margin) else f"{timed.margin:.3f}",
            "target_steps": timed.target_steps,
            "belief_assumed": timed.assumed,
            "belief_allowed": timed.allowed,
            "flying": flying,
        }
        for key, n in sorted((self.counts + self.steps.counts).items()):
            values[f"{'info' if key in INFO else 'input'}:{key}"] = n
        return values

    def refusing_now(self) -> str:
        """What input was refused in the last 5 s ('' when none): said at WARN."""
        return self.refusing if time.monotonic() - self._refused_at < 5.0 else ""

    def _report_waiting(self) -> None:
        """Until the first decision, once a second: what the executor waits for."""
        if self.steps.last is not None:
            return
        if self.node.geometry is None:
            waiting = f"the map on {self.node.map_topic} (or the parameter 'world')"
        elif self.poses == 0:
            waiting = f"a pose ({self.node.pose_topic})"
        else:
            waiting = self.steps.waiting_for(self.now())
        values: dict[str, Any] = {
            "clock": "time",
            "waiting_for": waiting,
            "poses": self.poses,
            "detections": self.detections,
        }
        for key, n in sorted((self.counts + self.steps.counts).items()):
            values[f"{'info' if key in INFO else 'input'}:{key}"] = n
        message = "; ".join(m for m in (f"waiting for {waiting}", self.refusing_now()) if m)
        self.node.diagnostics.update(
            to_status(self.node.get_name(), values, level=WARN, message=message)
        )
