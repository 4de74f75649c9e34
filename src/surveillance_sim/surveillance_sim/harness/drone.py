"""A small wall-clock "drone" on an rclpy node, speaking as a real one does (tests, benchmarks).

It publishes ``nav_msgs/Odometry`` at ``pose_rate_hz`` stamped with the wall clock, flies
at ``speed`` m/s straight to the latest goal heard on ``surveillance/agent/waypoint``
(a flight controller holding its setpoint), and has a detector that sees a target
standing at one cell (:meth:`Drone.place_target` moves it), ``detection_z`` metres up,
at ``detection_rate_hz`` while the game's ``vis`` holds from the cell the drone is in.
A frame publishes as ``detection_type`` says (:mod:`surveillance_sim.nodes.detector`:
``point`` and ``pose`` only when seen, ``pose_array`` every frame, empty when nothing
is seen). The detector misses as the simulators' does
(:class:`~surveillance_sim.simulator.detector.MissingDetector`: ``miss_probability`` a
frame; a blind episode of ``miss_episode_seconds`` with ``miss_episode_probability``
each time the target changes cell; :meth:`Drone.blind` starts one now), seeded by
``seed``. No step stamp anywhere. It records when goals came and when it arrived, for
the benchmark's latency figures.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.grid import GridGeometry, MessageError
from surveillance_msgs_py.robot import seconds_stamp
from surveillance_sim.nodes.detector import DETECTION_TYPES, detection
from surveillance_sim.simulator.detector import MissingDetector, MissModel, sighted
from surveillance_synth.formats.world_file import World


@dataclass
class Flight:
    """The drone's rates and speed, and the detector's height."""

    pose_rate_hz: float = 20.0
    detection_rate_hz: float = 10.0
    speed: float = 1.0
    detection_z: float = 1.5
    altitude: float = 2.0
    #: an arrival is recorded this close to a new goal (the executor's arrive_radius)
    arrive_radius: float = 0.25
    #: what a detector frame publishes: 'point', 'pose' or 'pose_array'
    detection_type: str = "point"
    miss_probability: float = 0.0
    miss_episode_probability: float = 0.0
    miss_episode_seconds: float = 0.0
    #: the seed of the detector's misses
    seed: int = 0


class Drone:
    """The drone on ``node`` over ``world``; the target stands at its initial cell."""

    def __init__(self, node: Node, world: World, flight: Flight | None = None) -> None:
        self.flight = flight or Flight()
        self.world = world
        self.game = world.to_game()
        self.cells = self.game.grid_cells()
        self.target_cells = self.game.target_grid_cells()
        self.sighted = sighted(self.game.target_cells, self.game.n_target)
        self.geometry = GridGeometry(world.grid.rows, world.grid.cols, world.cell_size or 1.0)
        self.position = self.geometry.centre(world.grid.agent_start)
        self.target = self.game.target_initial
        f = self.flight
        self.misses = MissingDetector(
            MissModel(f.miss_probability, f.miss_episode_probability, f.miss_episode_seconds),
            f.seed,
        )
        self.odometry = node.create_publisher(Odometry, topics.AGENT_POSE, qos.STEP)
        self.detector = node.create_publisher(
            DETECTION_TYPES[f.detection_type], topics.DETECTION, qos.STEP
        )
        #: ``(time.monotonic(), goal)`` of every goal heard (the setpoint stream)
        self.goals: list[tuple[float, PoseStamped]] = []
        #: ``time.monotonic()`` of each arrival within ``arrive_radius`` of a new goal
        self.arrivals: list[float] = []
        #: ``time.monotonic()`` of each sighting published
        self.sightings: list[float] = []
        #: ``time.monotonic()`` of each frame the target was in sight and not reported
        self.misses_at: list[float] = []
        self._target_goal: tuple[float, float] | None = None
        node.create_subscription(PoseStamped, topics.WAYPOINT, self._on_goal, qos.STEP)
        node.create_timer(1.0 / self.flight.pose_rate_hz, self._fly)
        node.create_timer(1.0 / self.flight.detection_rate_hz, self._detect)

    def place_target(self, location: int) -> None:
        """The target stands at game location ``location`` from now on."""
        self.target = location

    def blind(self, seconds: float) -> None:
        """A blind episode from now, ``seconds`` long (the target in sight is not seen)."""
        self.misses.blind_until = max(self.misses.blind_until, time.monotonic() + seconds)

    def _on_goal(self, msg: PoseStamped) -> None:
        self.goals.append((time.monotonic(), msg))

    def _fly(self) -> None:
        if self.goals:
            goal = self.goals[-1][1].pose.position
            x, y = self.position
            dx, dy = goal.x - x, goal.y - y
            d = math.hypot(dx, dy)
            step = min(d, self.flight.speed / self.flight.pose_rate_hz)
            if d > 0:
                self.position = (x + dx / d * step, y + dy / d * step)
            near = d - step <= self.flight.arrive_radius
            if near and self._target_goal != (goal.x, goal.y):
                self._target_goal = (goal.x, goal.y)
                self.arrivals.append(time.monotonic())
        msg = Odometry()
        msg.header.frame_id = self.geometry.frame
        msg.header.stamp = seconds_stamp(time.time())
        msg.pose.pose.position.x, msg.pose.pose.position.y = self.position
        msg.pose.pose.position.z = self.flight.altitude
        msg.pose.pose.orientation.w = 1.0
        self.odometry.publish(msg)

    def here(self) -> int | None:
        """The game location the drone is over (None: over no free cell)."""
        try:
            cell = self.geometry.cell_at(*self.position)
        except MessageError:
            return None
        return self.cells.index(cell) if cell in self.cells else None

    def _detect(self) -> None:
        here, t, game = self.here(), self.target, self.game
        now = time.monotonic()
        visible = here is not None and game.vis(here, t)
        in_sight = here is not None and game.vis(here, self.sighted[t])
        seen = self.misses.frame(now, self.target_cells[t], in_sight, visible)
        if in_sight and not seen:
            self.misses_at.append(now)
        where = None
        if seen:
            x, y = self.geometry.centre(self.target_cells[t])
            where = (x, y, self.flight.detection_z)
        msg = detection(
            self.flight.detection_type, self.geometry.frame, seconds_stamp(time.time()), where
        )
        if msg is None:
            return  # a point or pose detector that sees nothing says nothing
        self.detector.publish(msg)
        if seen:
            self.sightings.append(now)
