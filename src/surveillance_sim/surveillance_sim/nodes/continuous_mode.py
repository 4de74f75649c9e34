"""``sim_node``'s ``mode:=continuous``: a stand-in for Gazebo and a flight controller.

A thin adapter around :class:`~surveillance_sim.simulator.continuous.ContinuousRun`
(ROS-free, tested in process): every tick it runs ``1 / pose_rate_hz`` simulated
seconds and publishes what happened, stamped with simulated time: ``/clock``, the
drone's pose, the detector's sightings (only when it sees the target, ``latency``
after the sample, stamped with the sample's time), the target's truth and its marker;
the status twice a second. The latest setpoint on ``surveillance/agent/waypoint`` is
where the drone flies (and holds); only the followed executor's are taken. The wall
runs at ``real_time_factor`` times simulated time (0: as fast as the timer goes).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from geometry_msgs.msg import PointStamped, PoseStamped
from rosgraph_msgs.msg import Clock

from surveillance_msgs_py.grid import MessageError
from surveillance_msgs_py.markers import truth_markers
from surveillance_msgs_py.param_table import Param
from surveillance_msgs_py.robot import plane_position, restamp, seconds_stamp
from surveillance_msgs_py.status import WARN, to_status
from surveillance_sim.simulator.continuous import ContinuousRun, Flight, RunPolicy, Sensor

if TYPE_CHECKING:
    from surveillance_sim.nodes.sim_node import SimNode
    from surveillance_sim.nodes.team_sim_node import TeamSimNode

#: The simulator's parameters for ``mode:=continuous``.
PARAMS = (
    Param("drone_max_speed", 2.0, "continuous: the drone's top speed, m/s.", 0.001, 1000.0),
    Param("drone_max_accel", 2.0, "continuous: the drone's top acceleration, m/s2.", 0.001, 1e4),
    Param("target_speed_mps", 0.25, "continuous: the target's speed, m/s.", 0.001, 1000.0),
    Param("pose_rate_hz", 50.0, "continuous: poses (and simulation ticks) a second.", 1.0, 1000.0),
    Param(
        "real_time_factor",
        1.0,
        "continuous: simulated seconds a wall second (0: as fast as it goes).",
        0.0,
        1000.0,
    ),
    Param("detection_rate_hz", 10.0, "continuous: detector samples a second.", 0.1, 1000.0),
    Param("detection_latency", 0.05, "continuous: seconds from sample to message.", 0.0, 60.0),
    Param("detection_noise", 0.0, "continuous: detection position noise (sigma, m).", 0.0, 100.0),
    Param(
        "duration", 0.0, "continuous: stop after this many simulated seconds; 0: never.", 0.0, 1e9
    ),
)

#: Status messages a simulated second.
STATUS_RATE_HZ = 2.0


@dataclass
class DroneIO:
    """One drone's side of a continuous run: its publishers and where it may fly.

    ``name``: its name in the status ('' for the one drone of ``sim_node``, whose keys
    are unsuffixed); ``start``: its location; ``area``: the map cells its setpoints may
    be in (a region drone's geofence; None: any free cell).
    """

    name: str
    start: int
    pose: Any
    detection: Any
    area: frozenset[int] | None = None
    counts: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(("goals", "malformed", "foreign", "illegal"), 0)
    )


class Continuous:
    """The continuous simulation's inputs and outputs (module docstring).

    ``drones``: one :class:`DroneIO` a drone (a team's, or ``sim_node``'s one);
    ``policy``: the target's, which sees every drone.
    """

    def __init__(
        self,
        node: SimNode | TeamSimNode,
        values: dict[str, Any],
        policy: RunPolicy,
        drones: Sequence[DroneIO],
    ) -> None:
        self.node = node
        self.drones = list(drones)
        g, game, cells = node.geometry, node.game, node.cells
        location = node.location

        def locate(x: float, y: float) -> int | None:
            try:
                return location.get(g.cell_at(x, y))
            except MessageError:
                return None

        grid = node.grid
        neighbours = [[location[n] for n in grid.neighbours(c)] for c in cells]
        self.run = ContinuousRun(
            game,
            policy,
            centre=lambda loc: g.centre(cells[loc]),
            locate=locate,
            neighbours=neighbours,
            cell_size=g.cell_size,
            target_speed=float(values["target_speed_mps"]),
            flight=Flight(float(values["drone_max_speed"]), float(values["drone_max_accel"])),
            sensor=Sensor(
                float(values["detection_rate_hz"]),
                float(values["detection_latency"]),
                float(values["detection_noise"]),
            ),
            pose_rate_hz=float(values["pose_rate_hz"]),
            seed=int(values["seed"]),
            starts=[d.start for d in self.drones],
        )
        self.tick_seconds = 1.0 / float(values["pose_rate_hz"])
        rtf = float(values["real_time_factor"])
        self.duration = float(values["duration"])
        self.altitude = [0.0] * len(self.drones)
        self.counts = dict.fromkeys(("resets", "sightings"), 0)
        self.seen: int | None = None
        self.done = False
        self._status_at = -math.inf
        self.warning = ""
        node.create_timer(self.tick_seconds / rtf if rtf > 0 else 0.001, self._tick)

    def _tick(self) -> None:
        if self.done:
            return
        node, run = self.node, self.run
        sample = run.advance(self.tick_seconds)
        g, cells = node.geometry, node.cells
        now = seconds_stamp(run.time)
        node.pub_clock.publish(Clock(clock=now))
        for i, t, x, y, yaw in sample.poses:
            msg = PoseStamped()
            msg.header.frame_id = g.frame
            msg.header.stamp = seconds_stamp(t)
            msg.pose.position.x, msg.pose.position.y = x, y
            msg.pose.position.z = self.altitude[i]
            msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
            self.drones[i].pose.publish(msg)
        for i, stamp, x, y in sample.sightings:
            msg = PointStamped()
            msg.header.frame_id = g.frame
            msg.header.stamp = seconds_stamp(stamp)
            msg.point.x, msg.point.y, msg.point.z = x, y, 1.0
            self.drones[i].detection.publish(msg)
            self.counts["sightings"] += 1
            self.seen = run.target_at
        _, target, tx, ty = sample.truth
        truth = PoseStamped()
        truth.header.frame_id = g.frame
        truth.header.stamp = now
        truth.pose.position.x, truth.pose.position.y = tx, ty
        truth.pose.orientation.w = 1.0
        node.pub_truth.publish(truth)
        if run.time - self._status_at >= 1.0 / STATUS_RATE_HZ:
            self._status_at = run.time
            if node.markers is not None:
                node.markers.offer(lambda: [restamp(truth_markers(g, 0, cells[target]), now)])
            self.publish_status()
        if self.duration and run.time >= self.duration:
            self.done = True
            node.get_logger().info(f"finished after {run.time:.1f} simulated seconds")
            self.publish_status()

    def waypoint(self, msg: PoseStamped, *, foreign: bool, drone: int = 0) -> None:
        """A setpoint: ``drone``'s goal from now on (not a stranger's, nor out of its area)."""
        io = self.drones[drone]
        who = f"{io.name}: " if io.name else ""
        if foreign:
            io.counts["foreign"] += 1
            self.warning = f"{who}setpoint refused: a publisher other than the executor"
            return
        try:
            frame, x, y = plane_position(msg)
            if frame != self.node.geometry.frame:
                raise MessageError(f"header.frame_id: expected '{self.node.geometry.frame}'")
            cell = self.node.geometry.cell_at(x, y, "pose.position")
        except MessageError as exc:
            io.counts["malformed"] += 1
            self.warning = f"{who}malformed setpoint: {exc}"
            self.node.get_logger().warning(self.warning, throttle_duration_sec=2.0)
            return
        if io.area is not None and cell not in io.area:
            io.counts["illegal"] += 1
            self.warning = f"{who}setpoint refused: cell {cell} is outside the drone's area"
            self.node.get_logger().warning(self.warning, throttle_duration_sec=2.0)
            return
        io.counts["goals"] += 1
        z = msg.pose.position.z
        self.altitude[drone] = z if math.isfinite(z) else 0.0
        self.run.set_goal(x, y, drone)

    def reset(self) -> None:
        """Back to the initial state, simulated time 0."""
        self.counts["resets"] += 1
        self.run.reset()
        self.done = False
        self._status_at = -math.inf

    def publish_status(self) -> None:
        """The simulator's status on time: where everything is, counters."""
        node, run = self.node, self.run
        cells = node.cells
        values: dict[str, Any] = {
            "time": f"{run.time:.3f}",
            "mode": "continuous",
            "target": cells[run.target_at],
            "target_x": f"{run.target[0]:.3f}",
            "target_y": f"{run.target[1]:.3f}",
            "seen": "" if self.seen is None else cells[self.seen],
            "policy": node.policy_name,
            "sightings": self.counts["sightings"],
            "foreign_publishers": " ".join(node.foreign()),
            "other_publishers": " ".join(node.rivals()),
            "resets": self.counts["resets"],
            "done": self.done,
        }
        if any(io.name for io in self.drones):
            values["drones"] = " ".join(io.name for io in self.drones)
        for io, flying in zip(self.drones, run.drones, strict=True):
            on = f":{io.name}" if io.name else ""
            values[f"agent{on}"] = cells[flying.at]
            values[f"agent_x{on}"] = f"{flying.position[0]:.3f}"
            values[f"agent_y{on}"] = f"{flying.position[1]:.3f}"
            values[f"goals{on}"] = io.counts["goals"]
            values[f"malformed_waypoints{on}"] = io.counts["malformed"]
            values[f"foreign_waypoints{on}"] = io.counts["foreign"]
            if io.area is not None:
                values[f"illegal_waypoints{on}"] = io.counts["illegal"]
        level = WARN if self.warning or values["foreign_publishers"] else 0
        level = WARN if values["other_publishers"] else level
        status = to_status(node.get_name(), values, level=level, message=self.warning)
        self.warning = ""
        node.pub_status.publish(status)
        node.diagnostics.update(status)
