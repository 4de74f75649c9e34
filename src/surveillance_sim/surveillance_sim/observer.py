"""Watching a run from outside: per-step records of the simulator and the executor.

Used by the demo, the node benchmark and the tests. A :class:`RunObserver` subscribes
an existing rclpy node to the status and belief topics and keeps, per step, what the
simulator and the executor reported; :meth:`RunObserver.summary` condenses a run.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import belief_cells
from surveillance_msgs_py.status import from_status


def _gaps(steps: list[int], last: int) -> int | None:
    """The longest stretch of steps without an occurrence (None if none occurred)."""
    if not steps:
        return None
    points = [0, *steps, last]
    return max(b - a for a, b in itertools.pairwise(points))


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
        ex = self.executor
        last_sim = self.sim.get(self.last_step, {})
        decided = sorted(k for k in ex if k > 0)
        out: dict[str, Any] = {
            "steps": self.last_step,
            "decisions": len(decided),
            "largest_exact": max((int(ex[k]["exact_size"]) for k in decided), default=0),
            "largest_exact_unknown": max((int(ex[k]["exact_unknown"]) for k in decided), default=0),
            "largest_abstract": max(
                (int(ex[k]["abstract_size"]) for k in decided if ex[k]["abstract_size"]),
                default=0,
            ),
            "exact_in_abstract_every_step": all(
                ex[k]["exact_in_abstract"] == "True" for k in decided
            ),
            "illegal_waypoints": int(last_sim.get("illegal_waypoints", 0)),
            "missed_waypoints": int(last_sim.get("missed_waypoints", 0)),
        }
        final = ex[decided[-1]] if decided else {}
        out["faults"] = sum(int(v) for k, v in final.items() if k.startswith("fault:"))
        out["input_errors"] = sum(int(v) for k, v in final.items() if k.startswith("input:"))
        held = True
        for key in final:
            if not key.startswith("holds:"):
                continue
            atom = key.removeprefix("holds:")
            hits = [k for k in decided if ex[k][key] == "True"]
            safety = f"visits:{atom}" not in final
            if safety:
                out[f"G {atom}"] = len(hits) == len(decided)
                held = held and len(hits) == len(decided)
            else:
                out[f"GF {atom} visits"] = len(hits)
                out[f"GF {atom} longest gap"] = _gaps(hits, self.last_step)
                held = held and bool(hits)
        out["spec_held"] = held
        return out
