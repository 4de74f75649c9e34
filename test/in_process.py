"""Nodes run in the test's own process, each test on its own rclpy context and domain.

The middle tier of the tests: a node's constructor (its parameter checks), every
message path and the status it publishes, without starting a process. The node under
test and the test's probe node share one context, so they discover each other at once;
messages still go through rclpy and the DDS middleware, as between processes.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter


def overrides(**params: Any) -> list[Parameter]:
    """``parameter_overrides`` of a node from keyword values (the names as given)."""
    return [Parameter(name, value=value) for name, value in params.items()]


class InProcess:
    """A context with the node under test and a probe node, spun by one executor."""

    def __init__(self, context: Context) -> None:
        self.context = context
        self.probe = rclpy.create_node("in_process_probe", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.probe)
        self.nodes: list[Node] = []

    def start(self, factory: Callable[..., Node], **params: Any) -> Node:
        """Build the node under test with ``params`` and spin it with the probe."""
        node = factory(context=self.context, parameter_overrides=overrides(**params))
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def subscribe(self, topic: str, msg_type: type, qos: Any) -> list[Any]:
        """Every message the probe hears on ``topic``, as a live list."""
        heard: list[Any] = []
        self.probe.create_subscription(msg_type, topic, heard.append, qos)
        return heard

    def publisher(self, topic: str, msg_type: type, qos: Any) -> Any:
        """A publisher of the probe's on ``topic``."""
        return self.probe.create_publisher(msg_type, topic, qos)

    def wait_for(
        self, condition: Callable[[], bool], timeout: float = 30.0, what: str = ""
    ) -> None:
        """Spin until ``condition()`` holds; fail after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what or condition}")
            self.executor.spin_once(timeout_sec=0.05)

    def matched(self, publisher: Any, count: int = 1) -> None:
        """Wait until ``publisher`` has ``count`` subscribers."""
        self.wait_for(lambda: publisher.get_subscription_count() >= count, what="a subscriber")

    def close(self) -> None:
        """Destroy every node and shut the context down."""
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        self.probe.destroy_node()
        rclpy.try_shutdown(context=self.context)


@contextmanager
def in_process(domain_id: int) -> Iterator[InProcess]:
    """An :class:`InProcess` on a fresh context of domain ``domain_id``."""
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    world = InProcess(context)
    try:
        yield world
    finally:
        world.close()
