"""The executor's outputs as messages: waypoint or goal, beliefs, markers, status.

:class:`DecisionTopics` turns a :class:`~surveillance_synth.runtime.strategy_run.Output`
into messages on the executor's topics, stamped with the step (lockstep) or with the
node's clock (on time). It reads nothing but the output and the geometry it is given.
"""

from __future__ import annotations

from collections.abc import Mapping

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import belief_msg, pose_msg
from surveillance_msgs_py.diagnostics import Diagnostics
from surveillance_msgs_py.grid import GridGeometry
from surveillance_msgs_py.markers import MarkerStream, layout_markers, step_markers
from surveillance_msgs_py.robot import restamp
from surveillance_msgs_py.status import to_status
from surveillance_synth.runtime.decision import Output
from surveillance_synth.runtime.status import Level

#: The partition and label markers go out with the first markers, every this many arrays
#: after and when a subscription is matched (they do not change, and on a large map they
#: are the markers' whole cost).
LAYOUT_EVERY = 50


class DecisionTopics:
    """The executor's publishers, and each decision's messages on them."""

    def __init__(
        self,
        node: Node,
        markers_rate_hz: float,
        blocks: list[list[int]],
        labels: dict[str, list[int]],
    ) -> None:
        self.name = node.get_name()
        self.waypoint = qos.quiet_publisher(node, PoseStamped, topics.WAYPOINT, qos.STEP)
        self.exact = qos.quiet_publisher(node, OccupancyGrid, topics.BELIEF_EXACT, qos.STEP)
        self.abstract = qos.quiet_publisher(node, OccupancyGrid, topics.BELIEF_ABSTRACT, qos.STEP)
        self.status = qos.quiet_publisher(node, DiagnosticStatus, topics.EXECUTOR_STATUS, qos.STEP)
        self.live_status = qos.quiet_publisher(
            node, DiagnosticStatus, topics.EXECUTOR_LIVE, qos.STEP
        )
        self.markers = MarkerStream(
            node,
            qos.quiet_publisher(node, MarkerArray, topics.MARKERS, qos.STEP),
            markers_rate_hz,
        )
        self.diagnostics = Diagnostics(node)
        self.blocks, self.labels = blocks, labels
        self._layout_in = 0  # marker arrays until the layout goes out again
        self._readers = 0  # the markers' subscriptions matched when it last went out

    def send_waypoint(self, g: GridGeometry, cell: int, step: int) -> None:
        """Lockstep: the waypoint of ``step``."""
        self.waypoint.publish(pose_msg(g, cell, step))

    def publish(
        self, out: Output, g: GridGeometry, obstacles: frozenset[int], stamp: Time | None = None
    ) -> None:
        """A decision's beliefs, markers and status (and in lockstep its waypoint).

        In lockstep everything is stamped with the step; on time (``stamp`` given) with
        the node's clock, the goal being the caller's.
        """
        step = out.decision.step
        if stamp is None:
            if out.released is not None:
                self.send_waypoint(g, *out.released)
            if out.waypoint is not None:
                self.send_waypoint(g, out.waypoint, step)
        for pub, cells in ((self.exact, out.exact_cells), (self.abstract, out.abstract_cells)):
            msg = belief_msg(g, obstacles, cells, step)
            if stamp is not None:
                restamp(msg, stamp)
            pub.publish(msg)
        self.markers.offer(lambda: self._marker_arrays(out, g, stamp))
        self.report(out.status.values(), out.status.level, out.status.message)

    def report(self, values: Mapping[str, object], level: Level, message: str) -> None:
        """A status on the executor's status topic and ``/diagnostics``."""
        status = to_status(self.name, values, level=int(level), message=message)
        self.status.publish(status)
        self.diagnostics.update(status)

    def live(self, values: Mapping[str, object], level: Level, message: str) -> None:
        """A status between decisions: on ``surveillance/executor/live`` and ``/diagnostics``."""
        status = to_status(self.name, values, level=int(level), message=message)
        self.live_status.publish(status)
        self.diagnostics.update(status)

    def diagnose(self, values: Mapping[str, object], level: Level, message: str) -> None:
        """A status on ``/diagnostics`` only (no decision: waiting, a map refused)."""
        self.diagnostics.update(to_status(self.name, values, level=int(level), message=message))

    def _marker_arrays(self, out: Output, g: GridGeometry, stamp: Time | None) -> list[MarkerArray]:
        """A decision's markers (and now and then the layout's), when they go out."""
        step = out.decision.step
        arrays = [
            step_markers(
                g,
                step,
                agent=out.agent_cell,
                waypoint=out.waypoint_cell,
                seen=out.seen,
                belief=out.exact_cells,
                text=out.marker_text,
            )
        ]
        # and at once for a viewer that joined since (RViz, Foxglove, a recorder): a
        # subscription matched after the first arrays would wait LAYOUT_EVERY for it
        readers = self.markers.publisher.get_subscription_count()
        if self._layout_in == 0 or readers > self._readers:
            self._layout_in, self._readers = LAYOUT_EVERY, readers
            arrays.append(layout_markers(g, step, blocks=self.blocks, labels=self.labels))
        self._layout_in -= 1
        if stamp is not None:
            for array in arrays:
                restamp(array, stamp)
        return arrays
