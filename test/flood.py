"""A flood of messages from another process: ``python flood.py TOPIC KIND SECONDS RATE``.

Publishes, at RATE messages a second (0: as fast as one process can), pre-serialized
messages the executor must ignore: ``stale`` poses for step 1
(``surveillance/agent/pose``) or ``nan`` detections (``surveillance/detection``), for
SECONDS; prints how many it sent. Used by the flood
test to load the executor from outside its process, on the test's domain.
"""

from __future__ import annotations

import math
import sys
import time

import rclpy
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.serialization import serialize_message

from surveillance_msgs_py import qos
from surveillance_msgs_py.convert import detection_msg, pose_msg
from surveillance_msgs_py.grid import GridGeometry


def main() -> int:
    topic, kind, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
    rate = float(sys.argv[4]) if len(sys.argv) > 4 else 0.0
    rclpy.init()
    node = rclpy.create_node("flood")
    geometry = GridGeometry(5, 5)
    if kind == "stale":
        msg_type, msg = PoseStamped, pose_msg(geometry, 3, 1)
    else:
        msg_type, msg = PointStamped, detection_msg(geometry, 1, 7)
        msg.point.x = math.nan
    pub = node.create_publisher(msg_type, topic, qos.STEP)
    data = serialize_message(msg)
    deadline = time.monotonic() + 10
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    sent = 0
    start = time.monotonic()
    end = start + seconds
    while (now := time.monotonic()) < end:
        if rate and sent > rate * (now - start):
            time.sleep(0.001)
            continue
        for _ in range(100):
            pub.publish(data)
        sent += 100
    print(sent, flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
