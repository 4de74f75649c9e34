"""``/diagnostics`` for every node of the suite, the ROS convention.

``rqt_robot_monitor``, ``diagnostic_aggregator`` and Foxglove read
``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics`` (a global name, so it is the same
topic whatever namespace a node runs in). Each node keeps its own detailed status topic
(one message per step) and hands every status to :class:`Diagnostics`, which publishes
the latest one once a second, and at once when its level changes. ``hardware_id`` is the
node's fully qualified name, so two drones side by side stay apart. Levels: OK; WARN
(lost, resynchronising, missed steps, input refused); ERROR (the belief escaped its
abstraction, the specification was violated, a recording failed). An ERROR's message
also reaches the console (the node's logger), once each time it changes.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node

from surveillance_msgs_py.qos import quiet_publisher
from surveillance_msgs_py.status import ERROR, status_level

#: The conventional topic (absolute: not remapped into a node's namespace).
TOPIC = "/diagnostics"


class Diagnostics:
    """The latest status of ``node`` on ``/diagnostics``, at least every ``period`` s."""

    def __init__(self, node: Node, period: float = 1.0) -> None:
        self.node = node
        self.pub = quiet_publisher(node, DiagnosticArray, TOPIC, 10)
        self.status: DiagnosticStatus | None = None
        self._sent_level: int | None = None
        self._said = ""
        self.timer = node.create_timer(period, self.flush)

    def update(self, status: DiagnosticStatus) -> None:
        """Take ``status`` as the node's latest; publish now if its level changed."""
        out = DiagnosticStatus()
        out.level = status.level
        out.name = status.name or self.node.get_name()
        out.message = status.message
        out.hardware_id = self.node.get_fully_qualified_name()
        out.values = list(status.values)
        self.status = out
        self._say(out)
        if status_level(out) != self._sent_level:
            self.flush()

    def logged(self, message: str) -> None:
        """The node logged this error itself: a status with it as message is not said again."""
        self._said = message

    def _say(self, status: DiagnosticStatus) -> None:
        """An error goes to the console too (the node's logger), once each time it changes."""
        error = status.message if status_level(status) == ERROR else ""
        if error and error != self._said:
            self.node.get_logger().error(error)
        self._said = error

    def flush(self) -> None:
        """Publish the latest status (nothing before the first one)."""
        if self.status is None:
            return
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = [self.status]
        self.pub.publish(msg)
        self._sent_level = status_level(self.status)
