"""``foxglove_view``: a run served live to Foxglove, and written to MCAP when asked.

Subscribes to a run's topics (the map, the target's truth and the simulator's status;
per drone its pose, its executor's exact and abstract beliefs and its status) and hands
them, drawn with Foxglove's well-known schemas by
:mod:`surveillance_sim.view.foxglove_scene`, to a
:class:`~surveillance_sim.view.foxglove_feed.FoxgloveFeed`: a Foxglove WebSocket server
on 127.0.0.1 (``port``; 0 picks a free one, logged) and, with ``mcap``, an MCAP file of
the same channels. A message that cannot be drawn is counted (``input:undrawable``) and
said once; what clients send is the SDK's to refuse, and the feed counts it
(``input:client_refused``).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.node_main import run_node
from surveillance_msgs_py.param_table import Param
from surveillance_msgs_py.params import declare_params
from surveillance_sim.view import foxglove_scene as scene
from surveillance_sim.view.foxglove_feed import FeedError, FoxgloveFeed, topic_of
from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.world_file import load_world

#: Seconds between the map's and the regions' repeats (a client that joins late gets them).
REPEAT_PERIOD = 1.0

TABLE = (
    Param(
        "port", 8765, "Port of the Foxglove WebSocket server on 127.0.0.1; 0 a free one.", 0, 65535
    ),
    Param("drones", [""], "The drones' namespaces (a team's); [''] one drone without one."),
    Param("world", "", "A world file with regions, to outline them (optional)."),
    Param("mcap", "", "Also write the Foxglove channels to this MCAP file (must not exist)."),
)

SUMMARY = """\
Serves a run to Foxglove over its WebSocket protocol on 127.0.0.1: the map, each drone's
exact and abstract belief as coloured grids, the drones by name and the target, the
regions' outlines, each status as JSON; with mcap:=FILE the same channels into a file."""


class FoxgloveView(Node):
    """Draws a run's messages and hands them to the Foxglove feed."""

    def __init__(self, **options: Any) -> None:
        super().__init__("foxglove_view", **options)
        values = declare_params(self, TABLE)
        self.drones = [str(d).strip("/") for d in values["drones"]] or [""]
        self.regions: dict[str, frozenset[int]] = {}
        if str(values["world"]):
            self.regions = dict(load_world(str(values["world"])).regions)
        mcap = Path(str(values["mcap"])) if str(values["mcap"]) else None
        grids = ["/map"] + [
            topic_of(d, f"belief/{kind}") for d in self.drones for kind in ("exact", "abstract")
        ]
        self.feed = FoxgloveFeed(int(values["port"]), mcap, grids, ["/scene", "/regions"])
        self.undrawable = 0
        self.map: OccupancyGrid | None = None
        self.poses: dict[str, PoseStamped] = {}
        self.target: PoseStamped | None = None
        self._subscribe(OccupancyGrid, topics.MAP, qos.LATCHED, self._on_map)
        self._subscribe(PoseStamped, topics.TARGET_TRUTH, qos.STEP, self._on_truth)
        self._subscribe(DiagnosticStatus, topics.SIM_STATUS, qos.STEP, self._status("", "sim"))
        for drone in self.drones:
            self._subscribe_drone(drone)
        self.create_timer(REPEAT_PERIOD, self._repeat)
        self.get_logger().info(
            f"serving Foxglove on ws://127.0.0.1:{self.feed.port} "
            f"({len(self.drones)} drone(s)" + (f"; writing {mcap}" if mcap else "") + ")"
        )

    def _subscribe(self, cls: type, topic: str, profile: Any, cb: Callable[[Any], None]) -> None:
        self.create_subscription(cls, topic, lambda msg: self._guarded(cb, msg, topic), profile)

    def _subscribe_drone(self, drone: str) -> None:
        base = f"{drone}/" if drone else ""
        name = drone or "drone"

        def pose(msg: PoseStamped) -> None:
            self.poses[name] = msg
            self._scene()

        def belief(kind: str, colour: tuple[int, int, int, int]) -> Callable[[Any], None]:
            return lambda msg: self.feed.grid(
                topic_of(drone, f"belief/{kind}"), scene.belief_grid(msg, colour)
            )

        self._subscribe(PoseStamped, base + topics.AGENT_POSE, qos.STEP, pose)
        self._subscribe(
            OccupancyGrid, base + topics.BELIEF_EXACT, qos.STEP, belief("exact", scene.EXACT)
        )
        self._subscribe(
            OccupancyGrid,
            base + topics.BELIEF_ABSTRACT,
            qos.STEP,
            belief("abstract", scene.ABSTRACT),
        )
        for topic in (topics.EXECUTOR_STATUS, topics.EXECUTOR_LIVE):
            self._subscribe(
                DiagnosticStatus, base + topic, qos.STEP, self._status(name, "executor")
            )

    def _guarded(self, cb: Callable[[Any], None], msg: Any, topic: str) -> None:
        """Draw ``msg``; one that cannot be drawn is counted and said once."""
        try:
            cb(msg)
        except scene.SceneError as exc:
            self.undrawable += 1
            if self.undrawable == 1:
                self.get_logger().warning(
                    f"{topic}: not drawn: {exc} (further ones are counted, not logged)"
                )

    def _status(self, drone: str, source: str) -> Callable[[Any], None]:
        return lambda msg: self.feed.status_record(scene.status_record(drone, source, msg))

    def _on_map(self, msg: OccupancyGrid) -> None:
        scene.map_grid(msg)  # one that cannot be drawn is not kept
        self.map = msg
        self._repeat()

    def _on_truth(self, msg: PoseStamped) -> None:
        self.target = msg
        self._scene()

    def _scene(self) -> None:
        cell = float(self.map.info.resolution) if self.map is not None else 1.0
        update = scene.drones_scene(self.poses, self.target, cell, self._names())
        self.feed.scene("/scene", update)

    def _names(self) -> list[str]:
        return [d or "drone" for d in self.drones]

    def _repeat(self) -> None:
        """The map and the regions again, for clients that came since."""
        if self.map is None:
            return
        self.feed.grid("/map", scene.map_grid(self.map))
        if self.regions:
            where, _ = scene.grid_values(self.map)
            update = scene.regions_scene(
                where, self.regions, sorted(self.regions), scene.stamp(self.map.header)
            )
            self.feed.scene("/regions", update)

    def fault_counts(self) -> dict[str, int]:
        """Refused input: clients' messages the SDK refused, messages that could not be drawn."""
        return {"input:client_refused": self.feed.refused, "input:undrawable": self.undrawable}

    def destroy_node(self) -> None:
        """Stop serving, finish the MCAP file, then destroy the node."""
        feed = getattr(self, "feed", None)
        if feed is not None:
            feed.close()
            sent = ", ".join(f"{t}={n}" for t, n in sorted(feed.sent.items()))
            self.get_logger().info(
                f"served {sent or 'nothing'}; {feed.listener.count} subscriptions"
            )
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run surveillance_sim foxglove_view``."""
    return run_node(FoxgloveView, args, (FeedError, InputError), table=TABLE, summary=SUMMARY)


if __name__ == "__main__":
    sys.exit(main())
