"""``sim_node``: the headless surveillance simulator.

Loads a world file and runs :class:`~surveillance_sim.simulator.simulated_game.Simulation` over the
suite's topics (:mod:`surveillance_msgs_py.topics`): the map (latched), and per step
the agent's pose, one detection and the target's ground truth, all stamped with the
step; then it applies the agent's waypoint for that step if it is a legal move (an
illegal one is refused, logged and counted, and the agent stays).

Modes: ``lockstep`` starts with step 0 (the initial state), repeated until a waypoint
for step 0 acknowledges it, and runs step k+1 as soon as the waypoint for step k
arrives (or ``waypoint_timeout`` passes: the agent stays, counted as missed); ``rate``
steps at ``rate_hz`` with the latest waypoint received for the current step. After
``max_steps`` steps (``duration`` simulated seconds in ``mode:=continuous``) the run is
done and the node exits 0 once its subscribers have its last messages
(:mod:`~surveillance_sim.nodes.ending`), saying its fault counts. The
``surveillance/sim/reset`` service (std_srvs/Trigger) restarts the run. The protocol
itself is :class:`~surveillance_sim.simulator.lockstep.Stepper` (ROS-free); this node publishes
what it says. Only the ``executor`` node may drive the run: while another node publishes
waypoints, every waypoint is refused, counted and the status names the publishers.
"""

from __future__ import annotations

import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import detection_msg, map_msg, pose_cell, pose_msg
from surveillance_msgs_py.diagnostics import Diagnostics
from surveillance_msgs_py.graph import PublisherWatch
from surveillance_msgs_py.grid import MessageError, step_stamp
from surveillance_msgs_py.markers import MARKERS_RATE, MarkerStream, truth_markers
from surveillance_msgs_py.param_table import FRAME_ID, Param
from surveillance_msgs_py.params import declare_params, frame_param
from surveillance_msgs_py.robot import restamp, seconds_stamp
from surveillance_msgs_py.status import WARN, to_status
from surveillance_sim.nodes import continuous_mode, detector
from surveillance_sim.nodes.console import Console
from surveillance_sim.nodes.ending import LINGER, RunEnd, run_simulator
from surveillance_sim.simulator.continuous import OneDrone
from surveillance_sim.simulator.continuous_mode import ContinuousMode, Drone, Status
from surveillance_sim.simulator.detector import MissingDetector
from surveillance_sim.simulator.lockstep import MODES, Outcome, Stepper, subscribers_waiting
from surveillance_sim.simulator.simulated_game import (
    POLICIES,
    Simulation,
    StepRecord,
    make_policy,
    target_coords,
)
from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.inputs import load_counterexample
from surveillance_synth.runtime.world_params import load_world, world_geometry, world_params

WORLD_HELP = "surveillance-world/1 file to simulate, or a Nav2 map with 'overlay' (required)."

#: The simulator's parameters besides the world's (:func:`world_params`).
PARAMS = (
    Param("policy", "evasive", "Target policy.", choices=POLICIES),
    Param("seed", 0, "Seed of the target policy's random choices.", 0),
    Param("goal_label", "", "Target label the 'goal' policy visits."),
    Param("goal_cells", [0], "Cells the 'goal' policy visits when goal_label is empty."),
    Param("counterexample", "", "'solve --json' output the 'replay' policy follows."),
    Param(
        "mode",
        "lockstep",
        "'lockstep' (step on each waypoint), 'rate' (steps at rate_hz) or 'continuous' "
        "(a drone in continuous time and space: continuous_mode).",
        choices=(*MODES, "continuous"),
    ),
    Param("rate_hz", 10.0, "Steps per second in rate mode.", 0.1, 1000.0),
    Param(
        "max_steps",
        0,
        "End the run after this many steps (the node exits); 0 runs forever. The steps "
        "start once an executor acknowledged step 0.",
        0,
    ),
    LINGER,
    Param("truth_marker", True, "Publish the target's true cell on surveillance/markers."),
    MARKERS_RATE,
    Param(
        "executor",
        "executor_node",
        "The node whose waypoints drive the run (relative to this namespace); "
        "waypoints are refused while another node publishes them. Empty: any.",
    ),
    Param(
        "waypoint_timeout",
        2.0,
        "Lockstep: seconds to wait for a waypoint before stepping.",
        0.01,
        3600.0,
    ),
    Param(
        "wait_subscribers",
        0,
        "Hold the initial state until the status has this many subscribers.",
        0,
        1000,
    ),
    Param(
        "wait_nodes",
        [""],
        "Hold the initial state until these nodes (recorders) subscribe "
        "to every per-step topic and every subscription listed there is matched.",
    ),
)


#: Every parameter of the node, in the order ``--help`` lists them.
TABLE = (*world_params(WORLD_HELP), *PARAMS, *detector.PARAMS, *continuous_mode.PARAMS)

SUMMARY = """\
The headless simulator: a world, a target that moves by a policy, and the agent's
moves. Per step it publishes the agent's pose, one detection and the target's truth,
and applies the executor's waypoint if it is a legal move; mode:=continuous flies a
drone in continuous time and space instead."""


class SimNode(Node):
    """The simulator: world, target policy, sensing, waypoint checks, step counters."""

    def __init__(self, **options: Any) -> None:
        super().__init__("sim_node", **options)
        values = declare_params(self, TABLE)
        self.wait_subscribers = int(values["wait_subscribers"])
        self.wait_nodes = {str(n) for n in values["wait_nodes"] if str(n)}
        world = load_world(values)
        if world is None:
            raise InputError("world: the simulator needs a world file (parameter 'world')")
        self.game = world.to_game()
        self.grid = grid = world.grid
        self.cells = self.game.grid_cells()
        # the target's locations may be (cell, misses so far): each stands for its cell
        self.target_cells = self.game.target_grid_cells()
        self.location = {c: i for i, c in enumerate(self.cells)}
        self.geometry = world_geometry(world, frame_param(self))
        self.policy_name = str(values["policy"])
        seed = int(values["seed"])
        policy = self._policy(values, seed)
        mode = str(values["mode"])
        self.rate_hz = float(values["rate_hz"])
        self.timeout = float(values["waypoint_timeout"])
        self.executor_name = str(values["executor"])
        per_second = self.rate_hz if mode == "rate" else 1.0
        self.simulation = Simulation(
            self.game, policy, MissingDetector(detector.step_model(values, per_second), seed)
        )
        self.stepper: Stepper[int, StepRecord] = Stepper(
            self.simulation,
            mode="rate" if mode == "rate" else "lockstep",
            max_steps=int(values["max_steps"]),
            ready=self._subscribed,
        )

        self._create_io(values)
        self.console = Console(self.get_logger(), self.waypoint_watch.topics[0])
        self.end = RunEnd(self, float(values["linger"]), self.diagnostics)
        self.create_service(Trigger, topics.SIM_RESET, self._on_reset)
        self.pub_map.publish(map_msg(self.geometry, grid.obstacles))
        self.continuous: ContinuousMode | None = None
        if mode == "continuous":
            self.continuous = continuous_mode.from_params(
                values,
                self.game,
                grid,
                self.geometry,
                policy=(self.policy_name, OneDrone(policy)),
                drones=[Drone("", self.game.agent_initial)],
            )
            self.outlets = continuous_mode.Outlets(
                self.geometry.frame,
                self.pub_clock,
                self.pub_truth,
                [self.pub_pose],
                [self.pub_det],
                str(values["detection_type"]),
            )
            self.create_timer(continuous_mode.wall_period(values), self._on_tick)
        else:
            period = 1.0 / self.rate_hz if mode == "rate" else self.timeout
            self.timer = self.create_timer(period, self._on_timer)
            self._act(self.stepper.start())
        self.get_logger().info(
            f"{world.grid.name}: {mode} mode, policy {self.policy_name}, "
            f"{len(self.cells)} free cells, following {self.executor_name or 'any publisher'}"
        )

    def _create_io(self, values: dict[str, Any]) -> None:
        """The topics: map, /clock, each step's messages, markers, waypoints, watches."""
        self.pub_map = qos.quiet_publisher(self, OccupancyGrid, topics.MAP, qos.LATCHED)
        # simulated time: /clock is each step's stamp, so use_sim_time nodes and tools agree
        self.pub_clock = qos.quiet_publisher(self, Clock, topics.CLOCK, qos.CLOCK)
        self.pub_pose = qos.quiet_publisher(self, PoseStamped, topics.AGENT_POSE, qos.STEP)
        # lockstep and rate: a PointStamped per step; continuous: detection_type's frames
        det_type = (
            continuous_mode.detection_type(values)
            if values["mode"] == "continuous"
            else PointStamped
        )
        self.pub_det = qos.quiet_publisher(self, det_type, topics.DETECTION, qos.STEP)
        self.pub_truth = qos.quiet_publisher(self, PoseStamped, topics.TARGET_TRUTH, qos.STEP)
        self.pub_status = qos.quiet_publisher(self, DiagnosticStatus, topics.SIM_STATUS, qos.STEP)
        self.markers = (
            MarkerStream(
                self,
                qos.quiet_publisher(self, MarkerArray, topics.MARKERS, qos.STEP),
                float(values["markers_rate_hz"]),
            )
            if bool(values["truth_marker"])
            else None
        )
        self.diagnostics = Diagnostics(self)
        self.create_subscription(PoseStamped, topics.WAYPOINT, self._on_waypoint, qos.STEP)
        self.waypoint_watch = PublisherWatch(self, [topics.WAYPOINT], [self.executor_name])
        # another simulator (or anyone) publishing this one's per-step topics: named
        self.rival_watch = PublisherWatch(
            self, [topics.AGENT_POSE, topics.DETECTION, topics.TARGET_TRUTH], [self.get_name()]
        )

    def _policy(self, values: dict[str, Any], seed: int) -> Any:
        """The target's policy of the parameters (a counterexample's file read here)."""
        cex_path = values["counterexample"]
        tree = load_counterexample(cex_path, self.game) if cex_path else None
        return make_policy(
            self.policy_name,
            self.game,
            seed,
            [divmod(c, self.grid.cols) for c in self.cells],
            goal_label=str(values["goal_label"]),
            goal=(
                self._goal_locations([int(c) for c in values["goal_cells"]])
                if self.policy_name == "goal"
                else ()
            ),
            counterexample=tree,
            target_coords=target_coords(self.game, self.grid.cols),
        )

    def _goal_locations(self, cells: list[int]) -> list[int]:
        """The target locations of ``cells`` (in a game with misses, every copy)."""
        bad = [c for c in cells if c not in self.location]
        if bad:
            raise InputError(f"goal_cells: cell {bad[0]} is not a free cell of the world")
        wanted = set(cells)
        return [t for t, c in enumerate(self.target_cells) if c in wanted]

    # -- publishing ---------------------------------------------------------------
    def _publish_step(self, message: str = "") -> None:
        r = self.stepper.record
        g = self.geometry
        cell, target_cell = self.cells, self.target_cells
        # simulated time: step k is k seconds in lockstep, k / rate_hz at a rate
        rate = self.stepper.mode == "rate"
        self.pub_clock.publish(
            Clock(clock=seconds_stamp(r.step / self.rate_hz) if rate else step_stamp(r.step))
        )
        self.pub_pose.publish(pose_msg(g, cell[r.agent], r.step))
        self.pub_truth.publish(pose_msg(g, target_cell[r.target], r.step))
        if self.markers is not None:
            step, target = r.step, target_cell[r.target]
            self.markers.offer(lambda: [truth_markers(g, step, target)])
        seen = None if r.seen is None else target_cell[r.seen]
        self.pub_det.publish(detection_msg(g, r.step, seen))
        self._publish_status(message)

    def _detector_counts(self) -> dict[str, int]:
        det = self.simulation.detector
        return {} if det is None else det.counts()

    def _publish_status(self, message: str = "") -> None:
        st = self.stepper
        r = st.record
        counters = st.counters
        foreign, rivals = self.foreign(), self.rivals()
        values: dict[str, Any] = {
            "step": r.step,
            "agent": self.cells[r.agent],
            "target": self.target_cells[r.target],
            "target_misses": self.game.misses_of(r.target),
            "seen": "" if r.seen is None else self.target_cells[r.seen],
            "mode": st.mode,
            "policy": self.policy_name,
            "illegal_waypoints": counters["illegal"],
            "missed_waypoints": counters["missed"],
            "stale_waypoints": counters["stale"],
            "malformed_waypoints": counters["malformed"],
            "foreign_waypoints": counters["foreign"],
            "foreign_publishers": " ".join(foreign),
            "other_publishers": " ".join(rivals),
            "resets": counters["resets"],
            "replay_deviations": getattr(self.simulation.policy, "deviations", 0),
            **self._detector_counts(),
            "done": st.done,
        }
        level = WARN if message or foreign or rivals else 0
        status = to_status(self.get_name(), values, level=level, message=message)
        self._status(status, foreign, rivals)

    def _status(self, status: DiagnosticStatus, foreign: list[str], rivals: list[str]) -> None:
        """Publish the status (and on ``/diagnostics``); say the strangers it warns of."""
        self.pub_status.publish(status)
        self.diagnostics.update(status)
        self.console.strangers(foreign, rivals)

    def _act(self, out: Outcome) -> None:
        """Publish what the stepping protocol asks for."""
        out.carry_out(
            self.get_logger(), self.stepper.step, self._publish_step, self._publish_status
        )
        if out.finished:
            self.end.reached()

    # -- continuous mode ------------------------------------------------------------
    def _on_tick(self) -> None:
        """A tick of the continuous run: publish what it produced."""
        assert self.continuous is not None
        tick = continuous_mode.carry_tick(
            self.continuous,
            self.outlets,
            self.get_logger().info,
            self._continuous_status,
            self.end.reached,
        )
        if tick is not None and tick.status is not None and self.markers is not None:
            g, cell, stamp = self.geometry, tick.truth.cell, seconds_stamp(tick.time)
            self.markers.offer(lambda: [restamp(truth_markers(g, 0, cell), stamp)])

    def _continuous_status(self, status: Status) -> None:
        foreign, rivals = self.foreign(), self.rivals()
        message = continuous_mode.status_message(self.get_name(), status, foreign, rivals)
        self._status(message, foreign, rivals)

    def fault_counts(self) -> dict[str, int]:
        """The run's fault counts by kind, named as in the status."""
        if self.continuous is not None:
            return self.continuous.faults()
        return self.stepper.faults()

    @property
    def finished(self) -> bool:
        """Whether the run is done and the node may leave (:class:`RunEnd`)."""
        return self.end.over()

    # -- stepping -----------------------------------------------------------------
    def _subscribed(self) -> bool:
        """Whether the run may start: enough status subscribers and the ``wait_nodes``.

        The status needs ``wait_subscribers`` subscribers, and every node named in
        ``wait_nodes`` must subscribe to each per-step topic of the simulator, with every
        subscription the graph lists there matched (:func:`subscribers_waiting`). What
        it waits for is logged every 5 s.
        """
        count, least = self.pub_status.get_subscription_count(), self.wait_subscribers
        waiting = f"{self.pub_status.topic_name}: {count} of {least} subscribers"
        if count >= least:
            waiting = ""
        for pub in (self.pub_status, self.pub_pose, self.pub_det, self.pub_truth):
            if waiting or not self.wait_nodes:
                break
            listed = [
                (i.node_name, qos.may_match(pub.qos_profile, i.qos_profile))
                for i in self.get_subscriptions_info_by_topic(pub.topic_name)
            ]
            why = subscribers_waiting(self.wait_nodes, listed, pub.get_subscription_count())
            waiting = f"{pub.topic_name}: {why}" if why else ""
        if waiting:
            self.get_logger().info(f"step 0 held: {waiting}", throttle_duration_sec=5.0)
        return not waiting

    def rivals(self) -> list[str]:
        """Other publishers of the simulator's own topics (a second simulator)."""
        return self.rival_watch.others()

    def foreign(self) -> list[str]:
        """Nodes other than the followed executor publishing waypoints (looked up 5 Hz)."""
        return self.waypoint_watch.others()

    def _on_timer(self) -> None:
        self._act(self.stepper.tick())
        if self.stepper.mode == "lockstep":
            self.timer.reset()

    def _on_waypoint(self, msg: PoseStamped) -> None:
        if self.continuous is not None:
            refused = continuous_mode.take_setpoint(
                self.continuous, msg, self.geometry, foreign=self.foreign()
            )
            if refused:
                self.get_logger().warning(refused, throttle_duration_sec=2.0)
            return
        try:
            step, cell = pose_cell(self.geometry, msg)
        except MessageError as exc:
            self._act(self.stepper.malformed(str(exc)))
            return
        before = self.stepper.step
        out = self.stepper.waypoint_for(step, self.location.get(cell), foreign=bool(self.foreign()))
        self._act(out)
        if self.stepper.step != before and self.stepper.mode == "lockstep":
            self.timer.reset()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.end.resumed()
        if self.continuous is not None:
            self.continuous.reset()
        else:
            self._act(self.stepper.reset())
        response.success = True
        response.message = "back at step 0"
        return response


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run surveillance_sim sim_node``."""
    return run_simulator(SimNode, args, (InputError,), table=(*TABLE, FRAME_ID), summary=SUMMARY)


if __name__ == "__main__":
    sys.exit(main())
