"""The simulator's ``mode:=continuous`` without ROS: what a tick produced, what a setpoint may do.

:class:`ContinuousMode` runs a :class:`~.continuous.ContinuousRun` one tick
(``1 / pose_rate_hz`` simulated seconds) at a time and returns what the tick produced,
a :class:`Tick`: every drone's poses, the detector's frames and sightings now due (made
``latency`` earlier), the target's truth, the status when one is due (twice a simulated
second) and, once ``duration`` simulated seconds have passed since the start, why the
run ended (:class:`Ended`, with the last status, ``done``).

The run starts when its executors are there, as the step modes wait for step 0's
acknowledgement: until every drone has had a setpoint accepted the clock runs and the
drones' poses go out (an executor needs them to decide), but the target stays at its
initial cell and the status says ``waiting_for_executor``; ``duration`` counts from the
start. A setpoint from a node other than the drone's executor is refused (the status
and the refusal name the publishers), one outside the drone's area (a region drone's
geofence) too, and each is counted; neither starts the run. The latest accepted
setpoint is where the drone flies. The nodes
(:mod:`surveillance_sim.nodes.continuous_mode`) only turn messages into these calls and
these records into messages.

Locations are indices into ``cells`` (the game's free cells, as the run has them);
the status, the truth and a drone's area speak of map cells.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from surveillance_sim.simulator.continuous import ContinuousRun

#: Status messages a simulated second.
STATUS_RATE_HZ = 2.0
#: What a drone's setpoints are counted as (``goals``: accepted).
COUNTS = ("goals", "malformed", "foreign", "illegal")


@dataclass(frozen=True)
class Drone:
    """One drone of the run: its name in the status, its start, where it may fly.

    ``name``: '' for the one drone of ``sim_node`` (its status keys are unsuffixed);
    ``start``: its location; ``area``: the map cells its setpoints may be in (None: any).
    """

    name: str
    start: int
    area: frozenset[int] | None = None


@dataclass(frozen=True)
class Pose:
    """Drone ``drone`` at ``time``: position (m), altitude (its setpoint's) and heading."""

    drone: int
    time: float
    x: float
    y: float
    z: float
    yaw: float


@dataclass(frozen=True)
class Sighting:
    """Drone ``drone``'s detector saw the target at ``(x, y)`` at ``stamp`` (published now)."""

    drone: int
    stamp: float
    x: float
    y: float


@dataclass(frozen=True)
class Frame:
    """Drone ``drone``'s detector frame taken at ``stamp`` (published now): what it saw.

    ``seen``: the target's (noisy) position, None when the frame saw nothing.
    """

    drone: int
    stamp: float
    seen: tuple[float, float] | None


@dataclass(frozen=True)
class Truth:
    """Where the target is at ``time``: its map cell and its position."""

    time: float
    cell: int
    x: float
    y: float


@dataclass(frozen=True)
class DroneStatus:
    """One drone in the status: its map cell, position, setpoint and detector counts."""

    name: str
    cell: int
    x: float
    y: float
    counts: dict[str, int]
    fenced: bool
    detector: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class Status:
    """The simulator's status at ``time`` (:meth:`values` gives its keys).

    ``message``: the latest refusal since the last status ('' when none);
    ``waiting``: no executor has started the run yet; ``started_at``: the simulated
    time it started (None: waiting); ``target_misses``: the misses the target's
    location records (0 without ``target.cells``).
    """

    time: float
    target: int
    target_xy: tuple[float, float]
    seen: int | None
    policy: str
    sightings: int
    resets: int
    done: bool
    drones: tuple[DroneStatus, ...]
    message: str = ""
    waiting: bool = False
    target_misses: int = 0
    started_at: float | None = None

    def values(self, foreign: Sequence[str], rivals: Sequence[str]) -> dict[str, Any]:
        """The status's key-values; ``foreign``/``rivals``: the graph's strangers (names)."""
        out: dict[str, Any] = {
            "time": f"{self.time:.3f}",
            "mode": "continuous",
            "target": self.target,
            "target_x": f"{self.target_xy[0]:.3f}",
            "target_y": f"{self.target_xy[1]:.3f}",
            "target_misses": self.target_misses,
            "seen": "" if self.seen is None else self.seen,
            "policy": self.policy,
            "waiting_for_executor": self.waiting,
            "started_at": "" if self.started_at is None else f"{self.started_at:.3f}",
            "sightings": self.sightings,
            "foreign_publishers": " ".join(foreign),
            "other_publishers": " ".join(rivals),
            "resets": self.resets,
            "done": self.done,
        }
        if any(d.name for d in self.drones):
            out["drones"] = " ".join(d.name for d in self.drones)
        for d in self.drones:
            on = f":{d.name}" if d.name else ""
            out[f"agent{on}"] = d.cell
            out[f"agent_x{on}"] = f"{d.x:.3f}"
            out[f"agent_y{on}"] = f"{d.y:.3f}"
            out[f"goals{on}"] = d.counts["goals"]
            out[f"malformed_waypoints{on}"] = d.counts["malformed"]
            out[f"foreign_waypoints{on}"] = d.counts["foreign"]
            if d.fenced:
                out[f"illegal_waypoints{on}"] = d.counts["illegal"]
            for key, n in d.detector.items():
                out[f"{key}{on}"] = n
        return out

    def warns(self, foreign: Sequence[str], rivals: Sequence[str]) -> bool:
        """Whether the status is a warning: a refusal, or strangers on the graph."""
        return bool(self.message or foreign or rivals)


@dataclass(frozen=True)
class Ended:
    """The run ended at this tick: why (a line for the log), and the last status."""

    why: str
    status: Status


@dataclass(frozen=True)
class Tick:
    """What one tick produced, in the order it is published.

    ``status``: the status when one was due (the truth marker goes with it); ``ended``:
    set on the tick that reached ``duration``.
    """

    time: float
    poses: tuple[Pose, ...]
    sightings: tuple[Sighting, ...]
    truth: Truth
    status: Status | None = None
    ended: Ended | None = None
    frames: tuple[Frame, ...] = ()


@dataclass
class _Counted:
    """A drone's setpoint counts and altitude."""

    drone: Drone
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(COUNTS, 0))
    altitude: float = 0.0
    #: whether a setpoint of this drone's executor was accepted since the (re)start
    heard: bool = False


class ContinuousMode:
    """The continuous simulation's protocol over a run (module docstring).

    ``cells``: each location's map cell; ``policy``: the target policy's name (for the
    status); ``duration``: simulated seconds until the run ends (0: never);
    ``tick_seconds``: the simulated seconds a :meth:`tick` runs.
    """

    def __init__(
        self,
        run: ContinuousRun,
        drones: Sequence[Drone],
        cells: Sequence[int],
        *,
        policy: str,
        duration: float,
        tick_seconds: float,
    ) -> None:
        self.run = run
        self.drones = [_Counted(d) for d in drones]
        self.cells = list(cells)
        self.policy = policy
        self.duration = duration
        self.tick_seconds = tick_seconds
        self.resets = 0
        self.sightings = 0
        self.seen: int | None = None
        self.done = False
        self.warning = ""
        self._status_at = -math.inf
        #: simulated time the run started (its executors were there); None: waiting
        self.started_at: float | None = None
        run.waiting = True

    @property
    def waiting(self) -> bool:
        """Whether the run still waits for its executors' first setpoints."""
        return self.started_at is None

    def tick(self) -> Tick | None:
        """Run one tick; what it produced (None once the run has ended)."""
        if self.done:
            return None
        run = self.run
        sample = run.advance(self.tick_seconds)
        poses = tuple(
            Pose(i, t, x, y, self.drones[i].altitude, yaw) for i, t, x, y, yaw in sample.poses
        )
        sightings = tuple(Sighting(*s) for s in sample.sightings)
        frames = tuple(Frame(*f) for f in sample.frames)
        if sightings:
            self.sightings += len(sightings)
            self.seen = run.target_at
        when, target, tx, ty = sample.truth
        truth = Truth(when, self.cells[run.place[target]], tx, ty)
        status = None
        if run.time - self._status_at >= 1.0 / STATUS_RATE_HZ:
            self._status_at = run.time
            status = self.status()
        ended = None
        began = self.started_at
        if self.duration and began is not None and run.time - began >= self.duration - 1e-9:
            self.done = True
            since = f" (the executors came at {began:.1f} s)" if began else ""
            ended = Ended(
                f"finished after {run.time - began:.1f} simulated seconds{since}", self.status()
            )
        return Tick(run.time, poses, sightings, truth, status, ended, frames)

    def foreign(self, drone: int = 0, publishers: Sequence[str] = ()) -> str:
        """A setpoint while a node other than ``drone``'s executor publishes: refused.

        ``publishers``: the strangers, named in the refusal. Returns the refusal.
        """
        who = f" ({', '.join(publishers)})" if publishers else ""
        return self._refuse(
            drone, "foreign", f"setpoint refused: a publisher other than the executor{who}"
        )

    def malformed(self, why: str, drone: int = 0) -> str:
        """A setpoint message that breaks the conventions (``why``): refused; the refusal."""
        return self._refuse(drone, "malformed", f"malformed setpoint: {why}")

    def setpoint(self, x: float, y: float, z: float, cell: int, drone: int = 0) -> str:
        """``drone``'s setpoint at ``(x, y, z)`` in map cell ``cell``: its goal from now on.

        Returns the refusal ('' when taken): a cell outside the drone's area is refused.
        """
        counted = self.drones[drone]
        area = counted.drone.area
        if area is not None and cell not in area:
            return self._refuse(
                drone, "illegal", f"setpoint refused: cell {cell} is outside the drone's area"
            )
        counted.counts["goals"] += 1
        counted.altitude = z if math.isfinite(z) else 0.0
        self.run.set_goal(x, y, drone)
        counted.heard = True
        if self.started_at is None and all(c.heard for c in self.drones):
            self.started_at = self.run.time  # every executor is there: the target goes
            self.run.release()
        return ""

    def _refuse(self, drone: int, kind: str, why: str) -> str:
        counted = self.drones[drone]
        counted.counts[kind] += 1
        name = counted.drone.name
        self.warning = f"{name}: {why}" if name else why
        return self.warning

    def reset(self) -> None:
        """Back to the initial state, simulated time 0 (a run that ended starts again)."""
        self.resets += 1
        self.run.reset()
        self.done = False
        self._status_at = -math.inf
        self.started_at = None
        self.run.waiting = True
        for c in self.drones:
            c.heard = False

    def status(self) -> Status:
        """The status now; the refusal it reports is not reported again."""
        run, cells = self.run, self.cells
        drones = tuple(
            DroneStatus(
                c.drone.name,
                cells[flying.at],
                *flying.position,
                dict(c.counts),
                c.drone.area is not None,
                det.counts(),
            )
            for c, flying, det in zip(self.drones, run.drones, run.detectors, strict=True)
        )
        out = Status(
            run.time,
            cells[run.place[run.target_at]],
            run.target,
            None if self.seen is None else cells[run.place[self.seen]],
            self.policy,
            self.sightings,
            self.resets,
            self.done,
            drones,
            self.warning,
            self.waiting,
            run.game.misses_of(run.target_at),
            self.started_at,
        )
        self.warning = ""
        return out

    def faults(self) -> dict[str, int]:
        """Each drone's refused setpoints by kind, named as in the status."""
        out: dict[str, int] = {}
        for c in self.drones:
            on = f":{c.drone.name}" if c.drone.name else ""
            for kind in ("malformed", "foreign", "illegal"):
                if kind != "illegal" or c.drone.area is not None:
                    out[f"{kind}_waypoints{on}"] = c.counts[kind]
        return out
