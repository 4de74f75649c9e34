"""``team_sim_node``: the headless simulator of a team, one drone a region, in lockstep.

Loads a world with ``regions`` and simulates one drone per region (its start and its
moves inside its area, as the region's game has them: a geofence) and one target over
the whole map (:class:`~surveillance_sim.simulator.team_simulation.TeamSimulation`).
Each drone lives in its own namespace (``drones``, default ``drone_<region>``): per
step the simulator publishes ``/<drone>/surveillance/agent/pose`` and
``/<drone>/surveillance/detection`` and hears ``/<drone>/surveillance/agent/waypoint``;
the target's truth, the status, ``/clock`` and the regions (latched
``surveillance/team/regions``: each region cell holds its drone's index in ``drones``,
for reports and views) are the team's. A step ends when every
drone's waypoint is in, or at ``waypoint_timeout`` (the protocol is
:class:`~surveillance_sim.simulator.team_simulation.TeamWaypoints`, ROS-free). A
waypoint from a node other than the drone's executor is refused and counted.

``mode:=continuous`` flies the drones in continuous time and space instead, each with
its own flight controller and detector (``sim_node``'s continuous mode and parameters,
:mod:`~surveillance_sim.nodes.continuous_mode`, for the whole team): each drone's pose
stream and sightings go to its namespace, the latest setpoint of each drone's executor
is where it flies, and a setpoint outside the drone's area is refused (counted as
``illegal_waypoints:<drone>``).

After ``max_steps`` steps (``duration`` simulated seconds in ``mode:=continuous``) the
run is done and the node exits 0 once its subscribers have its last messages
(:mod:`~surveillance_sim.nodes.ending`), saying its fault counts.
"""

from __future__ import annotations

import functools
import re
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import (
    detection_msg,
    map_msg,
    pose_cell,
    pose_msg,
    regions_msg,
)
from surveillance_msgs_py.diagnostics import Diagnostics
from surveillance_msgs_py.graph import PublisherWatch
from surveillance_msgs_py.grid import MessageError, step_stamp
from surveillance_msgs_py.param_table import FRAME_ID, Param
from surveillance_msgs_py.params import declare_params, frame_param
from surveillance_msgs_py.status import WARN, to_status
from surveillance_sim.nodes import continuous_mode, detector
from surveillance_sim.nodes.console import Console
from surveillance_sim.nodes.ending import LINGER, RunEnd, run_simulator
from surveillance_sim.simulator.continuous_mode import ContinuousMode, Drone, Status
from surveillance_sim.simulator.lockstep import Outcome, Stepper
from surveillance_sim.simulator.team_simulation import (
    TEAM_POLICIES,
    Joint,
    TeamRecord,
    TeamTarget,
    TeamWaypoints,
    team_simulation,
)
from surveillance_synth.check.composition import region_games
from surveillance_synth.formats.errors import InputError
from surveillance_synth.runtime.region_execution import RegionLayout, area_moves
from surveillance_synth.runtime.world_params import load_world, world_geometry, world_params

WORLD_HELP = "surveillance-world/1 file with regions (one drone a region; required)."
#: A drone's namespace: ROS name tokens, '/'-separated.
NAMESPACE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")

PARAMS = (
    Param(
        "drones",
        [""],
        "The drones' namespaces, one a region in order; [''] names them drone_<region>.",
    ),
    Param("margin", 0, "Cells a drone may fly beyond its region (as its strategy's game).", 0),
    Param("policy", "evasive", "Target policy.", choices=TEAM_POLICIES),
    Param(
        "mode",
        "lockstep",
        "'lockstep' (a step when every drone answered) or 'continuous'.",
        choices=("lockstep", "continuous"),
    ),
    Param("seed", 0, "Seed of the target policy's random choices.", 0),
    Param("max_steps", 0, "End the run after this many steps (the node exits); 0: never.", 0),
    LINGER,
    Param("waypoint_timeout", 2.0, "Seconds to wait for every drone's waypoint.", 0.01, 3600.0),
    Param(
        "wait_subscribers", 0, "Hold step 0 until the status has this many subscribers.", 0, 1000
    ),
)


#: Every parameter of the node, in the order ``--help`` lists them.
TABLE = (*world_params(WORLD_HELP), *PARAMS, *detector.PARAMS, *continuous_mode.PARAMS)

SUMMARY = """\
The headless simulator of a team: one drone a region, each in its own namespace, and
one target over the whole map. A step ends when every drone's waypoint is in (or at
waypoint_timeout); mode:=continuous flies the drones in continuous time and space."""


def drone_names(values: dict[str, Any], regions: list[str]) -> list[str]:
    """The drones' namespaces (parameter ``drones``; by default ``drone_<region>``)."""
    names = [str(n) for n in values["drones"] if str(n)] or [f"drone_{r}" for r in regions]
    if len(names) != len(regions) or not all(NAMESPACE.fullmatch(n) for n in names):
        raise InputError(f"drones: expected {len(regions)} namespaces (one a region), got {names}")
    return names


class TeamSimNode(Node):
    """The team's simulator: drones in their namespaces, one target, one truth."""

    def __init__(self, **options: Any) -> None:
        super().__init__("team_sim_node", **options)
        values = declare_params(self, TABLE)
        mode = str(values["mode"])
        world = load_world(values, team=True)
        if world is None or not world.regions:
            raise InputError("world: the team simulator needs a world with regions")
        games = region_games(world, world.regions, int(values["margin"]))
        self.names = names = drone_names(values, [rg.name for rg in games])
        self.grid = grid = world.grid
        self.geometry = world_geometry(world, frame_param(self))
        layouts = [RegionLayout.of(rg.game) for rg in games]
        moves = [area_moves(rg.game, lay) for lay, rg in zip(layouts, games, strict=True)]
        starts = [lay.area[rg.game.agent_initial] for lay, rg in zip(layouts, games, strict=True)]
        self.policy_name = str(values["policy"])
        self.sim = team_simulation(
            grid,
            starts,
            moves,
            self.policy_name,
            int(values["seed"]),
            # the world's own game: its target's locations may have misses
            game=world.to_game() if world.team is None else None,
            misses=detector.step_model(values),
        )
        self.game, self.free = self.sim.game, grid.free
        self.target_cells = self.game.target_grid_cells()
        self.location = {c: i for i, c in enumerate(self.free)}
        self.wait_subscribers = int(values["wait_subscribers"])
        self.stepper: Stepper[Joint, TeamRecord] = Stepper(
            self.sim, max_steps=int(values["max_steps"]), ready=self._ready
        )
        self.team = TeamWaypoints(self.stepper, self.sim)
        self._create_io(
            continuous_mode.detection_type(values) if mode == "continuous" else PointStamped
        )
        self.console = Console(self.get_logger(), f"<drone>/{topics.WAYPOINT}")
        self.end = RunEnd(self, float(values["linger"]), self.diagnostics)
        self.pub_map.publish(map_msg(self.geometry, grid.obstacles))
        cells = [world.regions[rg.name] for rg in games]  # in the drones' order
        self.pub_regions.publish(regions_msg(self.geometry, grid.obstacles, cells))
        self.continuous: ContinuousMode | None = None
        if mode == "continuous":
            drones = [
                Drone(n, self.location[s], frozenset(lay.area))
                for n, s, lay in zip(names, starts, layouts, strict=True)
            ]
            target = TeamTarget(
                self.game,
                self.policy_name,
                int(values["seed"]),
                self.sim.coords,
                self.sim.target_coords,
            )
            self.continuous = continuous_mode.from_params(
                values,
                self.game,
                grid,
                self.geometry,
                policy=(self.policy_name, target),
                drones=drones,
            )
            self.outlets = continuous_mode.Outlets(
                self.geometry.frame,
                self.pub_clock,
                self.pub_truth,
                self.pub_pose,
                self.pub_det,
                str(values["detection_type"]),
            )
            self.create_timer(continuous_mode.wall_period(values), self._on_tick)
        else:
            self.timer = self.create_timer(float(values["waypoint_timeout"]), self._on_timer)
            self._act(self.stepper.start())
        self.get_logger().info(
            f"{grid.name}: {len(names)} drones ({', '.join(names)}), {mode}, "
            f"policy {self.policy_name}"
        )

    def _create_io(self, det_type: type) -> None:
        """The team's topics and each drone's, in its namespace (detections of ``det_type``)."""
        self.pub_map = qos.quiet_publisher(self, OccupancyGrid, topics.MAP, qos.LATCHED)
        self.pub_regions = qos.quiet_publisher(
            self, OccupancyGrid, topics.TEAM_REGIONS, qos.LATCHED
        )
        self.pub_clock = qos.quiet_publisher(self, Clock, topics.CLOCK, qos.CLOCK)
        self.pub_truth = qos.quiet_publisher(self, PoseStamped, topics.TARGET_TRUTH, qos.STEP)
        self.pub_status = qos.quiet_publisher(self, DiagnosticStatus, topics.SIM_STATUS, qos.STEP)
        self.diagnostics = Diagnostics(self)
        self.pub_pose, self.pub_det, self.watch = [], [], []
        for i, name in enumerate(self.names):
            base = f"/{name}"
            self.pub_pose.append(
                qos.quiet_publisher(self, PoseStamped, f"{base}/{topics.AGENT_POSE}", qos.STEP)
            )
            self.pub_det.append(
                qos.quiet_publisher(self, det_type, f"{base}/{topics.DETECTION}", qos.STEP)
            )
            topic = f"{base}/{topics.WAYPOINT}"
            self.create_subscription(
                PoseStamped, topic, functools.partial(self._on_waypoint, i), qos.STEP
            )
            self.watch.append(PublisherWatch(self, [topic], [f"{base}/executor_node"]))

    def foreign(self) -> list[str]:
        """Nodes other than the drones' executors publishing their waypoints."""
        return [n for w in self.watch for n in w.others()]

    def _ready(self) -> bool:
        return self.pub_status.get_subscription_count() >= self.wait_subscribers

    def _publish_step(self, message: str = "") -> None:
        r = self.stepper.record
        g, free = self.geometry, self.free
        self.pub_clock.publish(Clock(clock=step_stamp(r.step)))
        for i, (drone, seen) in enumerate(zip(r.drones, r.seen, strict=True)):
            self.pub_pose[i].publish(pose_msg(g, free[drone], r.step))
            where = None if seen is None else self.target_cells[seen]
            self.pub_det[i].publish(detection_msg(g, r.step, where))
        self.pub_truth.publish(pose_msg(g, self.target_cells[r.target], r.step))
        self._publish_status(message)

    def _publish_status(self, message: str = "") -> None:
        st, team, r = self.stepper, self.team, self.stepper.record
        values: dict[str, Any] = {
            "step": r.step,
            "target": self.target_cells[r.target],
            "target_misses": self.game.misses_of(r.target),
            "seen": "" if r.team_seen is None else self.target_cells[r.team_seen],
            "drones": " ".join(self.names),
            "stale_waypoints": st.counters["stale"],
            "done": st.done,
        }
        for i, name in enumerate(self.names):
            values[f"agent:{name}"] = self.free[r.drones[i]]
            values[f"illegal_waypoints:{name}"] = team.illegal[i]
            values[f"missed_waypoints:{name}"] = team.missed[i]
            values[f"repeated_waypoints:{name}"] = team.repeated[i]
            values[f"foreign_waypoints:{name}"] = team.foreign[i]
            for key, n in self.sim.detectors[i].counts().items():
                values[f"{key}:{name}"] = n
        status = to_status(self.get_name(), values, level=WARN if message else 0, message=message)
        self.pub_status.publish(status)
        self.diagnostics.update(status)

    def _act(self, out: Outcome) -> None:
        out.carry_out(
            self.get_logger(), self.stepper.step, self._publish_step, self._publish_status
        )
        if out.publish_step:
            self.timer.reset()
        if out.finished:
            self.end.reached()

    def _on_tick(self) -> None:
        """A tick of the continuous run: publish what it produced."""
        assert self.continuous is not None
        continuous_mode.carry_tick(
            self.continuous,
            self.outlets,
            self.get_logger().info,
            self._continuous_status,
            self.end.reached,
        )

    def _continuous_status(self, status: Status) -> None:
        foreign = self.foreign()
        message = continuous_mode.status_message(self.get_name(), status, foreign, [])
        self.pub_status.publish(message)
        self.diagnostics.update(message)
        self.console.strangers(foreign, [])

    def fault_counts(self) -> dict[str, int]:
        """The run's fault counts by kind and drone, named as in the status."""
        if self.continuous is not None:
            return self.continuous.faults()
        return self.team.faults(self.names)

    @property
    def finished(self) -> bool:
        """Whether the run is done and the node may leave (:class:`RunEnd`)."""
        return self.end.over()

    def _on_timer(self) -> None:
        self._act(self.team.timeout())

    def _on_waypoint(self, drone: int, msg: PoseStamped) -> None:
        if self.continuous is not None:
            foreign = self.watch[drone].others()
            refused = continuous_mode.take_setpoint(
                self.continuous, msg, self.geometry, foreign=foreign, drone=drone
            )
            if refused:
                self.get_logger().warning(refused, throttle_duration_sec=2.0)
            return
        if self.watch[drone].others():
            self._act(self.team.stranger(drone, self.names[drone]))
            return
        try:
            step, cell = pose_cell(self.geometry, msg)
        except MessageError as exc:
            self._act(self.stepper.malformed(f"{self.names[drone]}: {exc}"))
            return
        self._act(self.team.offer(drone, step, self.location.get(cell)))


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run surveillance_sim team_sim_node``."""
    return run_simulator(
        TeamSimNode, args, (InputError,), table=(*TABLE, FRAME_ID), summary=SUMMARY
    )


if __name__ == "__main__":
    sys.exit(main())
