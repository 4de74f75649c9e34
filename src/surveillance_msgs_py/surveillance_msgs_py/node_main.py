"""The Jazzy ``main()`` every node of the suite shares.

SIGINT raises ``KeyboardInterrupt`` and SIGTERM ``ExternalShutdownException`` inside
``rclpy.spin``; both end the node cleanly with exit status 0, also when the signal
arrives while the node is still being constructed.
"""

import sys
from collections.abc import Callable, Sequence

import rclpy
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

#: Exit status of a node given bad parameters or input files.
EXIT_BAD_INPUT = 2

PARAMETER_ERRORS: tuple[type[Exception], ...] = (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)


def run_node(
    factory: Callable[[], Node],
    args: Sequence[str] | None = None,
    user_errors: tuple[type[Exception], ...] = (),
) -> int:
    """Initialise rclpy, spin the node ``factory()`` builds until shutdown, return 0.

    A user's mistake found while building the node (a bad parameter, one of
    ``user_errors`` such as an unreadable world file) is printed as one line on
    stderr and the status is :data:`EXIT_BAD_INPUT`, without a traceback.
    """
    rclpy.init(args=None if args is None else list(args))
    node = None
    try:
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (*PARAMETER_ERRORS, *user_errors) as exc:
        name = getattr(factory, "__name__", "node")
        print(f"{name}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception:
        if rclpy.ok():
            raise
        # a signal shut the context down while the node or its executor was being built
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
