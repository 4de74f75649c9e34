"""Cost per message of taking with the publisher gid (ctypes) against rclpy's raw take.

``scripts/with_ros_env .venv/bin/python scripts/bench_sources.py [MESSAGES] [ROUNDS]``

One context, a publisher node and a subscriber node on one raw subscription of depth
MESSAGES; each round publishes MESSAGES pre-serialized ``PointStamped`` (delivered
within the process before ``publish`` returns), then times taking them all one way.
Prints the median over ROUNDS, in microseconds a message, of:

- ``rclpy``: ``sub.handle.take_message(PointStamped, True)`` (bytes, no gid);
- ``take``: :meth:`SourcedTake.take` (bytes and gid);
- ``drain named``: :func:`drain` of an expected publisher (gid, name, bytes copied);
- ``drain stranger``: :func:`drain` of a stranger (gid and name, dropped uncopied);
- ``deserialize``: ``deserialize_message`` of one such message, for scale.
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable

import rclpy
from geometry_msgs.msg import PointStamped
from rclpy.context import Context
from rclpy.serialization import deserialize_message, serialize_message

from surveillance_msgs_py.sources import SourcedTake, SourceGate, drain, never_executed


def main() -> int:
    """Run the rounds and print the table."""
    count = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 15
    context = Context()
    rclpy.init(context=context)
    pub_node = rclpy.create_node("bench_sim", context=context)
    sub_node = rclpy.create_node("bench_executor", context=context)
    pub = pub_node.create_publisher(PointStamped, "/bench_pose", count)
    sub = sub_node.create_subscription(
        PointStamped,
        "/bench_pose",
        lambda _: None,
        count,
        raw=True,
        callback_group=never_executed(),
    )
    take = SourcedTake(sub)
    if not take.available:
        print(f"unavailable: {take.problem}")
        return 1
    while pub.get_subscription_count() < 1:
        time.sleep(0.01)
    data = serialize_message(PointStamped())
    named = SourceGate(sub_node, ["/bench_pose"], ["bench_sim"], per_publisher=count)
    stranger = SourceGate(sub_node, ["/bench_pose"], ["someone_else"])

    def rclpy_take() -> int:
        n = 0
        with sub.handle:
            while sub.handle.take_message(PointStamped, True) is not None:
                n += 1
        return n

    ways: dict[str, Callable[[], int]] = {
        "rclpy": rclpy_take,
        "take": lambda: len(take.take(count + 1)),
        "drain named": lambda: len(drain(take, named, count + 1).messages),
        "drain stranger": lambda: drain(take, stranger, count + 1).stranger,
    }
    results: dict[str, list[float]] = {name: [] for name in ways}
    for _ in range(rounds):
        for name, way in ways.items():
            for _ in range(count):
                pub.publish(data)
            start = time.perf_counter()
            got = way()
            elapsed = time.perf_counter() - start
            if got != count:
                print(f"{name}: took {got} of {count}")
                return 1
            results[name].append(elapsed / count * 1e6)
    start = time.perf_counter()
    for _ in range(count):
        deserialize_message(data, PointStamped)
    results["deserialize"] = [(time.perf_counter() - start) / count * 1e6]
    print(f"{count} messages x {rounds} rounds, median us/message")
    for name, values in results.items():
        print(f"  {name:15s} {statistics.median(values):6.2f}")
    take.close()
    sub_node.destroy_node()
    pub_node.destroy_node()
    rclpy.try_shutdown(context=context)
    return 0


if __name__ == "__main__":
    sys.exit(main())
