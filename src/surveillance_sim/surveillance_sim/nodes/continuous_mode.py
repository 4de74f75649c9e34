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
from typing import TYPE_CHECKING, Any

from geometry_msgs.msg import PointStamped, PoseStamped
from rosgraph_msgs.msg import Clock

from surveillance_msgs_py.grid import MessageError
from surveillance_msgs_py.markers import truth_markers
from surveillance_msgs_py.param_table import Param
from surveillance_msgs_py.robot import plane_position, restamp, seconds_stamp
from surveillance_msgs_py.status import WARN, to_status
from surveillance_sim.simulator.continuous import ContinuousRun, Flight, OneDrone, Sensor
from surveillance_sim.simulator.simulated_game import TargetPolicy

if TYPE_CHECKING:
    from surveillance_sim.nodes.sim_node import SimNode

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


class Continuous:
    """The continuous simulation's inputs and outputs (module docstring)."""

    def __init__(self, node: SimNode, values: dict[str, Any], policy: TargetPolicy) -> None:
        self.node = node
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
            OneDrone(policy),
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
        )
        self.tick_seconds = 1.0 / float(values["pose_rate_hz"])
        rtf = float(values["real_time_factor"])
        self.duration = float(values["duration"])
        self.altitude = 0.0
        self.counts = dict.fromkeys(("goals", "malformed", "foreign", "resets", "sightings"), 0)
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
        for _, t, x, y, yaw in sample.poses:
            msg = PoseStamped()
            msg.header.frame_id = g.frame
            msg.header.stamp = seconds_stamp(t)
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, self.altitude
            msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
            node.pub_pose.publish(msg)
        for _, stamp, x, y in sample.sightings:
            msg = PointStamped()
            msg.header.frame_id = g.frame
            msg.header.stamp = seconds_stamp(stamp)
            msg.point.x, msg.point.y, msg.point.z = x, y, 1.0
            node.pub_det.publish(msg)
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

    def waypoint(self, msg: PoseStamped, *, foreign: bool) -> None:
        """A setpoint: the drone's goal from now on (refused from a foreign publisher)."""
        if foreign:
            self.counts["foreign"] += 1
            self.warning = "setpoint refused: a publisher other than the executor"
            return
        try:
            frame, x, y = plane_position(msg)
            if frame != self.node.geometry.frame:
                raise MessageError(f"header.frame_id: expected '{self.node.geometry.frame}'")
            self.node.geometry.cell_at(x, y, "pose.position")
        except MessageError as exc:
            self.counts["malformed"] += 1
            self.warning = f"malformed setpoint: {exc}"
            self.node.get_logger().warning(self.warning, throttle_duration_sec=2.0)
            return
        self.counts["goals"] += 1
        self.altitude = msg.pose.position.z if math.isfinite(msg.pose.position.z) else 0.0
        self.run.set_goal(x, y)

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
            "agent": cells[run.drone_at],
            "agent_x": f"{run.drone[0]:.3f}",
            "agent_y": f"{run.drone[1]:.3f}",
            "target": cells[run.target_at],
            "target_x": f"{run.target[0]:.3f}",
            "target_y": f"{run.target[1]:.3f}",
            "seen": "" if self.seen is None else cells[self.seen],
            "policy": node.policy_name,
            "goals": self.counts["goals"],
            "sightings": self.counts["sightings"],
            "malformed_waypoints": self.counts["malformed"],
            "foreign_waypoints": self.counts["foreign"],
            "foreign_publishers": " ".join(node.foreign()),
            "other_publishers": " ".join(node.rival_watch.others()),
            "resets": self.counts["resets"],
            "done": self.done,
        }
        level = WARN if self.warning or values["foreign_publishers"] else 0
        level = WARN if values["other_publishers"] else level
        status = to_status(node.get_name(), values, level=level, message=self.warning)
        self.warning = ""
        node.pub_status.publish(status)
        node.diagnostics.update(status)
