"""Who else publishes on a node's topics: the ROS graph, looked up at most 5 times a second.

Anyone on a domain can publish on any topic, and a subscriber cannot tell which
publisher a message came from (rclpy gives no publisher id with a message). What it
can do is look at the graph: the simulator follows one executor's waypoints, the
executor one simulator's (or one drone's) poses and detections, and both name the
other nodes that publish there (:class:`PublisherWatch`), so a second simulator or a
stranger is said out loud, and guarded against where it matters.
"""

from __future__ import annotations

import time
from collections.abc import Iterable

from rclpy.node import Node

#: Seconds a look at the graph is reused.
PERIOD = 0.2


class PublisherWatch:
    """The publishers of ``topics`` other than the ``expected`` nodes (relative names).

    An empty ``expected`` expects anyone: nobody is foreign.
    """

    def __init__(self, node: Node, topics: Iterable[str], expected: Iterable[str]) -> None:
        self.node = node
        topics = list(topics)
        #: the topics as the node uses them (expanded and remapped: what a message names)
        self.topics = [node.resolve_topic_name(t) for t in topics]
        # the graph is asked with names expanded only: rclpy remaps what it is asked, and
        # a remapped name remapped again follows chained rules (-r A:=B -r W:=A) too far
        self._asked = [node.resolve_topic_name(t, only_expand=True) for t in topics]
        names = [str(n) for n in expected if str(n)]
        #: the expected nodes as given (relative names resolve in the node's namespace)
        self.expected_names = names
        self.expected = {node.resolve_topic_name(n).rstrip("/") for n in names}
        self._looked = -1.0
        self._others: list[str] = []
        #: whether a publisher there has no node name yet (discovery of names lags)
        self.unnamed = False

    def others(self, *, fresh: bool = False) -> list[str]:
        """Fully qualified names of the other publishers, sorted (looked up 5 Hz at most).

        ``fresh`` looks now: for a decision that a publisher which came up within the
        last look would change (a new run).
        """
        if not self.expected:
            return []
        now = time.monotonic()
        if fresh or now - self._looked > PERIOD:
            full: set[str] = set()
            unnamed = False
            for topic in self._asked:
                infos = self.node.get_publishers_info_by_topic(topic)
                # a publisher discovered before its node's name shows no name yet: not
                # judged, but said (``unnamed``): it may be anyone
                known = [i for i in infos if i.node_name and i.node_name != "_NODE_NAME_UNKNOWN_"]
                unnamed = unnamed or len(known) < len(infos)
                full |= {f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in known}
            self.unnamed = unnamed
            self._others = sorted(full - self.expected)
            self._looked = now
        return self._others
