"""The surveillance game in continuous time and space: a stand-in for Gazebo (ROS-free).

``sim_node``'s ``mode:=continuous`` runs this. Nothing here has steps:

- **The drone** flies to the latest goal at most ``max_speed`` m/s, accelerating and
  braking at most ``max_accel`` m/s², and holds there (a flight controller holding a
  stream of setpoints); its pose is sampled at ``pose_rate_hz``.
- **The target** moves between cell centres at ``target_speed`` m/s along 4-connected
  paths of free cells. At each cell centre its policy (the simulator's, Section II-A's
  moves: random, evasive, goal, replay) picks its next location among the game's
  ``target.moves``; staying takes the time of one cell.
- **The detector** samples at ``detection_rate_hz``: it sees the target when the game's
  ``vis`` holds between the cell the drone is in at that instant (not the cell it was
  sent to) and the target's cell, that is, line of sight and range at the grid's
  resolution; a sighting is published ``latency`` seconds later, stamped with the
  instant it was made, at the target's position plus Gaussian noise of ``noise`` m
  (seeded). Nothing is published when it sees nothing.

Times are simulated seconds from the start; the node runs them at its real-time factor.
"""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from surveillance_sim.simulator.simulated_game import TargetPolicy
from surveillance_synth.model.game import SurveillanceGame

Point = tuple[float, float]


@dataclass(frozen=True)
class Flight:
    """The drone's limits: top speed (m/s) and acceleration (m/s²)."""

    max_speed: float = 2.0
    max_accel: float = 2.0


@dataclass(frozen=True)
class Sensor:
    """The detector: samples a second, seconds from sample to message, noise (m)."""

    rate_hz: float = 10.0
    latency: float = 0.05
    noise: float = 0.0


@dataclass
class Sample:
    """What the run produced in one :meth:`ContinuousRun.advance`: poses, sightings, truth.

    ``poses``: ``(time, x, y, yaw)``; ``sightings``: ``(stamp, x, y)`` due now (made
    ``latency`` earlier); ``truth``: ``(time, target location, x, y)`` at the end.
    """

    poses: list[tuple[float, float, float, float]] = field(default_factory=list)
    sightings: list[tuple[float, float, float]] = field(default_factory=list)
    truth: tuple[float, int, float, float] = (0.0, 0, 0.0, 0.0)


class ContinuousRun:
    """A drone, a target and a detector over a grid world (module docstring).

    ``centre`` gives a location's cell centre, ``locate`` the location whose cell holds
    a point (None: none), ``neighbours`` each location's 4-connected free neighbours.
    """

    def __init__(
        self,
        game: SurveillanceGame,
        policy: TargetPolicy,
        *,
        centre: Callable[[int], Point],
        locate: Callable[[float, float], int | None],
        neighbours: Sequence[Sequence[int]],
        cell_size: float,
        target_speed: float = 0.25,
        flight: Flight = Flight(),
        sensor: Sensor = Sensor(),
        pose_rate_hz: float = 50.0,
        seed: int = 0,
    ) -> None:
        self.game, self.policy = game, policy
        self.centre, self.locate, self.neighbours = centre, locate, neighbours
        self.cell_size = cell_size
        self.target_speed = target_speed
        self.flight, self.sensor = flight, sensor
        self.pose_period = 1.0 / pose_rate_hz
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: the drone and the target at their initial cells."""
        self.policy.reset()
        self.rng = random.Random(self.seed)
        self.time = 0.0
        self.drone = self.centre(self.game.agent_initial)
        self.velocity = (0.0, 0.0)
        self.yaw = 0.0
        self.goal = self.drone
        self.drone_at = self.game.agent_initial
        self.target_at = self.game.target_initial
        self.target = self.centre(self.target_at)
        self._path: deque[int] = deque()  # cells the target still walks through
        self._wait = 0.0  # seconds the target still stays
        self._next_pose = 0.0
        self._next_sample = 0.0
        self._queued: deque[tuple[float, float, float, float]] = deque()
        self._choose()

    def set_goal(self, x: float, y: float) -> None:
        """The latest setpoint: the drone flies there and holds."""
        self.goal = (x, y)

    def advance(self, dt: float) -> Sample:
        """Run ``dt`` simulated seconds; what was sampled and published meanwhile."""
        out = Sample()
        end = self.time + dt
        while self.time < end - 1e-12:
            # integrate up to the next event (pose or sample), at most one pose period
            nxt = min(end, self._next_pose, self._next_sample, self.time + self.pose_period)
            if nxt > self.time:
                self._fly(nxt - self.time)
                self._walk(nxt - self.time)
                self.time = nxt
            if self.time >= self._next_pose - 1e-12:
                out.poses.append((self.time, *self.drone, self.yaw))
                self._next_pose += self.pose_period
            if self.time >= self._next_sample - 1e-12:
                self._sense()
                self._next_sample += 1.0 / self.sensor.rate_hz
            while self._queued and self._queued[0][0] <= self.time + 1e-12:
                _, stamp, x, y = self._queued.popleft()
                out.sightings.append((stamp, x, y))
        out.truth = (self.time, self.target_at, *self.target)
        return out

    # -- the drone ------------------------------------------------------------------
    def _fly(self, dt: float) -> None:
        (x, y), (gx, gy), (vx, vy) = self.drone, self.goal, self.velocity
        dx, dy = gx - x, gy - y
        dist = math.hypot(dx, dy)
        a, top = self.flight.max_accel, self.flight.max_speed
        want = min(top, math.sqrt(2 * a * dist)) if dist > 1e-9 else 0.0
        wx, wy = (dx / dist * want, dy / dist * want) if dist > 1e-9 else (0.0, 0.0)
        ex, ey = wx - vx, wy - vy
        change = math.hypot(ex, ey)
        if change > a * dt:
            ex, ey = ex / change * a * dt, ey / change * a * dt
        vx, vy = vx + ex, vy + ey
        step = math.hypot(vx, vy) * dt
        if step >= dist:  # arrives within this interval: there, at rest
            self.drone, self.velocity = (gx, gy), (0.0, 0.0)
        else:
            self.drone, self.velocity = (x + vx * dt, y + vy * dt), (vx, vy)
            self.yaw = math.atan2(vy, vx)
        here = self.locate(*self.drone)
        if here is not None and here != self.drone_at:
            self.drone_at = here
            self.policy.agent_moved(here)

    # -- the target -----------------------------------------------------------------
    def _choose(self) -> None:
        """At a cell centre: the policy's next location, and the path there."""
        nxt = self.policy.choose(self.target_at, self.drone_at)
        if nxt not in self.game.target_moves[self.target_at]:
            raise RuntimeError(f"target policy made an illegal move {self.target_at} -> {nxt}")
        if nxt == self.target_at:
            self._wait = self.cell_size / self.target_speed
        else:
            self._path = deque(self._route(self.target_at, nxt))

    def _route(self, start: int, goal: int) -> list[int]:
        """A shortest 4-connected path of free cells from ``start`` to ``goal`` (goal included)."""
        came: dict[int, int] = {start: start}
        queue = deque([start])
        while queue:
            c = queue.popleft()
            if c == goal:
                break
            for n in self.neighbours[c]:
                if n not in came:
                    came[n] = c
                    queue.append(n)
        path = [goal]
        while path[-1] != start:
            path.append(came[path[-1]])
        return path[-2::-1]

    def _walk(self, dt: float) -> None:
        left = dt * self.target_speed
        while left > 1e-12:
            if self._wait > 0:
                used = min(self._wait, left / self.target_speed)
                self._wait -= used
                left -= used * self.target_speed
                if self._wait <= 1e-12:
                    self._wait = 0.0
                    self._choose()
                continue
            (x, y), (cx, cy) = self.target, self.centre(self._path[0])
            dist = math.hypot(cx - x, cy - y)
            if dist > left:
                self.target = (x + (cx - x) / dist * left, y + (cy - y) / dist * left)
                left = 0.0
            else:
                self.target = (cx, cy)
                left -= dist
                self._path.popleft()
                if not self._path:
                    self.target_at = self.locate(cx, cy) or self.target_at
                    self._choose()
            here = self.locate(*self.target)
            if here is not None:
                self.target_at = here

    # -- the detector ---------------------------------------------------------------
    def _sense(self) -> None:
        if not self.game.vis(self.drone_at, self.target_at):
            return
        noise = self.sensor.noise
        x, y = self.target
        if noise > 0:
            x, y = x + self.rng.gauss(0, noise), y + self.rng.gauss(0, noise)
        self._queued.append((self.time + self.sensor.latency, self.time, x, y))
