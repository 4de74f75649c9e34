"""The Jazzy ``main()`` every node of the suite shares.

rclpy installs no signal handlers: SIGINT and SIGTERM only raise a flag, and the node
is spun one callback at a time until the flag is up (or until it says it is
``finished``). So a signal never lands in the middle of a callback (the recorder closes
its bag whole) nor in rclpy's own construction of an executor (rclpy's handlers, which
raise inside ``rclpy.spin``, could leave a half-built executor that prints a traceback
when collected); the node ends with exit status 0, also when signalled while it is
still being constructed.
"""

import re
import signal
import sys
import time
from collections.abc import Callable, Sequence
from types import FrameType

import rclpy
import rclpy.logging
from rclpy.duration import Duration
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from surveillance_msgs_py import exit_status

#: Exit status of a node given bad parameters or input files.
EXIT_BAD_INPUT = exit_status.BAD_INPUT

PARAMETER_ERRORS: tuple[type[Exception], ...] = (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)


def node_name(class_name: str) -> str:
    """``SimNode`` -> ``sim_node``: the name a node class gives its node."""
    return re.sub(r"(?<!^)(?=[A-Z])", "_", class_name).lower()


def report_startup_error(
    name: str, message: str, node: Node | None = None, linger: float = 1.0
) -> None:
    """One line through the node's logger, so it reaches ``/rosout`` as well as stderr.

    ``node`` is the node that failed, if it was built. If it was not, the logger of its
    name is used: a node that raised in its constructor has registered that logger's
    ``/rosout`` publisher already, and it is alive while its exception is handled.
    ``/rosout`` keeps the line for late joiners (transient-local) while the publisher
    lives: the caller stays up to ``linger`` seconds for a subscriber to take it.
    """
    line = f"error: {message}"
    if node is None:
        rclpy.logging.get_logger(name).error(line)
        if rclpy.ok():
            # a node of its own to look the graph up: wait for a /rosout subscriber too
            lookup = rclpy.create_node(f"{name}_startup_error", enable_rosout=False)
            try:
                _wait_for_rosout(lookup, linger)
            finally:
                lookup.destroy_node()
        return
    node.get_logger().error(line)
    _wait_for_rosout(node, linger)


def _wait_for_rosout(node: Node, linger: float) -> None:
    """Stay up to ``linger`` s until ``/rosout`` has a subscriber, and let it take the line."""
    end = time.monotonic() + linger
    while time.monotonic() < end and node.count_subscribers("/rosout") == 0:
        time.sleep(0.02)
    if node.count_subscribers("/rosout"):
        time.sleep(0.2)  # the subscriber takes the latched log message


def ros_args_error(exc: Exception) -> str:
    """One line for arguments rcl refused (``-p name:=`` with no value, a bad rule)."""
    text = str(exc).split(", at ")[0].strip()
    return f"--ros-args: {text.removeprefix('failed to initialize rcl: ')}"


class _StopFlag:
    """Set by SIGINT or SIGTERM; the previous handlers come back on :meth:`restore`."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self._old = {s: signal.signal(s, self._raise) for s in (signal.SIGINT, signal.SIGTERM)}

    def _raise(self, signum: int, frame: FrameType | None) -> None:
        self.signal = signum

    def restore(self) -> None:
        for signum, handler in self._old.items():
            signal.signal(signum, handler)


#: How long a node that stops by itself waits for its last messages to be acknowledged.
LAST_WORDS_SECONDS = 2.0


def deliver_last_words(node: Node, seconds: float = LAST_WORDS_SECONDS) -> bool:
    """Wait until every reliable publisher's readers acknowledged it; whether they all did.

    At most ``seconds`` in all. A node that stops by itself (a recorder on a full disk)
    publishes why just before it exits; a process that exits at once takes its writer,
    and an unacknowledged message, with it, so a subscriber would never hear the reason.
    """
    deadline = time.monotonic() + seconds
    delivered = True
    for pub in list(node.publishers):
        left = max(0.0, deadline - time.monotonic())
        delivered = pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))) and delivered
    return delivered


def run_node(
    factory: Callable[[], Node],
    args: Sequence[str] | None = None,
    user_errors: tuple[type[Exception], ...] = (),
    *,
    finished: Callable[[Node], bool] | None = None,
) -> int:
    """Initialise rclpy, spin the node ``factory()`` builds until shutdown, return 0.

    A user's mistake found while building the node (a bad parameter, one of
    ``user_errors`` such as an unreadable world file) is logged as one line through the
    node's logger (stderr and ``/rosout``: :func:`report_startup_error`) and the status
    is :data:`EXIT_BAD_INPUT`, without a traceback. The node
    also stops once ``finished(node)`` is true, once its last messages are delivered
    (:func:`deliver_last_words`); the status is then the node's ``exit_status``
    attribute if it has one (a recorder that could not write), else 0.
    """
    flag = _StopFlag()
    name = getattr(factory, "__name__", "node")
    try:
        rclpy.init(
            args=None if args is None else list(args),
            signal_handler_options=SignalHandlerOptions.NO,
        )
    except _rclpy.RCLError as exc:
        flag.restore()
        print(f"{node_name(name)}: error: {ros_args_error(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    node = None
    status = 0
    executor = SingleThreadedExecutor()
    try:
        node = factory()
        executor.add_node(node)
        while flag.signal is None and not (finished is not None and finished(node)):
            executor.spin_once(timeout_sec=0.05)
        if flag.signal is None:
            deliver_last_words(node)
        status = int(getattr(node, "exit_status", 0) or 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (*PARAMETER_ERRORS, *user_errors) as exc:
        report_startup_error(node_name(name), str(exc))
        return EXIT_BAD_INPUT
    except Exception:
        if rclpy.ok():
            raise
        # a signal shut the context down while the node or its executor was being built
    finally:
        if node is not None:
            node.destroy_node()  # still in the executor: it may spin to finish its work
        executor.shutdown()
        rclpy.try_shutdown()
        flag.restore()
    return status
