"""The surveillance game in continuous time and space: a stand-in for Gazebo (ROS-free).

``sim_node``'s ``mode:=continuous`` runs this. Nothing here has steps:

- **The drone** flies to the latest goal at most ``max_speed`` m/s, accelerating and
  braking at most ``max_accel`` m/s², and holds there (a flight controller holding a
  stream of setpoints); its pose is sampled at ``pose_rate_hz``.
- **The target** moves between cell centres at ``target_speed_mps`` m/s along 4-connected
  paths of free cells. At each cell centre its policy (the simulator's, Section II-A's
  moves: random, evasive, goal, replay) picks its next location among the game's
  ``target.moves``; staying takes the time of one cell. In a game with misses
  (``target.cells``) a location is a cell and the misses so far: the target walks to
  the location's cell, and on the way it is at the cells it crosses with the misses of
  the location it goes to. While the run ``waiting`` (for its executor), the target
  stays at its initial cell; it makes its first move once released.
- **A team** (``starts``: one start a drone) flies several drones at once, each to its
  own goal, each with its own detector, against one target whose policy sees them all
  (:class:`~surveillance_sim.simulator.team_simulation.TeamTarget`).
- **The detector** samples at ``detection_rate_hz``: it sees the target when the game's
  ``vis`` holds between the cell the drone is in at that instant (not the cell it was
  sent to) and the target's cell, that is, line of sight and range at the grid's
  resolution; a location with misses in sight is not seen (the game's miss), and each
  drone's :class:`~surveillance_sim.simulator.detector.MissingDetector` misses on top
  (``misses``, seeded). A sighting is published ``latency`` seconds later, stamped with
  the instant it was made, at the target's position plus Gaussian noise of ``noise`` m
  (seeded). Every frame is queued the same way (:attr:`Sample.frames`: a detector that
  says its silences too); a sighting is a frame that saw the target.

Times are simulated seconds from the start; the node runs them at its real-time factor.
"""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from surveillance_sim.simulator.detector import MissingDetector, MissModel, sighted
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

    ``poses``: ``(drone, time, x, y, yaw)``; ``sightings``: ``(drone, stamp, x, y)`` due
    now (made ``latency`` earlier); ``frames``: every detector frame due now, ``(drone,
    stamp, (x, y) or None)``; ``truth``: ``(time, target location, x, y)`` at the end.
    ``drone`` is the drone's index (0 for a run of one).
    """

    poses: list[tuple[int, float, float, float, float]] = field(default_factory=list)
    sightings: list[tuple[int, float, float, float]] = field(default_factory=list)
    frames: list[tuple[int, float, Point | None]] = field(default_factory=list)
    truth: tuple[float, int, float, float] = (0.0, 0, 0.0, 0.0)


class RunPolicy(Protocol):
    """The target's policy in a run: told every drone's location (a team's, or one)."""

    def reset(self) -> None:
        """Back to the initial state (same seed, same run)."""

    def choose(self, target: int, drones: Sequence[int]) -> int:
        """The target's next location from ``target``, the drones at ``drones``."""

    def agent_moved(self, drone: int, location: int) -> None:
        """Drone ``drone`` came into ``location``."""


@dataclass
class OneDrone:
    """A one-drone :class:`TargetPolicy` as a run's policy."""

    policy: TargetPolicy

    def reset(self) -> None:
        """The policy's reset."""
        self.policy.reset()

    def choose(self, target: int, drones: Sequence[int]) -> int:
        """The policy's choice against the (only) drone."""
        return self.policy.choose(target, drones[0])

    def agent_moved(self, drone: int, location: int) -> None:
        """The policy hears the drone's moves."""
        self.policy.agent_moved(location)


@dataclass
class Airframe:
    """One drone's state in flight: position, velocity, heading, goal and cell."""

    position: Point
    velocity: tuple[float, float] = (0.0, 0.0)
    yaw: float = 0.0
    goal: Point = (0.0, 0.0)
    at: int = 0

    def fly(self, dt: float, flight: Flight) -> None:
        """``dt`` seconds towards the goal within the flight's speed and acceleration."""
        (x, y), (gx, gy), (vx, vy) = self.position, self.goal, self.velocity
        dx, dy = gx - x, gy - y
        dist = math.hypot(dx, dy)
        a, top = flight.max_accel, flight.max_speed
        want = min(top, math.sqrt(2 * a * dist)) if dist > 1e-9 else 0.0
        wx, wy = (dx / dist * want, dy / dist * want) if dist > 1e-9 else (0.0, 0.0)
        ex, ey = wx - vx, wy - vy
        change = math.hypot(ex, ey)
        if change > a * dt:
            ex, ey = ex / change * a * dt, ey / change * a * dt
        vx, vy = vx + ex, vy + ey
        step = math.hypot(vx, vy) * dt
        if step >= dist:  # arrives within this interval: there, at rest
            self.position, self.velocity = (gx, gy), (0.0, 0.0)
        else:
            self.position, self.velocity = (x + vx * dt, y + vy * dt), (vx, vy)
            self.yaw = math.atan2(vy, vx)


class ContinuousRun:
    """Drones, a target and the drones' detectors over a grid world (module docstring).

    ``centre`` gives a location's cell centre, ``locate`` the location whose cell holds
    a point (None: none), ``neighbours`` each location's 4-connected free neighbours.
    ``policy``: the target's (a one-drone policy as :class:`OneDrone`); ``starts``: each
    drone's start (empty: one drone at the game's initial location). Locations are the
    agent's; ``target_place`` gives each target location's (the location of its cell;
    None: the same, a game without misses). ``misses``: each drone's detector's own.
    """

    def __init__(
        self,
        game: SurveillanceGame,
        policy: RunPolicy,
        *,
        centre: Callable[[int], Point],
        locate: Callable[[float, float], int | None],
        neighbours: Sequence[Sequence[int]],
        cell_size: float,
        target_speed_mps: float = 0.25,
        flight: Flight = Flight(),
        sensor: Sensor = Sensor(),
        pose_rate_hz: float = 50.0,
        seed: int = 0,
        starts: Sequence[int] = (),
        target_place: Sequence[int] | None = None,
        misses: MissModel | None = None,
    ) -> None:
        self.game, self.policy = game, policy
        self.place = tuple(range(game.n_target)) if target_place is None else tuple(target_place)
        self.sighted = sighted(game.target_cells, game.n_target)
        #: the target location of (agent location of a cell, misses so far)
        self._location = {(p, game.misses_of(t)): t for t, p in enumerate(self.place)}
        #: while True the target stays where it is (a run waiting for its executor)
        self.waiting = False
        self.starts = tuple(starts) or (game.agent_initial,)
        self.detectors = [
            MissingDetector(misses or MissModel(), f"{seed}-{i}") for i in range(len(self.starts))
        ]
        self.centre, self.locate, self.neighbours = centre, locate, neighbours
        self.cell_size = cell_size
        self.target_speed_mps = target_speed_mps
        self.flight, self.sensor = flight, sensor
        self.pose_period = 1.0 / pose_rate_hz
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: the drone and the target at their initial cells."""
        self.policy.reset()
        self.rng = random.Random(self.seed)
        self.time = 0.0
        self.drones = [Airframe(self.centre(s), goal=self.centre(s), at=s) for s in self.starts]
        self.target_at = self.game.target_initial
        self.target = self.centre(self.place[self.target_at])
        self._path: deque[int] = deque()  # cells the target still walks through
        self._wait = 0.0  # seconds the target still stays
        self._chosen = False  # whether the target has chosen its first move
        self._release_at = 0.0  # when it may (a run that never waited: at once)
        self._going = self.target_at  # the location the target walks to
        self._next_pose = 0.0
        self._next_sample = 0.0
        self._queued: deque[tuple[float, int, float, Point | None]] = deque()
        for d in self.detectors:
            d.reset()

    @property
    def drone(self) -> Point:
        """The (first) drone's position."""
        return self.drones[0].position

    @property
    def drone_at(self) -> int:
        """The location the (first) drone is in."""
        return self.drones[0].at

    def set_goal(self, x: float, y: float, drone: int = 0) -> None:
        """The latest setpoint of ``drone``: it flies there and holds."""
        self.drones[drone].goal = (x, y)

    def advance(self, dt: float) -> Sample:
        """Run ``dt`` simulated seconds; what was sampled and published meanwhile."""
        out = Sample()
        end = self.time + dt
        while self.time < end - 1e-12 or (not self._chosen and self._may_go()):
            if not self._chosen and self._may_go():
                self._chosen = True
                self._choose()
                continue
            # integrate up to the next event (pose or sample), at most one pose period
            nxt = min(end, self._next_pose, self._next_sample, self.time + self.pose_period)
            if nxt > self.time:
                self._fly(nxt - self.time)
                if self._chosen:
                    self._walk(nxt - self.time)
                self.time = nxt
            if self.time >= self._next_pose - 1e-12:
                for i, d in enumerate(self.drones):
                    out.poses.append((i, self.time, *d.position, d.yaw))
                self._next_pose += self.pose_period
            if self.time >= self._next_sample - 1e-12:
                self._sense()
                self._next_sample += 1.0 / self.sensor.rate_hz
            while self._queued and self._queued[0][0] <= self.time + 1e-12:
                _, drone, stamp, seen = self._queued.popleft()
                out.frames.append((drone, stamp, seen))
                if seen is not None:
                    out.sightings.append((drone, stamp, *seen))
        out.truth = (self.time, self.target_at, *self.target)
        return out

    # -- the drone ------------------------------------------------------------------
    def _fly(self, dt: float) -> None:
        for i, d in enumerate(self.drones):
            d.fly(dt, self.flight)
            here = self.locate(*d.position)
            if here is not None and here != d.at:
                d.at = here
                self.policy.agent_moved(i, here)

    # -- the target -----------------------------------------------------------------
    def _choose(self) -> None:
        """At a cell centre: the policy's next location, and the path there."""
        nxt = self.policy.choose(self.target_at, [d.at for d in self.drones])
        if nxt not in self.game.target_moves[self.target_at]:
            raise RuntimeError(f"target policy made an illegal move {self.target_at} -> {nxt}")
        self._going = nxt
        here, there = self.place[self.target_at], self.place[nxt]
        if here == there:
            self._wait = self.cell_size / self.target_speed_mps
            self.target_at = nxt  # the same cell, the misses the move says
        else:
            self._path = deque(self._route(here, there))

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
        left = dt * self.target_speed_mps
        while left > 1e-12:
            if self._wait > 0:
                used = min(self._wait, left / self.target_speed_mps)
                self._wait -= used
                left -= used * self.target_speed_mps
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
                    self.target_at = self._going
                    self._choose()
                    continue
            here = self.locate(*self.target)
            if here is not None:
                misses = self.game.misses_of(self._going)
                self.target_at = self._location.get((here, misses), self.target_at)

    # -- the detector ---------------------------------------------------------------
    def _sense(self) -> None:
        game, t = self.game, self.target_at
        cell = self.place[t]
        for i, d in enumerate(self.drones):
            visible = game.vis(d.at, t)
            in_sight = game.vis(d.at, self.sighted[t])
            seen: Point | None = None
            if self.detectors[i].frame(self.time, cell, in_sight, visible):
                noise = self.sensor.noise
                x, y = self.target
                if noise > 0:
                    x, y = x + self.rng.gauss(0, noise), y + self.rng.gauss(0, noise)
                seen = (x, y)
            self._queued.append((self.time + self.sensor.latency, i, self.time, seen))

    def _may_go(self) -> bool:
        """Whether the target may make its first move now (released, its instant come)."""
        return not self.waiting and self.time >= self._release_at - 1e-12

    def release(self) -> None:
        """The executor is there: the target makes its first move at the next sample.

        So the target's walk keeps the phase against the detector it has in a run that
        never waited (whose target goes at time 0, a sample).
        """
        if self.waiting:
            self.waiting = False
            self._release_at = self._next_sample
