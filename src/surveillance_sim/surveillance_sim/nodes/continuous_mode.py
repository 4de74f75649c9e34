"""``sim_node``'s ``mode:=continuous`` in messages: a stand-in for Gazebo and a flight controller.

The simulation and its rules are :class:`~surveillance_sim.simulator.continuous_mode.ContinuousMode`
(ROS-free, tested in process); this module only translates. Every tick the host node
runs ``1 / pose_rate_hz`` simulated seconds and publishes what the tick produced
(:class:`Outlets`), stamped with simulated time: ``/clock``, the drone's pose, the
detector's frames (``latency`` after the sample, stamped with the sample's time, as
``detection_type`` says: :mod:`~surveillance_sim.nodes.detector`), the target's truth
and its marker; the status twice a second (:func:`status_message`). The latest
setpoint on ``surveillance/agent/waypoint`` is where the drone flies (and holds); only
the followed executor's are taken (:func:`take_setpoint`). The target waits at its
initial cell until every drone's executor has had a setpoint taken. The wall runs at
``real_time_factor`` times simulated time (0: as fast as the timer goes). At
``duration`` simulated seconds after the start the run ends.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.publisher import Publisher
from rosgraph_msgs.msg import Clock

from surveillance_msgs_py.grid import GridGeometry, MessageError
from surveillance_msgs_py.param_table import Param
from surveillance_msgs_py.robot import plane_position, seconds_stamp
from surveillance_msgs_py.status import WARN, to_status
from surveillance_sim.nodes import detector
from surveillance_sim.simulator.continuous import ContinuousRun, Flight, RunPolicy, Sensor
from surveillance_sim.simulator.continuous_mode import ContinuousMode, Drone, Status, Tick
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.gridworld import GridWorld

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
    detector.TYPE_PARAM,
    Param(
        "duration",
        0.0,
        "continuous: end the run this many simulated seconds after it started (its "
        "executors' first setpoints; the node exits); 0: never.",
        0.0,
        1e9,
    ),
)


def from_params(
    values: Mapping[str, Any],
    game: SurveillanceGame,
    grid: GridWorld,
    geometry: GridGeometry,
    *,
    policy: tuple[str, RunPolicy],
    drones: Sequence[Drone],
) -> ContinuousMode:
    """The continuous run of ``game`` (on ``grid``, placed by ``geometry``) the parameters ask for.

    ``policy``: the target policy's name and the policy; ``drones``: one a drone.
    """
    cells = game.grid_cells()
    location = {c: i for i, c in enumerate(cells)}
    target_place = [location[c] for c in game.target_grid_cells()]

    def locate(x: float, y: float) -> int | None:
        try:
            return location.get(geometry.cell_at(x, y))
        except MessageError:
            return None

    run = ContinuousRun(
        game,
        policy[1],
        centre=lambda loc: geometry.centre(cells[loc]),
        locate=locate,
        neighbours=[[location[n] for n in grid.neighbours(c)] for c in cells],
        cell_size=geometry.cell_size,
        target_speed_mps=float(values["target_speed_mps"]),
        flight=Flight(float(values["drone_max_speed"]), float(values["drone_max_accel"])),
        sensor=Sensor(
            float(values["detection_rate_hz"]),
            float(values["detection_latency"]),
            float(values["detection_noise"]),
        ),
        pose_rate_hz=float(values["pose_rate_hz"]),
        seed=int(values["seed"]),
        starts=[d.start for d in drones],
        target_place=target_place,
        misses=detector.time_model(values),
    )
    return ContinuousMode(
        run,
        drones,
        cells,
        policy=policy[0],
        duration=float(values["duration"]),
        tick_seconds=1.0 / float(values["pose_rate_hz"]),
    )


def detection_type(values: Mapping[str, Any]) -> type:
    """The message type of the continuous detector's frames (``detection_type``)."""
    return detector.DETECTION_TYPES[str(values["detection_type"])]


def wall_period(values: Mapping[str, Any]) -> float:
    """Wall seconds between two ticks: a tick's simulated time over ``real_time_factor``."""
    rtf = float(values["real_time_factor"])
    return 1.0 / float(values["pose_rate_hz"]) / rtf if rtf > 0 else 0.001


@dataclass(frozen=True)
class Outlets:
    """Where a tick's messages go: ``/clock``, the truth, each drone's pose and detection.

    ``detection_type``: what a detector frame publishes (the detections' publishers
    must be of its type, :data:`~surveillance_sim.nodes.detector.DETECTION_TYPES`).
    """

    frame: str
    clock: Publisher
    truth: Publisher
    poses: Sequence[Publisher]
    detections: Sequence[Publisher]
    detection_type: str = "point"

    def publish(self, tick: Tick) -> None:
        """The tick's ``/clock``, poses, sightings and truth, in that order."""
        self.clock.publish(Clock(clock=seconds_stamp(tick.time)))
        for p in tick.poses:
            pose = PoseStamped()
            pose.header.frame_id = self.frame
            pose.header.stamp = seconds_stamp(p.time)
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = p.x, p.y, p.z
            pose.pose.orientation.z, pose.pose.orientation.w = (
                math.sin(p.yaw / 2),
                math.cos(p.yaw / 2),
            )
            self.poses[p.drone].publish(pose)
        for f in tick.frames:
            seen = None if f.seen is None else (*f.seen, 1.0)
            msg = detector.detection(self.detection_type, self.frame, seconds_stamp(f.stamp), seen)
            if msg is not None:
                self.detections[f.drone].publish(msg)
        truth = PoseStamped()
        truth.header.frame_id = self.frame
        truth.header.stamp = seconds_stamp(tick.time)
        truth.pose.position.x, truth.pose.position.y = tick.truth.x, tick.truth.y
        truth.pose.orientation.w = 1.0
        self.truth.publish(truth)


def carry_tick(
    mode: ContinuousMode,
    outlets: Outlets,
    log: Callable[[str], object],
    say_status: Callable[[Status], None],
    ended: Callable[[], None],
) -> Tick | None:
    """Run one tick of ``mode`` and publish what it produced (both simulators' timer).

    Its messages go out through ``outlets`` and its status through ``say_status``; at the
    end of the run the reason is logged, the last status said and ``ended()`` called.
    The tick is returned (None: nothing was due).
    """
    tick = mode.tick()
    if tick is None:
        return None
    outlets.publish(tick)
    if tick.status is not None:
        say_status(tick.status)
    if tick.ended is not None:
        log(tick.ended.why)
        say_status(tick.ended.status)
        ended()
    return tick


def take_setpoint(
    mode: ContinuousMode,
    msg: PoseStamped,
    geometry: GridGeometry,
    *,
    foreign: Sequence[str],
    drone: int = 0,
) -> str:
    """A setpoint message for ``drone`` (``foreign``: the strangers publishing there).

    Returns the refusal, naming the strangers; '' when taken: in the grid's frame, on
    the map, in the drone's area, and nobody but the executor publishing.
    """
    if foreign:
        return mode.foreign(drone, foreign)
    try:
        frame, x, y = plane_position(msg)
        if frame != geometry.frame:
            raise MessageError(f"header.frame_id: expected '{geometry.frame}'")
        cell = geometry.cell_at(x, y, "pose.position")
    except MessageError as exc:
        return mode.malformed(str(exc), drone)
    return mode.setpoint(x, y, msg.pose.position.z, cell, drone)


def status_message(
    name: str, status: Status, foreign: Sequence[str], rivals: Sequence[str]
) -> DiagnosticStatus:
    """``status`` as node ``name``'s message; ``foreign``/``rivals`` as :meth:`Status.values`."""
    level = WARN if status.warns(foreign, rivals) else 0
    return to_status(name, status.values(foreign, rivals), level=level, message=status.message)
