"""The simulator's stepping protocol, ROS-free: when to step, what a waypoint may do.

``sim_node`` publishes each step's state (agent pose, detection, target truth, status)
and steps the :class:`~surveillance_sim.simulator.simulated_game.Simulation` when the protocol says
so. :class:`Stepper` is that protocol; the node only turns its answers into messages:

- ``lockstep``: step ``k`` ends when a waypoint stamped ``k`` comes from the executor
  the simulator follows, or after ``waypoint_timeout`` (the agent stays; counted as
  missed). Step 0 is repeated on every timeout until a waypoint acknowledges it and
  the run may start (``ready``: the recorders and watchers are there). The
  acknowledgement counts only for a step 0 published while ``ready`` held: one that
  comes while ready but for an earlier copy makes the simulator publish step 0 once
  more, so a subscriber matched between two copies still hears step 0;
- ``rate``: a step every tick once step 0 is acknowledged (the initial state is
  repeated until then, as in lockstep); the waypoint heard for the step applies, if any;
- a waypoint for another step, after the end, or for step 0 once acknowledged is
  stale; one to an obstacle or to a cell the agent cannot reach is illegal (the agent
  stays); a waypoint while a publisher other than the followed executor is on the
  topic is foreign and refused: anyone on the domain can publish, and only the
  executor may drive the run;
- after ``max_steps`` steps (0: no end) the run is done: in lockstep, once the waypoint
  for step ``max_steps`` came (or its timeout passed); at a rate, at the tick after it.
  A reset starts it again.

Every decision is counted in :attr:`Stepper.counters`.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from typing import Generic, Protocol, TypeVar

MODES = ("lockstep", "rate")

#: A waypoint: one agent location (:class:`Simulation`), or a team's, one per drone.
W = TypeVar("W")


class Record(Protocol):
    """What a step produced; the protocol reads only its number."""

    @property
    def step(self) -> int:
        """The step's number."""


#: A step's record: :class:`StepRecord`, or a team's.
R = TypeVar("R", bound=Record)


W_contra = TypeVar("W_contra", contravariant=True)
R_co = TypeVar("R_co", bound=Record, covariant=True)


class SteppedGame(Protocol[W_contra, R_co]):
    """What the protocol steps: :class:`Simulation`, or a team's simulation."""

    def reset(self) -> R_co:
        """Back to step 0."""

    def advance(self) -> R_co:
        """The next step."""

    def is_legal(self, waypoint: W_contra) -> bool:
        """Whether the waypoint is a move."""

    def apply(self, waypoint: W_contra | None) -> bool:
        """Move (None: stay)."""


@dataclass
class Outcome:
    """What the node does after an event.

    ``publish_step``: publish the (new) step's state; ``warning``: log it, and say it in
    the status when ``report``; ``finished``: the run has just reached ``max_steps``.
    """

    publish_step: bool = False
    warning: str = ""
    report: bool = False
    finished: bool = False

    def carry_out(
        self,
        log: Logger,
        steps: int,
        publish_step: Callable[[str], None],
        publish_status: Callable[[str], None],
    ) -> None:
        """Do it: log, publish the step (with the warning when ``report``) or the status.

        ``log``: the node's logger; ``steps``: the steps made, named when ``finished``.
        """
        if self.warning:
            log.warning(self.warning)
        if self.finished:
            log.info(f"finished after {steps} steps")
            publish_status("")
        if self.publish_step:
            publish_step(self.warning if self.report else "")
        elif self.report:
            publish_status(self.warning)


class Logger(Protocol):
    """What :meth:`Outcome.carry_out` logs through (a ROS node's logger, or ``logging``'s)."""

    def warning(self, message: str, /) -> object:
        """Log a warning."""

    def info(self, message: str, /) -> object:
        """Log information."""


@dataclass
class Stepper(Generic[W, R]):
    """The stepping protocol over a :class:`Simulation` or a team's (module docstring)."""

    sim: SteppedGame[W, R]
    mode: str = "lockstep"
    max_steps: int = 0
    ready: Callable[[], bool] = lambda: True
    counters: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(
            ("illegal", "missed", "stale", "malformed", "foreign", "resets"), 0
        )
    )

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode: expected 'lockstep' or 'rate', got {self.mode!r}")
        self.record: R = self.sim.reset()
        self.waypoint: W | None = None
        self.answered = False
        self.acknowledged = False
        self.done = False
        self.shown_ready = False  # whether step 0 was last published while ready()

    def start(self) -> Outcome:
        """The first publication of step 0."""
        return self._show_initial()

    @property
    def step(self) -> int:
        """The current step."""
        return self.record.step

    def faults(self) -> dict[str, int]:
        """The waypoints refused or missed, by kind, named as in ``sim_node``'s status."""
        kinds = ("illegal", "missed", "stale", "malformed", "foreign")
        return {f"{k}_waypoints": self.counters[k] for k in kinds}

    def waypoint_for(self, step: int, location: W | None, *, foreign: bool = False) -> Outcome:
        """A waypoint stamped ``step`` to ``location`` (None: not a free cell)."""
        if foreign:
            self.counters["foreign"] += 1
            return Outcome(
                warning=f"waypoint for step {step} refused: a publisher other than the executor",
                report=True,
            )
        if step != self.step or self.done or (step == 0 and self.acknowledged):
            self.counters["stale"] += 1
            return Outcome(warning=f"waypoint for step {step} while at step {self.step}: ignored")
        if step == 0:
            if not self.ready():
                return Outcome()  # the initial state is repeated until they are there
            if not self.shown_ready:
                return self._show_initial()  # they are there now: show them step 0 first
            self.acknowledged = True
            if self.mode == "lockstep":
                return self._advance()
            return Outcome()
        warning = ""
        if location is None or not self.sim.is_legal(location):
            self.counters["illegal"] += 1
            why = "an obstacle" if location is None else "not a legal move"
            warning = f"step {step}: waypoint refused ({why}); the agent stays"
            location = None
        self.waypoint = location
        self.answered = True
        out = self._advance() if self.mode == "lockstep" else Outcome()
        out.warning, out.report = warning, bool(warning)
        return out

    def malformed(self, why: str) -> Outcome:
        """A waypoint message that breaks the conventions."""
        self.counters["malformed"] += 1
        return Outcome(warning=f"malformed waypoint: {why}", report=True)

    def tick(self) -> Outcome:
        """The timer: a step in ``rate`` mode; a timeout in ``lockstep`` mode.

        In both modes the initial state is repeated until a waypoint acknowledges it: a
        run at a rate does not start before its executor is there.
        """
        if self.step == 0 and not self.acknowledged and not self.done:
            return self._show_initial()  # nobody has acknowledged the initial state yet
        if self.mode == "rate":
            return self._advance()
        if self.done:
            return Outcome()
        warning = f"no waypoint for step {self.step}: the agent stays"
        out = self._advance()
        out.warning = warning
        return out

    def reset(self) -> Outcome:
        """Back to step 0."""
        self.counters["resets"] += 1
        self.record = self.sim.reset()
        self.waypoint = None
        self.answered = False
        self.acknowledged = False
        self.done = False
        return self._show_initial()

    def _show_initial(self) -> Outcome:
        """Publish step 0, noting whether everyone ``ready`` waits for is there to hear it."""
        self.shown_ready = self.ready()
        return Outcome(publish_step=True)

    def _advance(self) -> Outcome:
        """Apply the waypoint for the current step, then run the next one."""
        if self.max_steps and self.step >= self.max_steps:
            if self.done:
                return Outcome()
            self.done = True
            return Outcome(finished=True)
        if self.step > 0:
            if not self.answered:
                self.counters["missed"] += 1
            self.sim.apply(self.waypoint)
        self.waypoint = None
        self.answered = False
        self.record = self.sim.advance()
        return Outcome(publish_step=True)


def subscribers_waiting(
    wanted: Collection[str], subscribers: Sequence[tuple[str, bool]], matched: int
) -> str:
    """What a publisher still waits for before the run starts ('' when nothing).

    The wanted nodes must subscribe, and every subscription must be matched.
    ``subscribers``: one ``(node name, QoS compatible with the publisher)`` per
    subscription the ROS graph lists on the topic; ``matched``: how many subscriptions
    the publisher's middleware has matched. The graph can list a subscription before
    the publisher has matched it (and a message published then does not reach it), so
    the count of matches must reach the count of compatible subscriptions listed;
    incompatible ones never match and are not waited for.
    """
    compatible = [name for name, ok in subscribers if ok]
    missing = sorted(set(wanted) - set(compatible))
    if missing:
        return f"no subscription from {', '.join(missing)}"
    if matched < len(compatible):
        return f"{matched} of {len(compatible)} subscriptions matched"
    return ""
