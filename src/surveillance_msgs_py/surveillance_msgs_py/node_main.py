"""The Jazzy ``main()`` every node of the suite shares.

SIGINT raises ``KeyboardInterrupt`` and SIGTERM ``ExternalShutdownException`` inside
``rclpy.spin``; both end the node cleanly with exit status 0, also when the signal
arrives while the node is still being constructed.
"""

from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Initialise rclpy, spin the node ``factory()`` builds until shutdown, return 0."""
    rclpy.init(args=None if args is None else list(args))
    node = None
    try:
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # a signal shut the context down while the node or its executor was being built
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
