"""A stranger on the suite's topics: ``python forger.py KIND CELLS RATE SECONDS``.

A node named ``forger`` publishes, at the centres of the 5x5 map's CELLS (comma-
separated, taken in turn), at RATE a second for SECONDS (or until SIGINT):

- ``detection``: ``PointStamped`` on ``surveillance/detection`` (a cell of an obstacle
  makes junk the executor would refuse anyway), and ``pose``: ``PoseStamped`` on
  ``surveillance/agent/pose``, each stamped with the latest ``/clock`` (a forger that
  knows the run's clock): strangers the executor must not read;
- ``setpoint``: ``PoseStamped`` on ``surveillance/agent/waypoint``, 2 m up, as an
  executor's look: a stranger the simulator must refuse.

Then it prints how many it sent.
"""

from __future__ import annotations

import sys
import time

import rclpy
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.grid import GridGeometry

TOPICS = {
    "detection": topics.DETECTION,
    "pose": topics.AGENT_POSE,
    "setpoint": topics.WAYPOINT,
}


def main() -> int:
    kind, cells = sys.argv[1], [int(c) for c in sys.argv[2].split(",")]
    rate, seconds = float(sys.argv[3]), float(sys.argv[4])
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # SIGINT: KeyboardInterrupt
    node = rclpy.create_node("forger")
    clock: list[object] = [None]
    node.create_subscription(Clock, topics.CLOCK, lambda m: clock.__setitem__(0, m.clock), 10)
    stamped = kind != "setpoint"
    geometry = GridGeometry(5, 5)
    msgs: list[PointStamped | PoseStamped] = []
    for cell in cells:
        x, y = geometry.centre(cell)
        if kind == "detection":
            point = PointStamped()
            point.point.x, point.point.y, point.point.z = x, y, 1.5
            msgs.append(point)
        else:
            pose = PoseStamped()
            pose.pose.position.x, pose.pose.position.y = x, y
            pose.pose.position.z = 2.0 if kind == "setpoint" else 0.0
            pose.pose.orientation.w = 1.0
            msgs.append(pose)
        msgs[-1].header.frame_id = "map"
    pub = node.create_publisher(type(msgs[0]), TOPICS[kind], qos.STEP)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and (
        pub.get_subscription_count() == 0 or (stamped and clock[0] is None)
    ):
        rclpy.spin_once(node, timeout_sec=0.05)
    sent, start = 0, time.monotonic()
    try:
        while (now := time.monotonic()) < start + seconds:
            if stamped:
                rclpy.spin_once(node, timeout_sec=0.0)
            if sent > rate * (now - start):
                time.sleep(min(0.0005, 1.0 / rate))
                continue
            msg = msgs[sent % len(msgs)]
            if stamped and clock[0] is not None:
                msg.header.stamp = clock[0]
            pub.publish(msg)
            sent += 1
    except KeyboardInterrupt:
        pass
    print(sent, flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
