"""Stand-ins for a drone's faulty interfaces, in the test process, and the soundness check.

The simulator's detector and pose stream are remapped to ``raw/...`` and these proxies,
on the test's probe node, pass them on to the executor as a faulty drone would: a
detector whose clock is off, whose messages are held back, that sends a frame each
time it looks (``PoseArray``, empty when it sees nothing) or that dies; a pose stream
that stops for a while. Time is the simulator's (``/clock``), as the executor's is.

:func:`unsound_claims` is what every such test asserts on: each status that claims the
guarantee, a decision's or a live one between decisions, has the true target inside the
decision's exact belief at the instants its observation is of.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, Pose, PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rosgraph_msgs.msg import Clock

from ros_harness import TopicProbe, truth_during
from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import belief_grid_cells
from surveillance_msgs_py.grid import GridGeometry, stamp_step
from surveillance_msgs_py.robot import seconds_stamp, stamp_seconds
from surveillance_msgs_py.status import from_status

#: Where the simulator's detector and pose go when a proxy stands between.
RAW_DETECTION = "raw/detection"
RAW_POSE = "raw/pose"
#: The simulator's detector's period (its samples are at multiples of it, simulated
#: seconds), and how long after a sample its frame goes out (the simulator's detection
#: comes 0.05 s after its sample; the rest is room for a busy test process).
FRAME_PERIOD = 0.1
FRAME_LAG = 0.5


@dataclass
class DetectorFault:
    """How the proxy's detector is wrong: clock ``offset``, messages held back ``delay``
    seconds, ``frames`` (a ``PoseArray`` each period), dead from ``dies_at`` on."""

    offset: float = 0.0
    delay: float = 0.0
    frames: bool = False
    dies_at: float | None = None


@dataclass
class DetectorProxy:
    """The simulator's detector passed on with a :class:`DetectorFault`."""

    probe: TopicProbe
    fault: DetectorFault
    sent: int = 0
    #: the simulated time of the first message sent (None: none yet)
    first_sent: float | None = None
    #: frames made with the target in them
    sightings: int = 0
    _queue: deque[tuple[float, Any]] = field(default_factory=deque)
    #: the simulator's recent sightings (frames are made of them)
    _seen: deque[PointStamped] = field(default_factory=lambda: deque(maxlen=16))
    #: the index of the next sample to send a frame of (None: none yet)
    _next_frame: int | None = None

    def __post_init__(self) -> None:
        kind = PoseArray if self.fault.frames else PointStamped
        self.out = self.probe.publisher(topics.DETECTION, kind, qos.STEP)
        self.probe.node.create_subscription(PointStamped, RAW_DETECTION, self._raw, qos.STEP)
        self.probe.node.create_subscription(Clock, topics.CLOCK, self._clock, qos.STEP)

    def _raw(self, msg: PointStamped) -> None:
        if self.fault.frames:
            self._seen.append(msg)
        else:
            self._queue.append((stamp_seconds(msg.header.stamp) + self.fault.delay, msg))

    def _clock(self, msg: Clock) -> None:
        now = stamp_seconds(msg.clock)
        if self.fault.dies_at is not None and now >= self.fault.dies_at:
            return
        if self.fault.frames:
            self._frames(now)
        while self._queue and self._queue[0][0] <= now:
            _, out = self._queue.popleft()
            out.header.stamp = seconds_stamp(stamp_seconds(out.header.stamp) + self.fault.offset)
            self.out.publish(out)
            self.sent += 1
            if self.first_sent is None:
                self.first_sent = now

    def _frames(self, now: float) -> None:
        """A frame at each of the simulator's detector samples (every :data:`FRAME_PERIOD`
        from 0), stamped with it: the target where that sample saw it, or nothing (an
        empty frame). Sent :data:`FRAME_LAG` after the sample (plus the fault's delay),
        once the simulator's own detection of it has surely come."""
        if self._next_frame is None:
            self._next_frame = math.ceil(now / FRAME_PERIOD)
        while self._next_frame * FRAME_PERIOD + FRAME_LAG <= now:
            at = self._next_frame * FRAME_PERIOD
            self._next_frame += 1
            frame = PoseArray()
            frame.header.frame_id = "map"
            frame.header.stamp = seconds_stamp(at)
            for seen in self._seen:
                if abs(stamp_seconds(seen.header.stamp) - at) < FRAME_PERIOD / 4:
                    pose = Pose()
                    pose.position.x, pose.position.y = seen.point.x, seen.point.y
                    frame.poses.append(pose)
                    self.sightings += 1
                    break
            self._queue.append((now + self.fault.delay, frame))


@dataclass
class PoseProxy:
    """The simulator's pose stream passed on, but for ``cut`` (from, to) seconds."""

    probe: TopicProbe
    cut: tuple[float, float]
    passed: int = 0
    _now: float = 0.0

    def __post_init__(self) -> None:
        self.out = self.probe.publisher(topics.AGENT_POSE, PoseStamped, qos.STEP)
        self.probe.node.create_subscription(PoseStamped, RAW_POSE, self._raw, qos.STEP)
        self.probe.node.create_subscription(Clock, topics.CLOCK, self._clock, qos.STEP)

    def _clock(self, msg: Clock) -> None:
        self._now = stamp_seconds(msg.clock)

    def _raw(self, msg: PoseStamped) -> None:
        if not self.cut[0] <= self._now < self.cut[1]:
            self.out.publish(msg)
            self.passed += 1


@dataclass
class Claims:
    """What the executor said: its decisions (status, belief), live statuses, the truth."""

    statuses: list[DiagnosticStatus]
    beliefs: list[OccupancyGrid]
    live: list[DiagnosticStatus]
    truth: list[PoseStamped]

    @classmethod
    def heard_by(cls, probe: TopicProbe) -> Claims:
        """Subscribe ``probe`` to the executor's and the simulator's topics."""
        return cls(
            probe.subscribe(topics.EXECUTOR_STATUS, DiagnosticStatus, qos.STEP),
            probe.subscribe(topics.BELIEF_EXACT, OccupancyGrid, qos.STEP),
            probe.subscribe(topics.EXECUTOR_LIVE, DiagnosticStatus, qos.STEP),
            probe.subscribe(topics.TARGET_TRUTH, PoseStamped, qos.STEP),
        )

    def decisions(self) -> list[dict[str, str]]:
        """Each decision's status values, in order."""
        return [from_status(s) for s in self.statuses]

    def last(self) -> dict[str, str]:
        """The latest status values, a decision's or a live one (by its time)."""
        return from_status((self.live or self.statuses)[-1])


def unsound_claims(claims: Claims, g: GridGeometry) -> tuple[list[str], int]:
    """Statuses that claim the guarantee with the truth outside the belief, and how many
    claims could be checked (the truth heard spans their window).

    A decision's status and belief are paired by step (the belief's ``map_load_time``,
    with a size check); a live status claims the guarantee for the belief of the decision
    it repeats (its step).
    """
    during = truth_during(claims.truth, g)
    decided: dict[str, tuple[dict[str, str], frozenset[int]]] = {}
    drawn = {str(stamp_step(b.info.map_load_time)): belief_grid_cells(b) for b in claims.beliefs}
    for status in claims.statuses:
        v = from_status(status)
        cells = drawn.get(v["step"])
        if cells is None:
            continue  # its belief not heard (yet): nothing to check it against
        assert len(cells) == int(v["exact_size"]), (v["step"], len(cells), v["exact_size"])
        decided[v["step"]] = (v, cells)
    claimed = [(v["step"], "decision") for v, _ in decided.values() if v["guarantee"] == "True"]
    for s in claims.live:
        v = from_status(s)
        if v["guarantee"] == "True" and v["step"] in decided:
            claimed.append((v["step"], "live"))
    bad, checked = [], 0
    for step, kind in claimed:
        v, cells = decided[step]
        here = during(float(v["observed_since"]), float(v["observed_at"]))
        if here is None or step == "0":
            continue
        checked += 1
        if not here & cells:
            bad.append(
                f"{kind} status of step {step}: truth {sorted(here)}, belief {sorted(cells)}"
            )
    return bad, checked
