"""``executor_node``: runs a synthesized strategy against the simulator or a robot.

A thin adapter around :class:`surveillance_synth.execution.Executor`. It waits for the
latched map (for the grid geometry, checked against the strategy's game), pairs each
step's agent pose and detection by their step stamp, and answers with the waypoint for
that step, both beliefs as OccupancyGrids and a status (step, strategy node, belief
sizes, threshold, predicate values, fault counters). Malformed messages and faults are
logged and counted; the node never stops on input.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import (
    belief_msg,
    detection_cell,
    map_from_msg,
    pose_cell,
    pose_msg,
)
from surveillance_msgs_py.grid import GridGeometry, MessageError
from surveillance_msgs_py.node_main import run_node
from surveillance_msgs_py.params import int_param, str_param
from surveillance_msgs_py.status import WARN, to_status
from surveillance_synth import bitset
from surveillance_synth.errors import InputError
from surveillance_synth.execution import FAULTS, Decision, Executor
from surveillance_synth.strategy import load_strategy

#: A detection slot not filled yet (``None`` is "target not seen").
_MISSING = object()

PENDING_LIMIT = 16


class ExecutorNode(Node):
    """Strategy, exact and abstract belief, waypoints and faults over DDS."""

    def __init__(self) -> None:
        super().__init__("executor_node")
        self.declare_parameter(
            "strategy", "", str_param("surveillance-strategy/1 file to run (required).")
        )
        self.declare_parameter(
            "max_step_gap",
            100,
            int_param("A step this far past the last one is implausible and refused.", 1),
        )
        path = str(self.get_parameter("strategy").value)
        if not path:
            raise InputError("strategy: the executor needs a strategy file (parameter 'strategy')")
        self.max_gap = int(self.get_parameter("max_step_gap").value)
        self.runner = Executor(load_strategy(path))
        game = self.runner.game
        self.cells = game.grid_cells()
        self.location = {c: i for i, c in enumerate(self.cells)}
        self.geometry: GridGeometry | None = None
        self.obstacles: frozenset[int] = frozenset()
        self.pending: dict[int, list[Any]] = {}
        self.counts: Counter[str] = Counter()
        self.buchi_visits: Counter[str] = Counter()
        self.last: Decision | None = None

        self.pub_waypoint = self.create_publisher(PoseStamped, topics.WAYPOINT, qos.STEP)
        self.pub_exact = self.create_publisher(OccupancyGrid, topics.BELIEF_EXACT, qos.STEP)
        self.pub_abstract = self.create_publisher(OccupancyGrid, topics.BELIEF_ABSTRACT, qos.STEP)
        self.pub_status = self.create_publisher(DiagnosticStatus, topics.EXECUTOR_STATUS, qos.STEP)
        self.create_subscription(OccupancyGrid, topics.MAP, self._on_map, qos.LATCHED)
        self.create_subscription(PoseStamped, topics.AGENT_POSE, self._on_pose, qos.STEP)
        self.create_subscription(PointStamped, topics.DETECTION, self._on_detection, qos.STEP)
        self.get_logger().info(
            f"strategy {path}: {len(self.runner.strategy)} nodes, spec {self.runner.spec.text}"
        )

    # -- input ----------------------------------------------------------------------
    def _reject(self, what: str, exc: Exception) -> None:
        self.counts[f"malformed_{what}"] += 1
        self.get_logger().warning(f"malformed {what}: {exc}")

    def _on_map(self, msg: OccupancyGrid) -> None:
        try:
            geometry, obstacles = map_from_msg(msg)
        except MessageError as exc:
            self._reject("map", exc)
            return
        free = {c for c in range(geometry.rows * geometry.cols) if c not in obstacles}
        if free != set(self.cells):
            self.counts["map_mismatch"] += 1
            self.get_logger().error("the map's free cells are not the strategy's game: ignored")
            return
        self.geometry, self.obstacles = geometry, obstacles
        self.get_logger().info(f"map {geometry.rows}x{geometry.cols}, cell {geometry.cell_size} m")
        self._drain()

    def _on_pose(self, msg: PoseStamped) -> None:
        self._slot(msg, 0, "pose")

    def _on_detection(self, msg: PointStamped) -> None:
        self._slot(msg, 1, "detection")

    def _slot(self, msg: Any, i: int, what: str) -> None:
        if self.geometry is None:
            self.counts["before_map"] += 1
            return
        try:
            cell: int | None
            if i == 0:
                step, cell = pose_cell(self.geometry, msg)
            else:
                step, cell = detection_cell(self.geometry, msg)
            if cell is not None and cell not in self.location:
                raise MessageError(f"cell {cell} is an obstacle")
        except MessageError as exc:
            self._reject(what, exc)
            return
        last = self.runner.last_step
        if step == 0 and last == 0 and i == 0 and self.last is not None:
            # the simulator repeats the initial state until it hears a waypoint for it
            self._publish(self.last, again=True)
            return
        if step == 0 and last is not None and last > 0:
            self.get_logger().info(f"step 0 after step {last}: a new run starts")
            self.counts["new_runs"] += 1
            self.runner.last_step = None
            self.pending.clear()
            last = None
        if last is not None and (step <= last or step > last + self.max_gap):
            key = "stale_step" if step <= last else "implausible_step"
            self.counts[key] += 1
            self.get_logger().warning(f"{what} for step {step} after step {last}: ignored")
            return
        slot = self.pending.setdefault(step, [_MISSING, _MISSING])
        if slot[i] is not _MISSING:
            self.counts[f"duplicate_{what}"] += 1
            self.get_logger().warning(f"second {what} for step {step}: ignored")
            return
        slot[i] = None if cell is None else self.location[cell]
        while len(self.pending) > PENDING_LIMIT:
            del self.pending[min(self.pending)]
            self.counts["dropped_steps"] += 1
        self._drain()

    def _drain(self) -> None:
        for step in sorted(self.pending):
            pose, seen = self.pending[step]
            if pose is _MISSING or seen is _MISSING:
                continue
            del self.pending[step]
            last = self.runner.last_step
            if last is not None and step <= last:
                self.counts["stale_step"] += 1
                continue
            start = time.perf_counter()
            decision = self.runner.observe(step, pose, seen)
            if decision is not None:
                self._publish(decision, decide_s=time.perf_counter() - start)

    # -- output ---------------------------------------------------------------------
    def _publish(self, d: Decision, again: bool = False, decide_s: float = 0.0) -> None:
        g = self.geometry
        assert g is not None
        ex = self.runner
        cells = self.cells
        self.pub_waypoint.publish(pose_msg(g, cells[d.waypoint], d.step))
        exact = [cells[t] for t in bitset.members(d.exact)]
        self.pub_exact.publish(belief_msg(g, self.obstacles, exact, d.step))
        abstract = [] if d.abstract is None else [cells[t] for t in bitset.members(d.abstract)]
        self.pub_abstract.publish(belief_msg(g, self.obstacles, abstract, d.step))
        values: dict[str, Any] = {
            "step": d.step,
            "node": "" if d.node is None else d.node,
            "agent": cells[d.agent],
            "waypoint": cells[d.waypoint],
            "exact_size": d.exact.bit_count(),
            "exact_unknown": ex.unknown(d),
            "abstract_size": "" if d.abstract is None else d.abstract.bit_count(),
            "exact_in_abstract": d.exact_in_abstract,
            "threshold": "" if ex.threshold is None else ex.threshold,
            "resynced": d.resynced,
            "resyncs": ex.resyncs,
            "decide_us": round(decide_s * 1e6),
        }
        for atom in (*ex.spec.safety, *ex.spec.buchi):
            holds = ex.holds(atom, d)
            values[f"holds:{atom}"] = holds
            if atom in ex.spec.buchi and holds and not again:
                self.buchi_visits[str(atom)] += 1
        for atom in ex.spec.buchi:
            values[f"visits:{atom}"] = self.buchi_visits[str(atom)]
        for fault in FAULTS:
            values[f"fault:{fault}"] = ex.faults[fault]
        for key, n in sorted(self.counts.items()):
            values[f"input:{key}"] = n
        message = ", ".join(d.faults)
        self.pub_status.publish(
            to_status(self.get_name(), values, level=WARN if d.faults else 0, message=message)
        )
        self.last = d


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run surveillance_synth executor_node``."""
    return run_node(ExecutorNode, args, user_errors=(InputError,))


if __name__ == "__main__":
    sys.exit(main())
