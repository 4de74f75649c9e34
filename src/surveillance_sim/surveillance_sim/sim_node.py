"""``sim_node``: the headless surveillance simulator.

Loads a world file and runs :class:`~surveillance_sim.simulation.Simulation` over the
suite's topics (:mod:`surveillance_msgs_py.topics`): the map (latched), and per step
the agent's pose, one detection and the target's ground truth, all stamped with the
step; then it applies the agent's waypoint for that step if it is a legal move (an
illegal one is refused, logged and counted, and the agent stays).

Modes: ``lockstep`` starts with step 0 (the initial state), repeated until a waypoint
for step 0 acknowledges it, and runs step k+1 as soon as the waypoint for step k
arrives (or ``waypoint_timeout`` passes: the agent stays, counted as missed); ``rate``
steps at ``rate_hz`` with the latest waypoint received for the current step. The
``surveillance/sim/reset`` service (std_srvs/Trigger) restarts the run.
"""

from __future__ import annotations

import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from std_srvs.srv import Trigger

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import detection_msg, map_msg, pose_cell, pose_msg
from surveillance_msgs_py.diagnostics import Diagnostics
from surveillance_msgs_py.grid import GridGeometry, MessageError
from surveillance_msgs_py.node_main import run_node
from surveillance_msgs_py.params import (
    MAX_INT,
    float_param,
    int_array_param,
    int_param,
    str_array_param,
    str_param,
)
from surveillance_msgs_py.status import WARN, to_status
from surveillance_sim.simulation import (
    POLICIES,
    Simulation,
    make_policy,
)
from surveillance_synth.concrete_counterexample import load_counterexample
from surveillance_synth.errors import InputError
from surveillance_synth.world import load_world


class SimNode(Node):
    """The simulator: world, target policy, sensing, waypoint checks, step counters."""

    def __init__(self) -> None:
        super().__init__("sim_node")
        p = self.declare_parameter
        p("world", "", str_param("surveillance-world/1 file to simulate (required)."))
        p("policy", "evasive", str_param(f"Target policy: one of {', '.join(POLICIES)}."))
        p("seed", 0, int_param("Seed of the target policy's random choices.", 0, MAX_INT))
        p("goal_label", "", str_param("Target label the 'goal' policy visits."))
        p(
            "goal_cells",
            [0],
            int_array_param("Cells the 'goal' policy visits when goal_label is empty."),
        )
        p("counterexample", "", str_param("'solve --json' output the 'replay' policy follows."))
        p("mode", "lockstep", str_param("'lockstep' (step on each waypoint) or 'rate'."))
        p("rate_hz", 10.0, float_param("Steps per second in rate mode.", 0.1, 1000.0))
        p("max_steps", 0, int_param("Stop after this many steps; 0 runs forever.", 0, MAX_INT))
        p("cell_size", 1.0, float_param("Cell size in metres in the map frame.", 0.01, 100.0))
        p(
            "waypoint_timeout",
            2.0,
            float_param("Lockstep: seconds to wait for a waypoint before stepping.", 0.01, 3600.0),
        )
        p(
            "wait_subscribers",
            0,
            int_param(
                "Hold the initial state until the status has this many subscribers.",
                0,
                1000,
            ),
        )
        p(
            "wait_nodes",
            [""],
            str_array_param(
                "Hold the initial state until these nodes (recorders) subscribe "
                "to every per-step topic."
            ),
        )
        get = self.get_parameter
        self.wait_subscribers = int(get("wait_subscribers").value)
        self.wait_nodes = {str(n) for n in get("wait_nodes").value if str(n)}
        world_path = get("world").value
        if not world_path:
            raise InputError("world: the simulator needs a world file (parameter 'world')")
        world = load_world(world_path)
        self.game = world.to_game()
        grid = world.grid
        self.cells = self.game.grid_cells()
        self.location = {c: i for i, c in enumerate(self.cells)}
        self.geometry = GridGeometry(grid.rows, grid.cols, float(get("cell_size").value))
        coords = [divmod(c, grid.cols) for c in self.cells]
        tree = None
        cex_path = get("counterexample").value
        if cex_path:
            tree = load_counterexample(cex_path, self.game)
        self.policy_name = str(get("policy").value)
        policy = make_policy(
            self.policy_name,
            self.game,
            int(get("seed").value),
            coords,
            goal_label=str(get("goal_label").value),
            goal=(
                self._goal_locations([int(c) for c in get("goal_cells").value])
                if self.policy_name == "goal"
                else ()
            ),
            counterexample=tree,
        )
        self.mode = str(get("mode").value)
        if self.mode not in ("lockstep", "rate"):
            raise InputError(f"mode: expected 'lockstep' or 'rate', got '{self.mode}'")
        self.max_steps = int(get("max_steps").value)
        self.timeout = float(get("waypoint_timeout").value)
        self.sim = Simulation(self.game, policy)
        self.counters = {"illegal": 0, "missed": 0, "stale": 0, "malformed": 0, "resets": 0}
        self.waypoint: int | None = None
        self.answered = False
        self.acknowledged = False
        self.done = False
        self.record = self.sim.reset()

        self.pub_map = self.create_publisher(OccupancyGrid, topics.MAP, qos.LATCHED)
        self.pub_pose = self.create_publisher(PoseStamped, topics.AGENT_POSE, qos.STEP)
        self.pub_det = self.create_publisher(PointStamped, topics.DETECTION, qos.STEP)
        self.pub_truth = self.create_publisher(PoseStamped, topics.TARGET_TRUTH, qos.STEP)
        self.pub_status = self.create_publisher(DiagnosticStatus, topics.SIM_STATUS, qos.STEP)
        self.diagnostics = Diagnostics(self)
        self.create_subscription(PoseStamped, topics.WAYPOINT, self._on_waypoint, qos.STEP)
        self.create_service(Trigger, topics.SIM_RESET, self._on_reset)
        self.pub_map.publish(map_msg(self.geometry, grid.obstacles))
        if self.mode == "rate":
            self.timer = self.create_timer(1.0 / float(get("rate_hz").value), self._tick)
        else:
            self.timer = self.create_timer(self.timeout, self._on_timeout)
        self._publish_step()
        self.get_logger().info(
            f"{world.grid.name}: {self.mode} mode, policy {self.policy_name}, "
            f"{len(self.cells)} free cells"
        )

    def _goal_locations(self, cells: list[int]) -> list[int]:
        bad = [c for c in cells if c not in self.location]
        if bad:
            raise InputError(f"goal_cells: cell {bad[0]} is not a free cell of the world")
        return [self.location[c] for c in cells]

    # -- publishing ---------------------------------------------------------------
    def _publish_step(self) -> None:
        r = self.record
        g = self.geometry
        cell = self.cells
        self.pub_pose.publish(pose_msg(g, cell[r.agent], r.step))
        self.pub_truth.publish(pose_msg(g, cell[r.target], r.step))
        seen = None if r.seen is None else cell[r.seen]
        self.pub_det.publish(detection_msg(g, r.step, seen))
        self._publish_status()

    def _publish_status(self, message: str = "") -> None:
        r = self.record
        values: dict[str, Any] = {
            "step": r.step,
            "agent": self.cells[r.agent],
            "target": self.cells[r.target],
            "seen": "" if r.seen is None else self.cells[r.seen],
            "mode": self.mode,
            "policy": self.policy_name,
            "illegal_waypoints": self.counters["illegal"],
            "missed_waypoints": self.counters["missed"],
            "stale_waypoints": self.counters["stale"],
            "malformed_waypoints": self.counters["malformed"],
            "resets": self.counters["resets"],
            "replay_deviations": getattr(self.sim.policy, "deviations", 0),
            "done": self.done,
        }
        level = WARN if message else 0
        status = to_status(self.get_name(), values, level=level, message=message)
        self.pub_status.publish(status)
        self.diagnostics.update(status)

    # -- stepping -----------------------------------------------------------------
    def _subscribed(self) -> bool:
        """Whether the run may start: enough status subscribers and the ``wait_nodes``.

        The status needs ``wait_subscribers`` subscribers, and every node named in
        ``wait_nodes`` must subscribe to each per-step topic of the simulator.
        """
        if self.pub_status.get_subscription_count() < self.wait_subscribers:
            return False
        if not self.wait_nodes:
            return True
        for pub in (self.pub_status, self.pub_pose, self.pub_det, self.pub_truth):
            infos = self.get_subscriptions_info_by_topic(pub.topic_name)
            if not self.wait_nodes <= {i.node_name for i in infos}:
                return False
            if pub.get_subscription_count() < len(self.wait_nodes):
                return False
        return True

    def _advance(self) -> None:
        """Apply the waypoint for the current step, then run the next one."""
        if self.max_steps and self.record.step >= self.max_steps:
            if not self.done:
                self.done = True
                self.get_logger().info(f"finished after {self.record.step} steps")
                self._publish_status()
            return
        if self.record.step > 0:
            if not self.answered:
                self.counters["missed"] += 1
            self.sim.apply(self.waypoint)
        self.waypoint = None
        self.answered = False
        self.record = self.sim.advance()
        self._publish_step()

    def _tick(self) -> None:
        self._advance()

    def _on_timeout(self) -> None:
        if self.done:
            return
        if self.record.step == 0 and not self.acknowledged:
            self._publish_step()  # nobody has acknowledged the initial state yet
            return
        self.get_logger().warning(f"no waypoint for step {self.record.step}: the agent stays")
        self._advance()
        self.timer.reset()

    def _on_waypoint(self, msg: PoseStamped) -> None:
        try:
            step, cell = pose_cell(self.geometry, msg)
        except MessageError as exc:
            self.counters["malformed"] += 1
            self.get_logger().warning(f"malformed waypoint: {exc}")
            self._publish_status(f"malformed waypoint: {exc}")
            return
        if step != self.record.step or self.done or (step == 0 and self.acknowledged):
            self.counters["stale"] += 1
            self.get_logger().warning(
                f"waypoint for step {step} while at step {self.record.step}: ignored"
            )
            return
        if step == 0:
            if not self._subscribed():
                return  # the initial state is repeated until they are there
            self.acknowledged = True
            if self.mode == "lockstep":
                self._advance()
                self.timer.reset()
            return
        loc = self.location.get(cell)
        if loc is None or not self.sim.is_legal(loc):
            self.counters["illegal"] += 1
            why = "an obstacle" if loc is None else "not a legal move"
            self.get_logger().warning(
                f"step {step}: waypoint to cell {cell} refused ({why}); the agent stays"
            )
            self._publish_status(f"illegal waypoint to cell {cell}")
            loc = None
        self.waypoint = loc
        self.answered = True
        if self.mode == "lockstep":
            self._advance()
            self.timer.reset()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.counters["resets"] += 1
        self.record = self.sim.reset()
        self.waypoint = None
        self.answered = False
        self.acknowledged = False
        self.done = False
        self._publish_step()
        response.success = True
        response.message = "back at step 0"
        return response


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run surveillance_sim sim_node``."""
    return run_node(SimNode, args, user_errors=(InputError,))


if __name__ == "__main__":
    sys.exit(main())
