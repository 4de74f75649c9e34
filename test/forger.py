"""A stranger on the executor's on-time inputs: ``python forger.py KIND CELLS RATE SECONDS``.

Publishes, as a node named ``forger``, ``detection`` (``PointStamped``) or ``pose``
(``PoseStamped``) messages at the centres of the 5x5 map's CELLS (comma-separated,
taken in turn) at RATE a second for SECONDS, each stamped with the latest ``/clock``
(a forger that knows the run's clock); prints how many it sent. A cell of an obstacle
makes junk the executor would refuse anyway.
"""

from __future__ import annotations

import sys
import time

import rclpy
from geometry_msgs.msg import PointStamped, PoseStamped
from rosgraph_msgs.msg import Clock

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.grid import GridGeometry


def main() -> int:
    kind, cells = sys.argv[1], [int(c) for c in sys.argv[2].split(",")]
    rate, seconds = float(sys.argv[3]), float(sys.argv[4])
    rclpy.init()
    node = rclpy.create_node("forger")
    clock = [None]
    node.create_subscription(Clock, topics.CLOCK, lambda m: clock.__setitem__(0, m.clock), 10)
    geometry = GridGeometry(5, 5)
    msgs = []
    for cell in cells:
        x, y = geometry.centre(cell)
        msg = PointStamped() if kind == "detection" else PoseStamped()
        msg.header.frame_id = "map"
        at = msg.point if kind == "detection" else msg.pose.position
        at.x, at.y, at.z = x, y, 1.5
        msgs.append(msg)
    topic = topics.DETECTION if kind == "detection" else topics.AGENT_POSE
    pub = node.create_publisher(type(msgs[0]), topic, qos.STEP)
    deadline = time.monotonic() + 30
    while (pub.get_subscription_count() == 0 or clock[0] is None) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    sent, start = 0, time.monotonic()
    while (now := time.monotonic()) < start + seconds:
        rclpy.spin_once(node, timeout_sec=0.0)
        if sent > rate * (now - start):
            time.sleep(min(0.001, 1.0 / rate))
            continue
        msg = msgs[sent % len(msgs)]
        if clock[0] is not None:
            msg.header.stamp = clock[0]
        pub.publish(msg)
        sent += 1
    print(sent, flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
