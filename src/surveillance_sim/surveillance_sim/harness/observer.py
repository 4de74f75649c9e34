"""Watching a run from outside: per-step records of the simulator and the executor.

Used by the demo, the node benchmark and the tests. A :class:`RunObserver` subscribes
an existing rclpy node to the status and belief topics and keeps, per step, what the
simulator and the executor reported; :meth:`RunObserver.summary` condenses a run.
A :class:`RecorderWatch` follows recorders' statuses, to start a run only once they
hear every publisher of it.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import belief_cells
from surveillance_msgs_py.status import from_status
from surveillance_sim.report.summary import summarize

#: The key of an executor status in :attr:`RunObserver.executor_log` naming its node.
FROM = "_from"


@dataclass
class RunObserver:
    """Per-step statuses and beliefs of one run, keyed by step (the last report wins)."""

    node: Node
    sim: dict[int, dict[str, str]] = field(default_factory=dict)
    executor: dict[int, dict[str, str]] = field(default_factory=dict)
    exact: dict[int, frozenset[int]] = field(default_factory=dict)
    abstract: dict[int, frozenset[int]] = field(default_factory=dict)
    sim_log: list[dict[str, str]] = field(default_factory=list)
    executor_log: list[dict[str, str]] = field(default_factory=list)
    #: ``time.monotonic()`` when each step's simulator and executor status arrived.
    sim_arrival: dict[int, float] = field(default_factory=dict)
    executor_arrival: dict[int, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.node
        n.create_subscription(DiagnosticStatus, topics.SIM_STATUS, self._on_sim, qos.STEP)
        n.create_subscription(DiagnosticStatus, topics.EXECUTOR_STATUS, self._on_ex, qos.STEP)
        n.create_subscription(
            OccupancyGrid, topics.BELIEF_EXACT, lambda m: self._on_belief(m, self.exact), qos.STEP
        )
        n.create_subscription(
            OccupancyGrid,
            topics.BELIEF_ABSTRACT,
            lambda m: self._on_belief(m, self.abstract),
            qos.STEP,
        )

    def _on_sim(self, msg: DiagnosticStatus) -> None:
        values = from_status(msg)
        self.sim_log.append(values)
        step = int(values["step"])
        self.sim[step] = values
        self.sim_arrival.setdefault(step, time.monotonic())

    def _on_ex(self, msg: DiagnosticStatus) -> None:
        values = from_status(msg)
        values[FROM] = msg.name  # which executor said it (one may be restarted)
        self.executor_log.append(values)
        step = int(values["step"])
        self.executor[step] = values
        self.executor_arrival.setdefault(step, time.monotonic())

    @staticmethod
    def _on_belief(msg: OccupancyGrid, into: dict[int, frozenset[int]]) -> None:
        step, cells = belief_cells(msg)
        into[step] = cells

    @property
    def done(self) -> bool:
        """Whether the simulator reported the end of its run."""
        return any(v.get("done") == "True" for v in self.sim_log[-3:])

    @property
    def last_step(self) -> int:
        """The simulator's latest step."""
        return max(self.sim, default=0)

    def steps(self) -> list[tuple[int, int, str]]:
        """``(step, agent cell, detection)`` the simulator reported, in step order."""
        return [(k, int(v["agent"]), v["seen"]) for k, v in sorted(self.sim.items())]

    def summary(self) -> dict[str, Any]:
        """Steps, largest beliefs, predicate recurrences, faults and whether the spec held."""
        return summarize(self.sim, self.executor)


#: Topics the executor publishes: a recorder must hear them before a run starts.
EXECUTOR_TOPICS = (
    topics.WAYPOINT,
    topics.BELIEF_EXACT,
    topics.BELIEF_ABSTRACT,
    topics.EXECUTOR_STATUS,
)


@dataclass
class RecorderWatch:
    """The latest status of each recorder (``surveillance/recorder/status``) on a node."""

    node: Node
    latest: dict[str, dict[str, str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        profile = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=100,
            reliability=qos.LATCHED.reliability,
            durability=qos.LATCHED.durability,
        )
        self.node.create_subscription(
            DiagnosticStatus, topics.RECORDER_STATUS, self._on_status, profile
        )

    def _on_status(self, msg: DiagnosticStatus) -> None:
        self.latest[msg.name.lstrip("/")] = from_status(msg)

    def started(self, recorders: Iterable[str]) -> bool:
        """Whether every recorder (node name) reported: it subscribed to all its topics."""
        return all(rec in self.latest for rec in recorders)

    def hears(self, recorders: Iterable[str], names: Iterable[str]) -> bool:
        """Whether every recorder (node name) has discovered a publisher of every topic."""
        wanted = [self.node.resolve_topic_name(t) for t in names]
        for rec in recorders:
            status = self.latest.get(rec)
            if status is None:
                return False
            if any(int(status.get(f"publishers:{t}", "0")) < 1 for t in wanted):
                return False
        return True

    def wrote(self, recorders: Iterable[str], counts: Mapping[str, int]) -> bool:
        """Whether every recorder has written at least ``counts[topic]`` messages of each.

        The counts of its latest status (``messages:<topic>``); a test compares them with
        what its own probe heard before it stops the recorder, so that nothing it heard
        is still on its way into the bag.
        """
        for rec in recorders:
            status = self.latest.get(rec, {})
            for topic, n in counts.items():
                name = self.node.resolve_topic_name(topic)
                if int(status.get(f"messages:{name}", "0")) < n:
                    return False
        return True
