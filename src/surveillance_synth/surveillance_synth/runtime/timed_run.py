"""A strategy run on a robot's clock (ROS-free): the executor's ``clock:=time``.

:class:`TimedRun` takes what a robot's interfaces say, already read off their messages
(a pose's frame and plane position, a detection's and its stamp, a peer's sighting, a
clock tick), and returns what to publish: each decision's
:class:`~surveillance_synth.runtime.strategy_run.Output` with the goal to fly to (a
cell and a heading). :class:`~surveillance_synth.runtime.timed_steps.TimedSteps` makes
the game's steps from arrivals and the detector's silences, :class:`~surveillance_synth.
runtime.timed_steps.CellTracker` puts the pose in a cell; the decisions, their status
and the way back are the :class:`~surveillance_synth.runtime.strategy_run.StrategyRun`'s.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from surveillance_msgs_py.grid import MessageError
from surveillance_msgs_py.robot import heading
from surveillance_synth.formats.errors import InputError
from surveillance_synth.runtime.decision import Output
from surveillance_synth.runtime.live_status import PoseStream, live_status
from surveillance_synth.runtime.region_execution import PeerSightings
from surveillance_synth.runtime.status import Fault, Status, Waiting, split_counts
from surveillance_synth.runtime.strategy_run import StrategyRun
from surveillance_synth.runtime.timed_steps import (
    NOT_ERRORS,
    CellTracker,
    Detector,
    TimeAssumption,
    TimedDecision,
    TimedSteps,
    confirmation_needs,
    time_needs,
)

log = logging.getLogger(__name__)

#: Counts that are no input error: what a robot in flight does too.
INFO = NOT_ERRORS | {
    "pose_over_obstacle",
    "pose_outside_area",
    "detection_outside_region",
    # a pose superseded by a newer one, or one of a publisher the graph names a moment
    # later, loses nothing (the next comes within the pose period); a peer's sighting
    # only narrows the belief
    "unknown_publisher_pose",
    "flood_pose",
    "unknown_publisher_peer_detection",
    "flood_peer_detection",
    # said at once and waited for from then on: a busy machine's too
    "detector_latency_above_timeout",
}
#: Seconds "not seen" waits beyond the detector's measured latency.
TICK = 0.02
#: Seconds a refusal is said in the status after it happened.
REFUSAL_SAID = 5.0


@dataclass(frozen=True)
class TimedConfig:
    """The on-time settings of a run (the node's ``clock:=time`` parameters, validated)."""

    detection_timeout: float = 0.5
    settle_seconds: float = 1.0
    arrive_radius: float = 0.0
    target_max_speed: float = 0.0
    #: the goals' fixed heading (None: along the move)
    fixed_yaw: float | None = None
    #: whether the run starts at the game's initial state (else it joins one under way)
    start_known: bool = True
    #: the detector: silent or frames, its timeouts, frames a sighting needs
    detector: Detector = dataclasses.field(default_factory=Detector)
    #: seconds a detection's stamp may be off the node's clock before it is refused
    max_clock_offset: float = 1.0
    #: seconds without a pose that make the pose stream silent (``pose_silent``)
    pose_timeout: float = 0.5
    #: the setpoint stream while the pose is silent (:data:`STALE_POSE_ACTIONS`)
    stale_pose_action: str = "hold"
    #: ``hold_then_stop``: seconds of holding before the stream stops
    stale_pose_hold: float = 2.0


@dataclass(frozen=True)
class Position:
    """A point a message gives: its frame and plane position (metres; altitude aside)."""

    frame: str
    x: float
    y: float


@dataclass(frozen=True)
class Goal:
    """Where a decision sends the agent on time: a map cell and a heading (radians)."""

    cell: int
    yaw: float


@dataclass(frozen=True)
class TimedOutput:
    """A decision on time: what it publishes, and the goal to fly to."""

    output: Output
    goal: Goal


class TimedRun:
    """Timed evidence in, decisions and goals out (module docstring).

    ``warn`` takes each refusal's line (the node logs it, throttled); ``strangers`` names
    the publishers on the inputs that are not the expected sources (the ROS graph's).
    """

    def __init__(
        self,
        run: StrategyRun,
        config: TimedConfig,
        warn: Callable[[str], None] = log.warning,
        strangers: Callable[[], Sequence[str]] = tuple,
    ) -> None:
        why = time_needs(run.executor.game)
        if why:
            raise InputError(f"clock: time: {why}")
        why = confirmation_needs(config.detector.confirm, run.executor.game)
        if why:
            raise InputError(why)
        self.run = run
        self.config = config
        self.warn = warn
        self.strangers = strangers
        self.steps = TimedSteps(
            run.executor,
            TimeAssumption(),  # its cell size comes with the geometry
            dataclasses.replace(config.detector, timeout=config.detection_timeout),
            start_known=config.start_known,
            settle=config.settle_seconds,
        )
        self.tracker: CellTracker | None = None
        self.counts: Counter[str] = Counter()
        self.yaw = config.fixed_yaw or 0.0
        self.poses = self.detections = self.frames = 0
        self.refusing = ""
        self._refused_at = -math.inf
        self.latencies: list[float] = []
        #: the detector's latency: the largest measured (now - stamp), seconds
        self.detector_latency = 0.0
        self.pose_stream = PoseStream(
            config.pose_timeout,
            config.stale_pose_action,
            config.stale_pose_hold,
            run.executor,
            warn,
        )
        self.last: TimedOutput | None = None

    # -- geometry --------------------------------------------------------------------
    def _ready(self) -> bool:
        """Whether the geometry is known (a world, or the map); sets up the tracker."""
        g = self.run.geometry
        if g is None:
            return False
        if self.tracker is None:
            radius = self.config.arrive_radius or g.cell_size / 4
            self.tracker = CellTracker(self._locate, self._centre, radius)
            speed = self.run.target_speed_cells or self._target_reach()
            self.steps.assumption = TimeAssumption(g.cell_size, speed, self.config.target_max_speed)
        return True

    def _target_reach(self) -> int:
        """The target's cells a step read off its moves (grid distance; without a world).

        The grid distance is at most the path distance the world's speed counts, so the
        steps this allows are never longer than the world's would.
        """
        g = self.run.geometry
        assert g is not None
        cells, reach = self.run.cells, 1
        for t, moves in enumerate(self.run.executor.game.target_moves[: len(cells)]):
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
        g = self.run.geometry
        assert g is not None
        table = self.run.location if target else self.run.agent_location
        try:
            return table.get(g.cell_at(x, y))
        except MessageError:
            return None

    def _centre(self, loc: int) -> tuple[float, float]:
        g = self.run.geometry
        assert g is not None
        return g.centre(self.run.agent_cells[loc])

    def _on_free_cell(self, x: float, y: float) -> bool:
        g = self.run.geometry
        assert g is not None
        try:
            return g.cell_at(x, y) not in self.run.obstacles
        except MessageError:
            return False

    # -- input ---------------------------------------------------------------------
    def refuse(self, key: str, why: str, now: float | None = None) -> None:
        """Count a refused input (``key``) and say ``why`` (in the status for a while)."""
        self.counts[key] += 1
        self.refusing = why
        self._refused_at = time.monotonic() if now is None else now
        self.warn(why)

    def dropped(self, what: str, stranger: int, unknown: int, flood: int) -> None:
        """Messages of input ``what`` dropped before they were read: counted.

        A stranger's are no evidence. A detection of a publisher not yet known, or one
        of a flood, may have been the detector's: the step it falls in tells nothing.
        """
        if stranger:
            self.counts[f"stranger_{what}"] += stranger
        if unknown:
            self.counts[f"unknown_publisher_{what}"] += unknown
        if flood:
            self.counts[f"flood_{what}"] += flood
        if (unknown or flood) and what == "detection":
            self.steps.taint(Fault.DETECTIONS_DROPPED.value)

    def ungated(self, why: str) -> None:
        """Messages cannot be told apart by publisher here: strangers are only named."""
        self.counts["inputs_not_gated"] += 1
        self.warn(f"inputs not gated by publisher ({why}): strangers are named, not dropped")

    def _in_frame(self, frame: str, what: str) -> bool:
        expected = self.run.geometry.frame if self.run.geometry is not None else ""
        if frame != expected:
            self.refuse(
                f"{what}_wrong_frame",
                f"{what} in frame '{frame}' refused: expected '{expected}' "
                "(remap, or set frame_id)",
            )
            return False
        return True

    def pose(self, now: float, at: Position) -> list[TimedOutput]:
        """The agent's pose at ``now``: the decisions due."""
        if not self._ready():
            self.counts["before_map"] += 1
            return []
        if not self._in_frame(at.frame, "pose"):
            return []
        x, y = at.x, at.y
        self.poses += 1
        self.pose_stream.heard(now)
        assert self.tracker is not None and self.run.geometry is not None
        try:
            self.run.geometry.cell_at(x, y, "pose")
        except MessageError as exc:
            self.refuse("pose_off_grid", str(exc))
            return []
        if self._locate(x, y) is None:  # between cells, in flight (or out of its area)
            outside = self.run.region and self._on_free_cell(x, y)
            self.counts["pose_outside_area" if outside else "pose_over_obstacle"] += 1
        start = time.perf_counter()
        self.run.take_way_back()
        return self._act(self.steps.pose(now, self.tracker.update(x, y)), start, now)

    def detection(self, now: float, at: Position, stamp: float) -> list[TimedOutput]:
        """A detection of the target ``at`` a point, observed at ``stamp``: the decisions due."""
        loc = self._sighting(now, at, stamp)
        if loc is None:
            return []
        start = time.perf_counter()
        self.run.take_way_back()
        return self._act(self.steps.detection(stamp, loc, now), start, now)

    def frame(
        self, now: float, seen: Sequence[Position], stamp: float, frame: str
    ) -> list[TimedOutput]:
        """A frame detector's frame (``pose_array``) observed at ``stamp``: empty, or sightings.

        An empty frame is evidence: the target is nowhere in view.
        """
        if not self._ready():
            self.counts["before_map"] += 1
            return []
        if not self._in_frame(frame, "detection"):
            return []
        self.frames += 1
        if not self._on_clock(now, stamp, None):
            self.steps.last_frame = now
            return []
        locations = []
        for at in seen:
            loc = self._sighting(now, at, stamp)
            if loc is None:
                continue
            locations.append(loc)
        start = time.perf_counter()
        self.run.take_way_back()
        return self._act(self.steps.frame(now, stamp, locations), start, now)

    def _sighting(self, now: float, at: Position, stamp: float) -> int | None:
        """The target location of a sighting that may be used (None: counted, kept out)."""
        if not self._ready():
            self.counts["before_map"] += 1
            return None
        if not self._in_frame(at.frame, "detection"):
            return None
        x, y = at.x, at.y
        self.detections += 1
        loc = self._locate(x, y, target=True)
        if loc is None and self.run.region and self._on_free_cell(x, y):
            # outside its region: in the region's game the target is at 'out', unseen
            self.counts["detection_outside_region"] += 1
            return None
        if loc is None:
            self.refuse("detection_off_free_cells", f"detection ({x:g}, {y:g}) is on no free cell")
            return None
        if not self._on_clock(now, stamp, loc):
            return None
        return loc

    def _on_clock(self, now: float, stamp: float, loc: int | None) -> bool:
        """Whether a detection's stamp is on the clock; measures the detector's latency.

        Off by more than ``max_clock_offset``: refused, and the step it falls in tells
        nothing (a stamp in the past is checked against the windows it may be of). A
        latency above ``detection_timeout`` is said at once, and "not seen" then waits
        for it (a silent detector's later word would show the step wrong).
        """
        late = now - stamp
        if not abs(late) <= self.config.max_clock_offset:
            why = (
                f"detection stamped {late:+.3f} s off the clock (max_clock_offset "
                f"{self.config.max_clock_offset:g} s): refused, its step tells nothing"
            )
            self.refuse("detection_off_clock", why, now)
            self.steps.off_clock(stamp, loc if late > 0 else None)
            return False
        if late > self.detector_latency:
            self.detector_latency = late
            if late > self.steps.timeout:
                self.warn(
                    f"detector latency {late:.3f} s exceeds detection_timeout "
                    f"{self.steps.timeout:g} s: 'not seen' now waits {late + TICK:.3f} s"
                )
                self.counts["detector_latency_above_timeout"] += 1
                self.steps.timeout = late + TICK
        return True

    def tick(self, now: float) -> list[TimedOutput]:
        """The clock: a window with no detection for ``detection_timeout`` decides "not seen".

        It also watches the pose stream: silent for ``pose_timeout``, ``pose_silent``.
        """
        if not self._ready():
            return []
        self.pose_stream.watch(now)
        self.run.take_way_back()
        return self._act(self.steps.tick(now), time.perf_counter(), now)

    def streaming(self, now: float) -> bool:
        """Whether the setpoint stream goes on now (``stale_pose_action``)."""
        return self.pose_stream.streaming(now)

    def live(self, now: float) -> Status | None:
        """The last decision's status as it stands now (between decisions; None before one).

        :func:`~surveillance_synth.runtime.live_status.live_status`: the guarantee is
        withdrawn at once, and said why, when the time assumption lapses, a stream falls
        silent, or evidence since showed the belief wrong.
        """
        if self.last is None:
            return None
        self.pose_stream.watch(now)
        steps = self.steps
        detector_silent = steps.detector.frames and (
            steps.last_frame is None or now - steps.last_frame > steps.detector.silent_after
        )
        return live_status(
            self.last.output.status,
            now,
            self.run.executor,
            step_seconds=steps.assumption.step_seconds,
            pose_silent=self.pose_stream.silent_since is not None,
            detector_silent=detector_silent,
        )

    def listen_to_peers(self, peers: int) -> PeerSightings:
        """Take ``peers`` other drones' sightings as evidence (:class:`PeerSightings`).

        A sighting narrows the belief by the target's reach since, which needs the
        target's top speed.
        """
        if self.config.target_max_speed <= 0:
            raise InputError(
                "peers: on time a peer's sighting needs the target's top speed "
                "(target_max_speed > 0)"
            )
        run = self.run
        run.sightings = PeerSightings(run.executor, run.layout, self._target_steps, peers)
        return run.sightings

    def _target_steps(self, seconds: float) -> int:
        """The time assumption's (set once the geometry is known)."""
        return self.steps.assumption.target_steps(seconds)

    def peer_detection(self, peer: int, now: float, at: Position, stamp: float) -> None:
        """Peer ``peer``'s detection of the target ``at`` a point, observed at ``stamp``."""
        if not self._ready():
            self.counts["before_map"] += 1
            return
        if not self._in_frame(at.frame, "peer_detection"):
            return
        x, y = at.x, at.y
        sightings, g = self.run.sightings, self.run.geometry
        assert sightings is not None and g is not None
        if not self._on_free_cell(x, y):
            why = f"a peer's detection ({x:g}, {y:g}) is on no free cell"
            self.refuse("peer_detection_off_free_cells", why)
            return
        if not abs(now - stamp) <= self.config.max_clock_offset:
            self.counts["peer_detection_stamp_off_clock"] += 1
            return
        sightings.sighting(peer, stamp, g.cell_at(x, y))

    # -- output ---------------------------------------------------------------------
    def _act(self, decisions: list[TimedDecision], start: float, now: float) -> list[TimedOutput]:
        outputs = []
        run, g = self.run, self.run.geometry
        assert g is not None
        for timed in decisions:
            d = timed.decision
            if run.sightings is not None and timed is decisions[-1]:
                # the peers' latest sightings narrow the belief before it goes out
                run.sightings.decided(timed.since, timed.at)
                d.exact = run.executor.exact
                if run.sightings.conflicts:  # this decision's belief may be the wrong one
                    run.sightings.conflicts = 0
                    d.faults.append(Fault.PEER_CONFLICT.value)
            cells = run.agent_cells
            yaw = self.config.fixed_yaw
            self.yaw = heading(g, cells[d.agent], cells[d.waypoint], yaw, self.yaw)
            latency = time.perf_counter() - start
            self.latencies.append(latency)
            output = run.output(
                d,
                decide_s=latency,
                evidence_s=latency,
                strangers=self.strangers(),
                timed=timed.figures(),
                refusing=self.refusing_now(),
                counts=(self.counts + self.steps.counts, INFO),
            )
            outputs.append(TimedOutput(output, Goal(cells[d.waypoint], self.yaw)))
        if outputs:
            self.last = outputs[-1]
        return outputs

    def refused_counts(self) -> dict[str, int]:
        """The input refused on time so far (kind: number, nonzero only)."""
        _, refused = split_counts(self.counts + self.steps.counts, INFO)
        return {f"input:{k}": n for k, n in refused.items() if n}

    def refusing_now(self, now: float | None = None) -> str:
        """What input was refused in the last :data:`REFUSAL_SAID` s ('' when none)."""
        since = (time.monotonic() if now is None else now) - self._refused_at
        return self.refusing if since < REFUSAL_SAID else ""

    def waiting(self, now: float, map_topic: str, pose_topic: str) -> Waiting | None:
        """Until the first decision: what the executor waits for (None once deciding)."""
        if self.steps.last is not None:
            return None
        if self.run.geometry is None:
            waiting = f"the map on {map_topic} (or the parameter 'world')"
        elif self.poses == 0:
            waiting = f"a pose ({pose_topic})"
        else:
            waiting = self.steps.waiting_for(now)
        info, refused = split_counts(self.counts + self.steps.counts, INFO)
        message = "; ".join(m for m in (f"waiting for {waiting}", self.refusing_now()) if m)
        return Waiting(waiting, self.poses, self.detections, info, refused, message)
