"""A forger of setpoints: ``python setpoint_forger.py TOPIC SECONDS RATE``.

A node named ``forger`` publishes ``geometry_msgs/PoseStamped`` setpoints (to the
map's cell 0, in the map frame, as an executor's look) on TOPIC at RATE a second for
SECONDS (or until SIGINT), then prints how many it sent. A stranger the simulator
must refuse.
"""

from __future__ import annotations

import sys
import time

import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions

from surveillance_msgs_py import qos


def main() -> int:
    topic, seconds, rate = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # SIGINT: KeyboardInterrupt
    node = rclpy.create_node("forger")
    msg = PoseStamped()
    msg.header.frame_id = "map"
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = 0.5, 4.5, 2.0
    msg.pose.orientation.w = 1.0
    pub = node.create_publisher(PoseStamped, topic, qos.STEP)
    data = serialize_message(msg)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    sent = 0
    start = time.monotonic()
    try:
        while (now := time.monotonic()) < start + seconds:
            if sent > rate * (now - start):
                time.sleep(0.0005)
                continue
            pub.publish(data)
            sent += 1
    except KeyboardInterrupt:
        pass
    print(sent, flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
