"""Watching a run from outside: per-step records of the simulator and the executor.

Used by the demo, the node benchmark and the tests. A :class:`RunObserver` subscribes
an existing rclpy node to the status and belief topics and keeps, per step, what the
simulator and the executor reported; :meth:`RunObserver.summary` condenses a run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import belief_cells
from surveillance_msgs_py.status import from_status
from surveillance_sim.summary import summarize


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
