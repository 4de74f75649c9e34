"""The executor's status: one typed record per decision, and the closed sets it names.

Every decision the executor publishes carries a :class:`Status` (a
``diagnostic_msgs/DiagnosticStatus`` on ``surveillance/executor/status`` and
``/diagnostics``, whose key-values are :meth:`Status.values`). Readers (the report,
the benchmarks, the tests) parse a message's key-values back with
:meth:`Status.parse`, so the field list lives here only.

Fields, in the order of the key-values:

``step``
    the step decided (lockstep: the simulator's step stamp; on time: arrivals counted).
``node``
    the strategy node the executor is in (empty while lost).
``agent``, ``waypoint``
    the map cells the agent decided from and is sent to.
``exact_size``, ``exact_unknown``
    |exact belief| and |exact belief \\ vis(waypoint)| (what ``pK`` bounds next).
``abstract_size``, ``exact_in_abstract``
    |γ(node's belief)| (empty while lost) and exact ⊆ γ (Section III's invariant).
``threshold``
    the smallest ``K`` of the spec's ``G pK`` guarantees (empty without one).
``guarantee``, ``no_guarantee``
    what the status claims: on a strategy node, from evidence without a fault, and (on
    time) within the time assumption with live pose and detector streams; else why not.
``longest_misses``, ``assumption_breaks``
    the longest run of missed detections the evidence has shown so far (a sighting the
    belief explains only through misses), and the faults that showed an assumption of
    the game broke (:data:`ASSUMPTION_BREAKS`).
``resynced``, ``resyncs``, ``recovery``, ``resolves``
    back on the strategy at this step; how often; the lost executor's move
    (:class:`RecoveryKind`); strategies synthesized from a belief state so far.
``recovery_jobs``, ``recovery_busy``
    background jobs finished, and whether one runs now.
``decide_us``, ``evidence_us``
    the decision's time, and the evidence's from message to decision, in µs.
``holds:<atom>``, ``visits:<atom>``
    each spec atom at the new belief state; visits of each ``GF`` atom so far.
``fault:<kind>``
    the executor's fault counters (:class:`Fault`, every kind, zeros included).
``info:<key>``, ``input:<key>``
    counts of what a healthy run does too (info) and of refused input (input).
``foreign_sources``
    publishers on the executor's inputs that are not its sources (space-separated).
On time (``clock: time``, :class:`TimedFigures`): ``clock``, ``observed_since``,
``observed_at``, ``step_seconds``, ``time_margin_s``, ``target_steps``,
``belief_assumed``, ``belief_allowed``, ``flying``, ``live`` and ``said_at`` (a status
published between decisions, at ``status_rate_hz``: the decision's, with the guarantee
and margin of the instant ``said_at``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import IntEnum, StrEnum


class Fault(StrEnum):
    """What the executor counts as evidence the model forbids (docs/nodes.md, status keys)."""

    STALE_STEP = "stale_step"
    MISSED_STEPS = "missed_steps"
    POSE_OFF_COMMAND = "pose_off_command"
    IMPOSSIBLE_DETECTION = "impossible_detection"
    NO_STRATEGY_ENTRY = "no_strategy_entry"
    BELIEF_ESCAPED = "belief_escaped"
    STEP_TOO_SLOW = "step_too_slow"
    CONFLICTING_EVIDENCE = "conflicting_evidence"
    #: a sighting where the belief says the target cannot be: more misses than the
    #: world's ``sensor.misses``, or a false detection (the belief restarts from it)
    DETECTION_OUTSIDE_BELIEF = "detection_outside_belief"
    #: a detection of an instant a decision already said "not seen" for
    DETECTION_LATE = "detection_late"
    #: the detector said nothing for ``detector_timeout``: the step tells nothing
    DETECTOR_SILENT = "detector_silent"
    #: a detection stamped off the executor's clock: the step tells nothing
    DETECTION_OFF_CLOCK = "detection_off_clock"
    #: the pose stream said nothing for ``pose_timeout``
    POSE_SILENT = "pose_silent"
    #: a peer's sighting the drone's own evidence rules out (not taken in)
    PEER_CONFLICT = "peer_conflict"
    #: detections dropped unread (a flood, a publisher not yet known): the step tells nothing
    DETECTIONS_DROPPED = "detections_dropped"


#: Faults that show an assumption of the game broke (the status's ``assumption_breaks``).
ASSUMPTION_BREAKS = frozenset(
    {Fault.DETECTION_OUTSIDE_BELIEF, Fault.IMPOSSIBLE_DETECTION, Fault.DETECTION_LATE}
)


class RecoveryKind(StrEnum):
    """How a lost executor moves (the status's ``recovery``), or what took over."""

    #: on the strategy: no recovery at this step
    ON_STRATEGY = ""
    #: a plan back to the strategy keeping the ``G`` guarantees on the way
    SAFE = "safe"
    #: a plan back that does not keep them
    UNSAFE = "unsafe"
    #: a search move flown while a plan is computed in the background
    SEARCH = "search"
    #: nothing within the bounds: holding near the strategy's locations
    NONE = "none"
    #: a strategy synthesized from the belief state took over
    RESOLVED = "resolved"
    #: one that finds the target again and again took over (the spec is out of reach)
    SIGHTING = "sighting"


class Level(IntEnum):
    """A status's level (``diagnostic_msgs/DiagnosticStatus``)."""

    OK = 0
    WARN = 1
    ERROR = 2


class Clock(StrEnum):
    """What the executor's steps are (parameter ``clock``)."""

    LOCKSTEP = "lockstep"
    TIME = "time"


@dataclass(frozen=True)
class TimedFigures:
    """On time: the time assumption's figures of a decision (runtime.timed_steps)."""

    observed_since: float
    observed_at: float
    step_seconds: float
    #: seconds the step could still have taken (None: nothing monitored)
    time_margin_s: float | None
    target_steps: int
    belief_assumed: int
    belief_allowed: int
    #: ``strategy``, ``hold`` or the lost executor's :class:`RecoveryKind`
    flying: str
    #: whether this is a live status between decisions (else a decision's)
    live: bool = False
    #: a live status: when it was said, on the executor's clock (None: a decision's)
    said_at: float | None = None

    def sizes(self) -> str:
        """The belief sizes the game assumes and time allows, for the markers."""
        return f"belief {self.belief_assumed} (game) / {self.belief_allowed} (time)"

    def values(self) -> dict[str, object]:
        """The key-values, as the status carries them (seconds to the millisecond)."""
        margin = "" if self.time_margin_s is None else f"{self.time_margin_s:.3f}"
        return {
            "clock": Clock.TIME.value,
            "observed_since": f"{self.observed_since:.3f}",
            "observed_at": f"{self.observed_at:.3f}",
            "step_seconds": f"{self.step_seconds:.3f}",
            "time_margin_s": margin,
            "target_steps": self.target_steps,
            "belief_assumed": self.belief_assumed,
            "belief_allowed": self.belief_allowed,
            "flying": self.flying,
            "live": self.live,
            "said_at": "" if self.said_at is None else f"{self.said_at:.3f}",
        }


@dataclass(frozen=True)
class Status:
    """One decision's status (module docstring: the fields and what they mean)."""

    step: int
    node: int | None
    agent: int
    waypoint: int
    exact_size: int
    exact_unknown: int
    abstract_size: int | None
    exact_in_abstract: bool
    threshold: int | None
    guarantee: bool
    resynced: bool
    resyncs: int
    recovery: RecoveryKind
    resolves: int
    recovery_jobs: int
    recovery_busy: bool
    decide_us: int
    evidence_us: int
    holds: Mapping[str, bool] = field(default_factory=dict)
    visits: Mapping[str, int] = field(default_factory=dict)
    faults: Mapping[Fault, int] = field(default_factory=dict)
    info: Mapping[str, int] = field(default_factory=dict)
    input: Mapping[str, int] = field(default_factory=dict)
    foreign_sources: tuple[str, ...] = ()
    timed: TimedFigures | None = None
    level: Level = Level.OK
    message: str = ""
    #: why ``guarantee`` is False ('' when it holds)
    no_guarantee: str = ""
    longest_misses: int = 0
    assumption_breaks: int = 0

    def values(self) -> dict[str, object]:
        """The key-values of the status message, in the documented order."""
        out: dict[str, object] = {
            "step": self.step,
            "node": "" if self.node is None else self.node,
            "agent": self.agent,
            "waypoint": self.waypoint,
            "exact_size": self.exact_size,
            "exact_unknown": self.exact_unknown,
            "abstract_size": "" if self.abstract_size is None else self.abstract_size,
            "exact_in_abstract": self.exact_in_abstract,
            "threshold": "" if self.threshold is None else self.threshold,
            "guarantee": self.guarantee,
            "no_guarantee": self.no_guarantee,
            "longest_misses": self.longest_misses,
            "assumption_breaks": self.assumption_breaks,
            "resynced": self.resynced,
            "resyncs": self.resyncs,
            "recovery": self.recovery.value,
            "resolves": self.resolves,
            "recovery_jobs": self.recovery_jobs,
            "recovery_busy": self.recovery_busy,
            "decide_us": self.decide_us,
            "evidence_us": self.evidence_us,
        }
        out.update({f"holds:{a}": h for a, h in self.holds.items()})
        out.update({f"visits:{a}": n for a, n in self.visits.items()})
        out.update({f"fault:{f.value}": self.faults.get(f, 0) for f in Fault})
        counts = [(k, "info", n) for k, n in self.info.items()]
        counts += [(k, "input", n) for k, n in self.input.items()]
        out.update({f"{kind}:{k}": n for k, kind, n in sorted(counts)})
        out["foreign_sources"] = " ".join(self.foreign_sources)
        if self.timed is not None:
            out.update(self.timed.values())
        return out

    @classmethod
    def parse(cls, values: Mapping[str, str], level: int = 0, message: str = "") -> Status:
        """A status from a message's key-values (strings); ``ValueError`` names a bad key."""
        try:
            return cls._parse(values, level, message)
        except KeyError as exc:  # an older executor's status, or not the executor's
            raise ValueError(f"status: no {exc} (not this version's executor status)") from None
        except ValueError as exc:
            raise ValueError(f"status: {exc}") from None

    @classmethod
    def _parse(cls, values: Mapping[str, str], level: int, message: str) -> Status:
        def opt(key: str) -> int | None:
            return None if values[key] == "" else int(values[key])

        def prefixed(prefix: str) -> dict[str, str]:
            return {k[len(prefix) :]: v for k, v in values.items() if k.startswith(prefix)}

        plain = {f.name: values[f.name] for f in dataclasses.fields(cls) if f.name in _INTS}
        timed = None
        if values.get("clock") == Clock.TIME.value:
            margin = values["time_margin_s"]
            timed = TimedFigures(
                float(values["observed_since"]),
                float(values["observed_at"]),
                float(values["step_seconds"]),
                None if margin == "" else float(margin),
                int(values["target_steps"]),
                int(values["belief_assumed"]),
                int(values["belief_allowed"]),
                values["flying"],
                _flag(values.get("live", "False")),
                float(values["said_at"]) if values.get("said_at") else None,
            )
        return cls(
            **{k: int(v) for k, v in plain.items()},
            node=opt("node"),
            abstract_size=opt("abstract_size"),
            threshold=opt("threshold"),
            exact_in_abstract=_flag(values["exact_in_abstract"]),
            guarantee=_flag(values["guarantee"]),
            resynced=_flag(values["resynced"]),
            recovery_busy=_flag(values["recovery_busy"]),
            recovery=RecoveryKind(values["recovery"]),
            holds={a: _flag(v) for a, v in prefixed("holds:").items()},
            visits={a: int(v) for a, v in prefixed("visits:").items()},
            faults={Fault(k): int(v) for k, v in prefixed("fault:").items()},
            info={k: int(v) for k, v in prefixed("info:").items()},
            input={k: int(v) for k, v in prefixed("input:").items()},
            foreign_sources=tuple(values.get("foreign_sources", "").split()),
            timed=timed,
            level=Level(level),
            message=message,
            no_guarantee=values.get("no_guarantee", ""),
            longest_misses=int(values.get("longest_misses", "0")),
            assumption_breaks=int(values.get("assumption_breaks", "0")),
        )


#: The integer fields :meth:`Status.parse` reads as they are.
_INTS = frozenset(
    {
        "step",
        "agent",
        "waypoint",
        "exact_size",
        "exact_unknown",
        "resyncs",
        "resolves",
        "recovery_jobs",
        "decide_us",
        "evidence_us",
    }
)


def _flag(text: str) -> bool:
    """``True``/``False`` as the status writes them."""
    if text not in ("True", "False"):
        raise ValueError(f"expected True or False, got {text!r}")
    return text == "True"


@dataclass(frozen=True)
class Waiting:
    """On time, before the first decision: what the executor waits for (once a second)."""

    waiting_for: str
    poses: int
    detections: int
    info: Mapping[str, int] = field(default_factory=dict)
    input: Mapping[str, int] = field(default_factory=dict)
    message: str = ""

    def values(self) -> dict[str, object]:
        """The key-values of the waiting status."""
        out: dict[str, object] = {
            "clock": Clock.TIME.value,
            "waiting_for": self.waiting_for,
            "poses": self.poses,
            "detections": self.detections,
        }
        counts = [(k, "info", n) for k, n in self.info.items()]
        counts += [(k, "input", n) for k, n in self.input.items()]
        out.update({f"{kind}:{k}": n for k, kind, n in sorted(counts)})
        return out


def split_counts(
    counts: Mapping[str, int], info: frozenset[str]
) -> tuple[dict[str, int], dict[str, int]]:
    """Counts split into (info, input) by whether a healthy run has them too."""
    keys = sorted(counts)
    return (
        {k: counts[k] for k in keys if k in info},
        {k: counts[k] for k in keys if k not in info},
    )
