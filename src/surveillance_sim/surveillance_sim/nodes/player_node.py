"""``player_node``: publish a recorded bag's messages again.

Reads a rosbag2 bag (MCAP or sqlite3, :func:`surveillance_sim.recording.bag.read_bag`; a damaged
bag is refused with one line and exit status 2) and republishes its messages, CDR bytes
as recorded, on their topics, in the bag's order: with their original spacing divided
by ``rate`` (1.0 is the original timing), or as fast as possible with ``rate:=0``.

Each topic's publisher takes the QoS its recorded publishers offered (reliable and
transient-local only if all of them were), like ``ros2 bag play``, so the map comes
back latched. With ``wait_subscribers:=N`` playback starts only once every topic has N
subscribers (or after ``wait_timeout`` seconds), so nothing is published into the void.
The node exits 0 after the last message and ``linger`` more seconds (for late joiners
of latched topics and reliable resends); SIGINT and SIGTERM stop it earlier.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rosbags.interfaces import Qos, QosDurability, QosReliability

from surveillance_msgs_py import qos
from surveillance_msgs_py.node_main import run_node
from surveillance_msgs_py.param_table import Param
from surveillance_msgs_py.params import declare_params
from surveillance_sim.nodes.recorder_node import DEPTH, message_class
from surveillance_sim.recording.bag import BagError, BagMessage, read_bag

#: Messages published per timer tick when playing as fast as possible.
BURST = 100


def playback_qos(offered: Sequence[Qos]) -> QoSProfile:
    """The QoS to publish a topic with, from what its recorded publishers offered."""
    return qos.shared_by_all(
        [q.reliability == QosReliability.RELIABLE for q in offered],
        [q.durability == QosDurability.TRANSIENT_LOCAL for q in offered],
        max([DEPTH, *(q.depth for q in offered)]),
        none_reliable=True,
    )


#: The player's parameters.
TABLE = (
    Param("bag", "", "Bag folder to play (required)."),
    Param("rate", 1.0, "Speed factor; 1 is the original timing, 0 as fast as possible.", 0.0, 1e3),
    Param("topics", [""], "Topics to play (default: every topic of the bag)."),
    Param("wait_subscribers", 0, "Start once every topic has this many subscribers.", 0),
    Param("wait_timeout", 10.0, "Seconds to wait for those subscribers.", 0.0, 3600.0),
    Param("linger", 1.0, "Seconds to stay up after the last message.", 0.0, 3600.0),
)

SUMMARY = """\
Plays a recorded bag back on its topics, with the recorded timing (or faster), each
topic with the QoS its recorded publishers offered; exits after the last message."""


class PlayerNode(Node):
    """Republishes a bag's messages with their recorded timing."""

    def __init__(self, **options: Any) -> None:
        super().__init__("player_node", **options)
        values = declare_params(self, TABLE)
        path = str(values["bag"])
        if not path:
            raise BagError("bag: a bag folder to play is required (-p bag:=PATH)")
        chosen = [str(t) for t in values["topics"] if str(t)]
        bag = read_bag(path, [self.resolve_topic_name(t) for t in chosen] if chosen else None)
        self.messages: list[BagMessage] = bag.messages
        self.rate = float(values["rate"])
        self.publishers_by_topic: dict[str, Publisher] = {}
        for topic in sorted({m.topic for m in self.messages}):
            info = bag.topics[topic]
            try:
                cls = message_class(info.msgtype)
            except ValueError as exc:
                raise BagError(f"{path}: {topic}: {exc}") from exc
            self.publishers_by_topic[topic] = self.create_publisher(
                cls, topic, playback_qos(info.offered_qos)
            )
        self.wait_subscribers = int(values["wait_subscribers"])
        self.wait_until = time.monotonic() + float(values["wait_timeout"])
        self.linger = float(values["linger"])
        self.next = 0
        self.started: float | None = None
        self.ended: float | None = None
        self.create_timer(0.001, self._tick)
        self.get_logger().info(
            f"playing {len(self.messages)} messages on {len(self.publishers_by_topic)} topics "
            f"from {path} at rate {self.rate:g} ({bag.duration_ns / 1e9:.3f} s recorded)"
        )

    def _ready(self) -> bool:
        if self.wait_subscribers == 0 or time.monotonic() > self.wait_until:
            return True
        return all(
            pub.get_subscription_count() >= self.wait_subscribers
            for pub in self.publishers_by_topic.values()
        )

    def _tick(self) -> None:
        if self.ended is not None:
            return
        if self.started is None:
            if not self._ready():
                return
            self.started = time.monotonic()
        first = self.messages[0].timestamp if self.messages else 0
        sent = 0
        while self.next < len(self.messages):
            msg = self.messages[self.next]
            if self.rate > 0:
                due = self.started + (msg.timestamp - first) / 1e9 / self.rate
                if time.monotonic() < due:
                    break
            elif sent >= BURST:
                break
            self.publishers_by_topic[msg.topic].publish(msg.data)
            self.next += 1
            sent += 1
        if self.next >= len(self.messages):
            self.ended = time.monotonic()
            self.get_logger().info(
                f"played {self.next} messages in {self.ended - self.started:.3f} s"
            )

    @property
    def finished(self) -> bool:
        """Whether every message went out and the linger time passed."""
        return self.ended is not None and time.monotonic() >= self.ended + self.linger


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run surveillance_sim player_node``."""
    return run_node(
        PlayerNode,
        args,
        (BagError,),
        finished=lambda node: isinstance(node, PlayerNode) and node.finished,
        table=TABLE,
        summary=SUMMARY,
    )


if __name__ == "__main__":
    sys.exit(main())
