"""The game's steps from a robot's timed evidence (ROS-free): the executor's ``clock:=time``.

The belief-set game of Section II-B moves in steps: the agent moves, the target moves
(one move of ``target.moves`` per step), the agent observes. A robot has no steps: a
pose stream, a detector that speaks only when it sees the target, a flight controller
that takes its time. This module makes the steps from them:

- **In a cell** (:class:`CellTracker`): the agent is in a cell once within
  ``arrive_radius`` of its centre, and stays in it until it is within the radius of
  another (a drone hovering on an edge does not flicker). Altitude plays no part.
- **A step is an arrival** (:class:`TimedSteps`). The step ends when the agent reaches a
  cell (the one it was sent to, or another: a fault the executor counts, and the
  belief goes on from where it really is); a waypoint that keeps it where it is ends
  the step at once. From that instant the detector's word is collected while the agent
  is in the cell: the first detection, stamped at or after the arrival, of a cell the
  game says it sees from there decides the step ("seen there"); no such detection for
  ``detection_timeout`` seconds decides it "not seen". A detection of a cell out of the
  agent's view, or of one the target cannot have reached, is counted and kept out of
  the belief.
- **The time assumption** (:class:`TimeAssumption`). The game lets the target make one
  of its moves (``target.speed`` cells) per step. A target no faster than
  ``target_max_speed`` m/s crosses at most ``ceil(v·dt / cell)`` cells in the ``dt``
  seconds between two observations, so ``ceil(cells / speed)`` moves: when that is more
  than one the step was too slow for the game (``step_too_slow``), the exact belief is
  widened by that many moves, and the executor recovers from there instead of claiming
  the guarantee.

Times are seconds on one clock (the node's, sim or wall); a detection carries the stamp
of its observation (a detector's latency is then no error, as long as
``detection_timeout`` exceeds it).

What a detector says, and what it may get wrong (:class:`Detector`):

- **Silent detectors** (``point``, ``pose``) speak only when they see the target, so
  silence for ``detection_timeout`` is read as "not seen": sound only while the
  detector is alive and its latency is below the timeout.
- **Frame detectors** (``pose_array``) send a frame each time they look, empty when
  they see nothing: "not seen" is an empty frame stamped after the arrival, and a
  window without any frame for ``detector_timeout`` tells nothing (``detector_silent``:
  the belief grows by the target's moves, the view is not ruled out).
- **Confirmation** (``confirm_frames`` n): a sighting counts once n detections of one
  cell came in the window; fewer is no sighting, a miss the world's ``sensor.misses``
  must allow (a false detection that n frames filter out costs no assumption).
- **Late detections**: a detection stamped inside a window already decided "not seen",
  where the game says the agent saw its cell, shows that decision was wrong
  (``detection_late``): the belief is repaired with the target's reach since, and the
  executor recovers from there. A window in which a detection came stamped off the
  clock tells nothing (``detection_off_clock``).
"""

from __future__ import annotations

import logging
import math
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass

from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.misses import misses_of_game
from surveillance_synth.runtime.decision import Decision
from surveillance_synth.runtime.execution import Executor
from surveillance_synth.runtime.status import Fault, TimedFigures

log = logging.getLogger(__name__)

#: Counts of :attr:`TimedSteps.counts` that a healthy run has too (the rest are input
#: errors: the detector's or the clock's word that could not be used).
NOT_ERRORS = frozenset({"detection_while_moving", "left_before_deciding", "unconfirmed"})
#: Windows kept to check a late detection against.
KEPT_WINDOWS = 64


@dataclass(frozen=True)
class Detector:
    """What the detector is (module docstring): its kind, timeouts and confirmation.

    ``frames``: it sends a frame each time it looks (``pose_array``), else it speaks
    only when it sees the target; ``timeout``: seconds of silence after an arrival that
    mean "not seen" (silent detectors); ``silent_after``: seconds without a frame that
    make a window tell nothing (frame detectors); ``confirm``: detections of one cell
    a sighting needs.
    """

    frames: bool = False
    timeout: float = 0.5
    silent_after: float = 1.0
    confirm: int = 1


def confirmation_needs(confirm: int, game: SurveillanceGame) -> str:
    """Why ``confirm`` frames a sighting cannot be run on ``game`` ('' when they can).

    A target in view from a window's start may be confirmed only in the next window
    (its first frames came late in this one): one miss, which the world's
    ``sensor.misses`` must allow.
    """
    allowed = misses_of_game(game)
    if confirm > 1 and allowed < 1:
        return (
            f"confirm_frames: {confirm} frames a sighting may leave one unconfirmed for a "
            f"step, a miss the strategy's world does not allow (sensor.misses: {allowed}); "
            "synthesize with sensor: {misses: 1} or more"
        )
    return ""


@dataclass(frozen=True)
class Window:
    """A decided window: when, from where, and whether it said "not seen"."""

    start: float
    end: float
    agent: int
    unseen: bool


@dataclass(frozen=True)
class TimeAssumption:
    """How long a game step may take, in seconds, for a target of known top speed.

    ``target_speed`` is the game's (cells a step), ``target_max_speed`` the target's in
    m/s (0: not known, nothing is monitored), ``cell_size`` metres a cell.
    """

    cell_size: float = 1.0
    target_speed: int = 1
    target_max_speed: float = 0.0

    @property
    def step_seconds(self) -> float:
        """The longest step the game's assumption allows (infinite when not monitored)."""
        if self.target_max_speed <= 0:
            return math.inf
        return self.target_speed * self.cell_size / self.target_max_speed

    def target_steps(self, seconds: float) -> int:
        """The target's game moves that fit in ``seconds`` (at least one)."""
        if self.target_max_speed <= 0 or seconds <= 0:
            return 1
        cells = math.ceil(seconds * self.target_max_speed / self.cell_size - 1e-9)
        return max(1, math.ceil(cells / self.target_speed))


class CellTracker:
    """The agent's cell from its positions, with hysteresis (module docstring).

    ``locate`` gives the game location whose cell contains a point (None: off the grid,
    or an obstacle); ``centre`` the centre of a location's cell.
    """

    def __init__(
        self,
        locate: Callable[[float, float], int | None],
        centre: Callable[[int], tuple[float, float]],
        radius: float,
    ) -> None:
        self.locate = locate
        self.centre = centre
        self.radius = radius
        self.location: int | None = None

    def update(self, x: float, y: float) -> int | None:
        """The agent's location after a position ``(x, y)`` (None until it reaches one)."""
        loc = self.locate(x, y)
        if loc is not None and loc != self.location:
            cx, cy = self.centre(loc)
            if math.hypot(x - cx, y - cy) <= self.radius:
                self.location = loc
        return self.location


@dataclass
class TimedDecision:
    """A decision of the executor on timed evidence, with the time assumption's figures.

    The observation is of an instant between ``since`` and ``at`` (a sighting's stamp;
    for "not seen", some detector sample after the arrival). ``seconds`` since the
    earliest instant the previous observation can be of, ``target_steps`` the target's game moves
    it allows, ``assumed`` the exact belief's size had the step kept the game's
    assumption (one move), ``allowed`` its size with the moves time allows (the belief
    the executor keeps), ``margin`` how much longer the step could have taken before
    the assumption lapsed (negative: it did).
    """

    decision: Decision
    since: float
    at: float
    seconds: float
    target_steps: int
    assumed: int
    allowed: int
    margin: float

    def figures(self) -> TimedFigures:
        """The status's figures of this decision (:class:`TimedFigures`)."""
        d = self.decision
        return TimedFigures(
            observed_since=self.since,
            observed_at=self.at,
            step_seconds=self.seconds,
            time_margin_s=None if math.isinf(self.margin) else self.margin,
            target_steps=self.target_steps,
            belief_assumed=self.assumed,
            belief_allowed=self.allowed,
            flying="strategy" if d.node is not None else (d.recovery or "hold"),
        )


def time_needs(game: SurveillanceGame) -> str:
    """Why a game cannot be run on time ('' when it can).

    Between two observations of a robot the target may not have left its cell (steps
    are as short as the robot makes them), so the game's target must be allowed to
    stay (``target.may_stay: true``): a strategy for a target that moves every step
    guarantees nothing against one that waits.
    """
    moves, cell = game.target_moves, game.cell_of
    entered = {game.target_initial}.union(*moves)  # where the target can be
    # (a world whose detector misses stays in its cell by a move to another count)
    stuck = sorted(t for t in entered if all(cell(m) != cell(t) for m in moves[t]))
    if stuck:
        return (
            f"the game's target must move every step (location {stuck[0]} has no stay): "
            "on time it may wait between two observations; synthesize with "
            "target.may_stay: true"
        )
    return ""


class TimedSteps:
    """Poses, detections and a clock in; the executor's decisions out (module docstring).

    ``start_known``: the first arrival is the game's initial state (the target at its
    initial location, step 0); otherwise the executor joins a run under way and the
    target may be anywhere. ``settle``: seconds the agent must stay in a cell it was
    not sent to before that counts as its arrival (a fault), so the cells a move of
    several cells flies through do not end the step.
    """

    def __init__(
        self,
        executor: Executor,
        assumption: TimeAssumption,
        detector: Detector | float,
        *,
        start_known: bool = True,
        settle: float = 1.0,
    ) -> None:
        self.executor = executor
        self.assumption = assumption
        if not isinstance(detector, Detector):
            detector = Detector(timeout=detector)
        self.detector = detector
        #: seconds of silence that mean "not seen" (raised to the latency measured)
        self.timeout = detector.timeout
        self.start_known = start_known
        self.settle = settle
        self._entered = 0.0  # when the agent came into its location
        self.counts: Counter[str] = Counter()
        self.last: TimedDecision | None = None
        #: the location the agent decides from, while its window is open (else None)
        self.at: int | None = None
        #: the location the agent was last in (the tracker's)
        self.location: int | None = None
        self.arrived = 0.0
        #: the earliest time the last observation can be of (a "not seen" is of some
        #: sample between the arrival and the decision)
        self._observed: float | None = None
        self._windows: deque[Window] = deque(maxlen=KEPT_WINDOWS)
        self._step = -1
        #: the open window's detections of one cell so far: (location, count)
        self._tally: tuple[int, int] | None = None
        #: why the open window tells nothing ('' while it may)
        self._tainted = ""
        #: when the last frame came (frame detectors), on the node's clock
        self.last_frame: float | None = None
        #: a silent detector spoke off the clock: its silence tells nothing until it
        #: speaks on time again
        self.distrusted = False

    @property
    def deciding(self) -> bool:
        """Whether a step's window is open (the agent is in its cell, the step undecided)."""
        return self.at is not None

    def waiting_for(self, now: float) -> str:
        """What the next decision waits for, in words."""
        if self.location is None:
            return "the agent's pose in a cell"
        if self.at is None:
            assert self.last is not None
            return f"the agent's arrival at location {self.last.decision.waypoint}"
        left = self.arrived + self.timeout - now
        return f"a detection, or {max(left, 0.0):.2f} s more without one"

    def pose(self, now: float, location: int | None) -> list[TimedDecision]:
        """The agent's location (a :class:`CellTracker`'s) at ``now``; the decisions due."""
        if location is None:
            return self.tick(now)
        if location != self.location:
            self._entered = now
        self.location = location
        if self._step < 0 and self.at is None:
            self._open(location, now)
            if self.start_known:
                return [self._decide(now, None, now)]  # the initial state: the strategy's move
        elif self.at is None:
            # on the way: a step ends at the cell sent to, or in another cell the agent
            # stays in for ``settle`` seconds (cells flown through on the way are not it)
            assert self.last is not None
            sent, left = self.last.decision.waypoint, self.last.decision.agent
            if location == sent or (location != left and now - self._entered >= self.settle):
                self._open(location, now)
        elif location != self.at:
            self.counts["left_before_deciding"] += 1
            self._open(location, now)
        return self.tick(now)

    def detection(
        self, stamp: float, location: int, now: float | None = None
    ) -> list[TimedDecision]:
        """The target seen at ``location``, observed at ``stamp``; the decision it makes.

        ``now``: when it came (None: at once), for a late one's latency.
        """
        self.distrusted = False  # on the clock (the caller checked)
        if self.at is None or stamp < self.arrived:
            latency = 0.0 if now is None else now - stamp
            self._late(stamp, location, proven=latency > self.detector.timeout)
            return []
        ex = self.executor
        if not ex.game.vis(self.at, location):
            self.counts["detection_out_of_view"] += 1
            log.warning("a detection at %d, out of view from %d: kept out", location, self.at)
            return []
        if self._tainted:
            return []  # the window tells nothing: decided when it closes
        where, count = self._tally if self._tally is not None else (location, 0)
        count = count + 1 if where == location else 1
        self._tally = (location, count)
        if count < self.detector.confirm:
            return []
        # a sighting the belief cannot explain is decided too: the executor counts
        # ``detection_outside_belief`` and restarts the belief from it
        return [self._decide(stamp, location, stamp)]

    def frame(self, now: float, stamp: float, locations: list[int]) -> list[TimedDecision]:
        """A frame detector's frame, observed at ``stamp``: empty, or the cells seen in it.

        An empty frame in the window is "not seen" at once; several cells in one frame
        are contradicting evidence (the first decides, the others widen the belief).
        """
        self.last_frame = now
        if locations:
            made = self.detection(stamp, locations[0], now)
            if len(locations) > 1:
                self.counts["frame_more_cells"] += 1
            return made
        if self.at is None or stamp < self.arrived or self._tainted:
            return []
        self._tally = None
        return [self._decide(stamp, None, self.arrived)]

    def off_clock(self, stamp: float, location: int | None) -> None:
        """A detection stamped off the clock: this window tells nothing (or the next).

        A stamp in the past is also checked against the windows it may belong to.
        """
        if location is not None:
            self._late(stamp, location, proven=True)
            # a silent detector that spoke that late may be as late again: its silence
            # is no evidence until it speaks on time
            self.distrusted = not self.detector.frames
        self._tainted = Fault.DETECTION_OFF_CLOCK.value

    def taint(self, why: str) -> None:
        """Evidence of this window (or the next) was lost: it tells nothing (fault ``why``)."""
        self._tainted = why

    def _late(self, stamp: float, location: int, *, proven: bool) -> None:
        """A detection of a time no open window holds: while moving, or too late.

        ``proven``: it came later than ``detection_timeout`` after its stamp (or off the
        clock), so a window decided "not seen" that holds its stamp, from where the game
        sees ``location``, was decided before the detector had spoken: that decision may
        be wrong, the belief is repaired (the target at ``location`` then, and its moves
        since) and the executor recovers (``detection_late``). A detection that came
        within the timeout proves nothing: the silence it ended had an unseen sample.
        """
        ex = self.executor
        wrong = [
            w
            for w in self._windows
            if proven and w.unseen and w.start <= stamp <= w.end and ex.game.vis(w.agent, location)
        ]
        if not wrong:
            self.counts["detection_while_moving"] += 1
            return
        last = self._windows[-1].end
        reach = 1 << location
        for _ in range(self.assumption.target_steps(last - stamp)):
            reach = ex.model.post(reach)
        ex.repair(reach, Fault.DETECTION_LATE.value)
        log.warning(
            "a detection at %d of %.3f s, decided unseen then: belief repaired", location, stamp
        )

    def tick(self, now: float) -> list[TimedDecision]:
        """The clock: a window with no detection for ``detection_timeout`` decides "not seen"."""
        if self.at is None:
            return []
        if self.detector.frames:
            if now >= self.arrived + self.detector.silent_after:
                # no frame since the arrival: the detector said nothing of this step
                why = self._tainted or Fault.DETECTOR_SILENT.value
                return [self._decide(now, None, self.arrived, why=why)]
            return []
        if now >= self.arrived + self.timeout:
            if self._tally is not None:
                self.counts["unconfirmed"] += 1  # fewer frames than confirm: a miss
            # silent since the arrival: the target was out of sight at some sample in
            # between, so the belief is of a time between the arrival and now
            why = self._tainted or (Fault.DETECTION_OFF_CLOCK.value if self.distrusted else "")
            return [self._decide(now, None, self.arrived, why=why)]
        return []

    def _open(self, location: int, now: float) -> None:
        self.at, self.arrived = location, now
        self._tally = None

    def _moves(self, at: float) -> int:
        """The target's game moves since the last observation, up to ``at``."""
        if self._observed is None:
            return 1
        return self.assumption.target_steps(at - self._observed)

    def _decide(self, at: float, seen: int | None, earliest: float, why: str = "") -> TimedDecision:
        """Decide the step whose observation is of a time in ``[earliest, at]``.

        The step's duration is counted from the earliest time the last observation can
        be of to ``at``, the latest this one can be of: the most the target can have
        moved in between. ``why`` (a fault) makes the step tell nothing.
        """
        ex = self.executor
        agent = self.at
        assert agent is not None
        seconds = 0.0 if self._observed is None else max(0.0, at - self._observed)
        moves = self._moves(at)
        assumed = ex.model.successor(ex.exact, agent, seen).bit_count()
        if self._step < 0:
            self._step = 0 if self.start_known else 1  # step 1 first: joining a run
        else:
            self._step += 1
        told = not why
        decision = ex.observe(
            self._step, agent, seen, target_steps=moves, told=told, why=[why] if why else []
        )
        assert decision is not None  # the steps here only go up
        self._windows.append(Window(self.arrived, at, agent, told and seen is None))
        self._tainted = ""
        self._observed = earliest
        self.at = None
        if decision.waypoint == agent:
            self._open(agent, at)  # sent where it is: there already
        timed = TimedDecision(
            decision,
            earliest,
            at,
            seconds,
            moves,
            assumed if decision.step else decision.exact.bit_count(),
            decision.exact.bit_count(),
            self.assumption.step_seconds - seconds,
        )
        self.last = timed
        return timed
