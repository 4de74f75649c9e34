"""``foxglove_view``: a run served live to Foxglove, and written to MCAP when asked.

Subscribes to a run's topics (the map, the target's truth and the simulator's status;
per drone its pose, its executor's exact and abstract beliefs and its statuses:
:class:`~surveillance_sim.view.foxglove_run.RunScene` lists them) and hands every
message to the scene, which draws it with Foxglove's well-known schemas onto a
:class:`~surveillance_sim.view.foxglove_feed.FoxgloveFeed`: a Foxglove WebSocket server
on 127.0.0.1 (``port``; 0 picks a free one, logged) and, with ``mcap``, an MCAP file of
the same channels. A message that cannot be drawn is counted (``input:undrawable``) and
said once; what clients send is the SDK's to refuse, and the feed counts it
(``input:client_refused``).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from rclpy.node import Node

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.node_main import run_node
from surveillance_msgs_py.param_table import Param
from surveillance_msgs_py.params import declare_params
from surveillance_sim.nodes.recorder_node import message_class
from surveillance_sim.view.foxglove_feed import FeedError, FoxgloveFeed
from surveillance_sim.view.foxglove_run import RunScene, feed_channels, world_regions
from surveillance_synth.formats.errors import InputError

#: Seconds between the map's and the regions' repeats (a client that joins late gets them).
REPEAT_PERIOD = 1.0

TABLE = (
    Param(
        "port", 8765, "Port of the Foxglove WebSocket server (127.0.0.1); 0 a free one.", 0, 65535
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
    """Subscribes to a run's topics and hands their messages to the Foxglove scene."""

    def __init__(self, **options: Any) -> None:
        super().__init__("foxglove_view", **options)
        values = declare_params(self, TABLE)
        drones = [str(d).strip("/") for d in values["drones"]] or [""]
        regions = world_regions(str(values["world"]))
        mcap = Path(str(values["mcap"])) if str(values["mcap"]) else None
        grids, scenes = feed_channels(drones)
        self.feed = FoxgloveFeed(int(values["port"]), mcap, grids, scenes)
        self.scene = RunScene(self.feed, drones, regions)
        for topic, msgtype in self.scene.types.items():
            self._subscribe(topic, msgtype)
        self.create_timer(REPEAT_PERIOD, self.scene.repeat)
        self.get_logger().info(
            f"serving Foxglove on ws://127.0.0.1:{self.feed.port} ({len(drones)} drone(s)"
            + (f"; writing {mcap}" if mcap else "")
            + ")"
        )

    def _subscribe(self, topic: str, msgtype: str) -> None:
        def take(msg: Any) -> None:
            self.scene.take(topic, msg)

        latched = topic.endswith("/" + topics.MAP)
        profile = qos.LATCHED if latched else qos.STEP
        self.create_subscription(message_class(msgtype), topic, take, profile)

    def fault_counts(self) -> dict[str, int]:
        """Refused input: clients' messages the SDK refused, messages that could not be drawn."""
        return {
            "input:client_refused": self.feed.refused,
            "input:undrawable": self.scene.undrawable,
        }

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
