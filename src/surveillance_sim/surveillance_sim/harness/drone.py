"""A small wall-clock "drone" on an rclpy node, speaking as a real one does (tests, benchmarks).

It publishes ``nav_msgs/Odometry`` at ``pose_rate_hz`` stamped with the wall clock, flies
at ``speed`` m/s straight to the latest goal heard on ``surveillance/agent/waypoint``
(a flight controller holding its setpoint), and has a detector that publishes a
``PointStamped`` of a target standing at one cell, ``detection_z`` metres up, at
``detection_rate_hz`` while the game's ``vis`` holds from the cell the drone is in, and
nothing otherwise. No step stamp anywhere. It records when goals came and when it
arrived, for the benchmark's latency figures.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.grid import GridGeometry, MessageError
from surveillance_msgs_py.robot import seconds_stamp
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


class Drone:
    """The drone on ``node`` over ``world``; the target stands at its initial cell."""

    def __init__(self, node: Node, world: World, flight: Flight | None = None) -> None:
        self.flight = flight or Flight()
        self.world = world
        self.game = world.to_game()
        self.cells = self.game.grid_cells()
        self.geometry = GridGeometry(world.grid.rows, world.grid.cols, world.cell_size or 1.0)
        self.position = self.geometry.centre(world.grid.agent_start)
        self.target = self.game.target_initial
        self.odometry = node.create_publisher(Odometry, topics.AGENT_POSE, qos.STEP)
        self.detector = node.create_publisher(PointStamped, topics.DETECTION, qos.STEP)
        #: ``(time.monotonic(), goal)`` of every goal heard (the setpoint stream)
        self.goals: list[tuple[float, PoseStamped]] = []
        #: ``time.monotonic()`` of each arrival within ``arrive_radius`` of a new goal
        self.arrivals: list[float] = []
        #: ``time.monotonic()`` of each sighting published
        self.sightings: list[float] = []
        self._target_goal: tuple[float, float] | None = None
        node.create_subscription(PoseStamped, topics.WAYPOINT, self._on_goal, qos.STEP)
        node.create_timer(1.0 / self.flight.pose_rate_hz, self._fly)
        node.create_timer(1.0 / self.flight.detection_rate_hz, self._detect)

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
        here = self.here()
        if here is None or not self.game.vis(here, self.target):
            return  # a detector that sees nothing says nothing
        msg = PointStamped()
        msg.header.frame_id = self.geometry.frame
        msg.header.stamp = seconds_stamp(time.time())
        msg.point.x, msg.point.y = self.geometry.centre(self.cells[self.target])
        msg.point.z = self.flight.detection_z
        self.detector.publish(msg)
        self.sightings.append(time.monotonic())
