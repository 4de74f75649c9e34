"""``executor_node``: runs a synthesized strategy against the simulator or a robot.

Wiring only. The run itself (belief tracking, step pairing, peers, the way back, the
status) is the ROS-free :class:`~surveillance_synth.runtime.strategy_run.StrategyRun`
(on a robot's clock with :class:`~surveillance_synth.runtime.timed_run.TimedRun`); the
lockstep and on-time inputs are :mod:`~surveillance_synth.nodes.lockstep` and
:mod:`~surveillance_synth.nodes.on_time`, the outputs
:mod:`~surveillance_synth.nodes.decision_topics`. The geometry comes from the
``world`` (a world file, or a Nav2 map with its overlay), or else from the latched map,
checked against the strategy's game and the expected cell size and origin. Malformed
messages and faults are logged and counted; the node never stops on input.
"""

from __future__ import annotations

import sys
from typing import Any

from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import map_from_msg
from surveillance_msgs_py.graph import PublisherWatch
from surveillance_msgs_py.grid import MessageError
from surveillance_msgs_py.markers import MARKERS_RATE
from surveillance_msgs_py.node_main import run_node
from surveillance_msgs_py.param_table import FRAME_ID, Param
from surveillance_msgs_py.params import declare_params, frame_param
from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.inputs import load_strategy
from surveillance_synth.nodes import on_time
from surveillance_synth.nodes.decision_topics import DecisionTopics
from surveillance_synth.nodes.lockstep import LockstepInputs
from surveillance_synth.runtime.execution import RECOVERY_STATES
from surveillance_synth.runtime.status import Clock, Level, split_counts
from surveillance_synth.runtime.strategy_run import RunConfig, StrategyRun
from surveillance_synth.runtime.timed_run import TimedConfig, TimedRun
from surveillance_synth.runtime.timed_steps import Detector
from surveillance_synth.runtime.world_params import load_world, world_geometry, world_params

#: The node's default for ``recovery_seconds``: the synthesis runs in a thread, so it
#: may take longer than the executor's in-line default (RESOLVE_SECONDS).
RECOVERY_SECONDS = 5.0

WORLD_HELP = (
    "Optional: the strategy's world file, or a Nav2 map with 'overlay'; "
    "gives the geometry (a map of another resolution or origin is refused)."
)

#: The executor's parameters besides the world's (:func:`world_params`).
PARAMS = (
    Param("strategy", "", "surveillance-strategy/1 file to run (required)."),
    Param(
        "clock",
        Clock.LOCKSTEP.value,
        "'lockstep': steps are the simulator's step stamps; 'time': a robot's poses, "
        "detections and clock (the clock:=time parameters).",
        choices=tuple(c.value for c in Clock),
    ),
    Param(
        "sources",
        ["sim_node"],
        "The nodes whose poses and detections are followed (relative names; [''] for any): "
        "while another publishes there it is named, and no new run starts.",
    ),
    Param(
        "recovery_wait",
        0.3,
        "Lockstep, lost: seconds a waypoint waits for the way-back jobs of the state it "
        "leads to (the simulator waits for it; keep it under its waypoint_timeout).",
        0.0,
        60.0,
    ),
    Param("max_step_gap", 100, "A step this far past the last one is implausible and refused.", 1),
    Param(
        "recovery_states",
        RECOVERY_STATES,
        "Lost: belief states a search for a plan back may explore; 0: none.",
        0,
    ),
    Param(
        "recovery_seconds",
        RECOVERY_SECONDS,
        "Lost: seconds a synthesis from the current belief may take, in a thread while "
        "the agent searches; 0: none.",
        0.0,
        600.0,
    ),
    Param(
        "peers",
        [""],
        "A team's other drones (their namespaces, e.g. ['drone_b']): their poses and "
        "detections narrow this drone's exact belief (needs 'world'). [''] for none.",
    ),
    MARKERS_RATE,
)

#: Every parameter of the node, in the order ``--help`` lists them.
TABLE = (*PARAMS, *on_time.PARAMS, *world_params(WORLD_HELP))

SUMMARY = """\
Runs a synthesized strategy (a surveillance-strategy/1 file) against the simulator or a
robot: the agent's poses and the detector's detections in; a waypoint (or a goal, on a
robot's clock), the exact and abstract beliefs, markers and one status per decision out.
The status says guarantee: True only on a strategy node, from evidence without a fault."""


def run_config(values: dict[str, Any]) -> RunConfig:
    """The run's settings from the node's parameter values."""
    return RunConfig(
        max_step_gap=int(values["max_step_gap"]),
        recovery_states=int(values["recovery_states"]),
        recovery_seconds=float(values["recovery_seconds"]),
        recovery_wait=float(values["recovery_wait"]),
    )


def timed_config(values: dict[str, Any]) -> TimedConfig:
    """The on-time settings from the node's ``clock:=time`` parameter values."""
    return TimedConfig(
        detection_timeout=float(values["detection_timeout"]),
        settle_seconds=float(values["settle_seconds"]),
        arrive_radius=float(values["arrive_radius"]),
        target_max_speed=float(values["target_max_speed"]),
        fixed_yaw=float(values["yaw"]) if values["yaw_mode"] == "fixed" else None,
        start_known=values["start"] == "initial",
        detector=Detector(
            frames=values["detection_type"] == "pose_array",
            timeout=float(values["detection_timeout"]),
            silent_after=float(values["detector_timeout"]),
            confirm=int(values["confirm_frames"]),
        ),
        max_clock_offset=float(values["max_clock_offset"]),
        pose_timeout=float(values["pose_timeout"]),
        stale_pose_action=str(values["stale_pose_action"]),
        stale_pose_hold=float(values["stale_pose_hold"]),
    )


class ExecutorNode(Node):
    """Strategy, exact and abstract belief, waypoints and faults over DDS."""

    def __init__(self, **options: Any) -> None:
        super().__init__("executor_node", **options)
        values = declare_params(self, TABLE)
        self.frame = frame_param(self)
        path = str(values["strategy"])
        if not path:
            raise InputError("strategy: the executor needs a strategy file (parameter 'strategy')")
        strategy = load_strategy(path)
        self.run = run = StrategyRun(strategy, run_config(values), None)
        world = load_world(values, team=run.region)
        run.world = world
        if world is not None:
            run.target_speed_cells = world.grid.target_speed
            run.place(world_geometry(world, self.frame), str(values["world"]))
        self.expected = run.expected(float(values["cell_size"]))
        self.out = DecisionTopics(self, float(values["markers_rate_hz"]), run.blocks, run.labels)
        self.create_subscription(OccupancyGrid, topics.MAP, self._on_map, qos.LATCHED)
        watch = PublisherWatch(
            self, [topics.AGENT_POSE, topics.DETECTION], [str(n) for n in values["sources"]]
        )
        peers = [str(p) for p in values["peers"] if str(p)]
        self.timed: TimedRun | None = None
        inputs: LockstepInputs | on_time.OnTimeInputs
        if values["clock"] == Clock.TIME:
            warn = self.get_logger().warning
            self.timed = TimedRun(
                run,
                timed_config(values),
                lambda line: warn(line, throttle_duration_sec=on_time.WARN_EVERY),
                watch.others,
            )
            inputs = on_time.OnTimeInputs(self, self.timed, self.out, watch, values)
        else:
            inputs = LockstepInputs(self, run, self.out, watch)
        if peers:
            inputs.listen_to_peers(peers)
        self.inputs = inputs
        # a stranger's setpoints on the executor's own output: the drone may follow them
        self.rivals_watch = PublisherWatch(self, [topics.WAYPOINT], [self.get_name()])
        self.create_timer(1.0, self._watch_rivals)
        self.get_logger().info(
            f"strategy {path}: {len(strategy)} nodes, spec {run.executor.spec.text}"
        )

    def _on_map(self, msg: OccupancyGrid) -> None:
        try:
            geometry, obstacles = map_from_msg(msg, self.frame)
        except MessageError as exc:
            self.get_logger().warning(self.run.refused("map", exc))
            return
        why = self.run.map_received(geometry, obstacles, self.expected)
        if why:
            _, refused = split_counts(self.run.input_counts(), frozenset())
            values = {f"input:{k}": n for k, n in refused.items()}
            self.out.diagnose(values, Level.ERROR, f"{why}: map ignored")  # logged there too
            return
        self.get_logger().info(f"map {geometry.rows}x{geometry.cols}, cell {geometry.cell_size} m")

    def _watch_rivals(self) -> None:
        """Once a second, on ``/diagnostics`` and the console: who else publishes waypoints.

        A stranger's setpoints on the executor's own output may be followed by the
        robot; only DDS security keeps it off the topic. Counted in seconds seen.
        """
        rivals = self.rivals_watch.others()
        if rivals:
            self.run.counts["waypoint_rival_seconds"] += 1
            message = (
                f"another node publishes on {self.rivals_watch.topics[0]}: {' '.join(rivals)} "
                "(the robot may follow its setpoints)"
            )
            self.out.diagnose({"waypoint_rivals": " ".join(rivals)}, Level.ERROR, message)

    def fault_counts(self) -> dict[str, int]:
        """Faults and refused input so far (kind: number), said at exit."""
        counts = self.run.fault_counts()
        if self.timed is not None:
            counts.update(self.timed.refused_counts())
        return counts


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run surveillance_synth executor_node``."""
    return run_node(
        ExecutorNode, args, user_errors=(InputError,), table=(*TABLE, FRAME_ID), summary=SUMMARY
    )


if __name__ == "__main__":
    sys.exit(main())
