"""The Jazzy ``main()`` every node of the suite shares.

rclpy installs no signal handlers: SIGINT and SIGTERM only raise a flag, and the node
is spun one callback at a time until the flag is up (or until it says it is
``finished``). So a signal never lands in the middle of a callback (the recorder closes
its bag whole) nor in rclpy's own construction of an executor (rclpy's handlers, which
raise inside ``rclpy.spin``, could leave a half-built executor that prints a traceback
when collected); the node ends with exit status 0, also when signalled while it is
still being constructed.
"""

import gc
import re
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from types import FrameType

import rclpy
import rclpy.logging
from rcl_interfaces.msg import Log
from rclpy.duration import Duration
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from surveillance_msgs_py import exit_status
from surveillance_msgs_py.param_table import Param, ParamError, help_text

#: Exit status of a node given bad parameters or input files.
EXIT_BAD_INPUT = exit_status.BAD_INPUT

PARAMETER_ERRORS: tuple[type[Exception], ...] = (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
    ParamError,
)


def node_name(class_name: str) -> str:
    """``SimNode`` -> ``sim_node``: the name a node class gives its node."""
    return re.sub(r"(?<!^)(?=[A-Z])", "_", class_name).lower()


#: ``/rosout``, with the QoS rcl gives its publishers (``rcl_qos_profile_rosout_default``).
ROSOUT = "/rosout"
ROSOUT_QOS = QoSProfile(
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    lifespan=Duration(seconds=10),
)

#: How long a node that failed to start stays up for a ``/rosout`` subscriber to take
#: its line. Longer than one discovery retry (Fast DDS announces a participant every
#: 3 s): under load the first exchange with a subscriber already there can be lost.
STARTUP_ERROR_LINGER = 4.0


def report_startup_error(
    name: str,
    message: str,
    node: Node | None = None,
    linger: float = STARTUP_ERROR_LINGER,
    *,
    stop: Callable[[], bool] | None = None,
) -> None:
    """One line through the node's logger on stderr, and the same line on ``/rosout``.

    ``node`` is the node that failed, if it was built; ``name`` names it otherwise. The
    ``/rosout`` line comes from a publisher of this function's own, which stays up to
    ``linger`` s until a subscriber has acknowledged it (a signal, or ``stop()`` true,
    ends the wait sooner): rcl's ``/rosout`` publisher of the node gives no such
    receipt, and a process that exits takes an unacknowledged message with it. So
    that the line is not published twice, the node that failed goes first: ``node`` is
    destroyed (destroying it again is harmless), and a node that raised in its
    constructor, which only the exception being handled still reaches, is collected.
    """
    line = f"error: {message}"
    where = traceback.extract_stack(limit=2)[0]  # the node's call, for the Log message
    logger_name = name if node is None else node.get_logger().name
    if node is None:
        _collect_half_built_node()
    else:
        node.destroy_node()
    rclpy.logging.get_logger(logger_name).error(line)
    if rclpy.ok():
        _deliver_to_rosout(logger_name, line, where, linger, stop or (lambda: False))


def _collect_half_built_node() -> None:
    """Free a node that raised in its constructor, and with it its ``/rosout`` publisher.

    Only the frames of the exception being handled (and of the ones it chains) reach
    it; clearing them leaves it unreachable, and its reference cycles go at the collect.
    """
    exc, seen = sys.exception(), set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        traceback.clear_frames(exc.__traceback__)
        exc = exc.__cause__ or exc.__context__
    gc.collect()


def _deliver_to_rosout(
    logger_name: str,
    line: str,
    where: traceback.FrameSummary,
    linger: float,
    stop: Callable[[], bool],
) -> bool:
    """Publish ``line`` as ``logger_name``'s error on ``/rosout``; whether it was taken.

    Waits up to ``linger`` s for a subscriber to be matched and to acknowledge it.
    """
    deadline = time.monotonic() + linger
    own: Node | None = None
    try:
        own = rclpy.create_node(
            f"{logger_name.rpartition('.')[2]}_startup_error", enable_rosout=False
        )
        log = Log(
            stamp=own.get_clock().now().to_msg(),
            level=Log.ERROR,
            name=logger_name,
            msg=line,
            file=where.filename,
            function=where.name,
            line=where.lineno or 0,
        )
        pub = own.create_publisher(Log, ROSOUT, ROSOUT_QOS)
        published = False
        while (left := deadline - time.monotonic()) > 0 and not stop():
            if not pub.get_subscription_count():
                time.sleep(min(0.02, left))
                continue
            if not published:
                # once matched: a sample a reader finds in the history when it matches
                # is acknowledged only at the writer's next periodic heartbeat (3 s)
                pub.publish(log)
                published = True
            if pub.wait_for_all_acked(Duration(nanoseconds=int(min(0.1, left) * 1e9))):
                return True
    except KeyboardInterrupt:  # a signal that raises (the synthesis node's) ends the wait
        pass
    finally:
        if own is not None:
            own.destroy_node()
    return False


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

    def raised(self) -> bool:
        """Whether SIGINT or SIGTERM came."""
        return self.signal is not None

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


def asks_for_help(args: Sequence[str] | None) -> bool:
    """Whether the command line asks for ``--help`` (``-h``) before any ``--ros-args``."""
    words = list(sys.argv[1:] if args is None else args)
    if "--ros-args" in words:
        words = words[: words.index("--ros-args")]
    return "--help" in words or "-h" in words


def say_faults(node: Node) -> None:
    """At exit: the node's fault and refused-input counts on its logger (:func:`fault_line`).

    Said by a node with a ``fault_counts()`` method (kind -> count, named as in its status).
    """
    counts = getattr(node, "fault_counts", None)
    if callable(counts):
        node.get_logger().info(exit_status.fault_line(counts()))


def run_node(
    factory: Callable[[], Node],
    args: Sequence[str] | None = None,
    user_errors: tuple[type[Exception], ...] = (),
    *,
    finished: Callable[[Node], bool] | None = None,
    table: Iterable[Param] | None = None,
    summary: str = "",
) -> int:
    """Initialise rclpy, spin the node ``factory()`` builds until shutdown, return 0.

    ``--help`` prints ``summary`` and the parameter ``table`` and returns 0 without
    starting anything (no strategy, world or DDS needed). At exit a node that counts
    faults (a ``fault_counts()`` method) says them (:func:`say_faults`).

    A user's mistake found while building the node (a bad parameter, one of
    ``user_errors`` such as an unreadable world file) is logged as one line through the
    node's logger (stderr and ``/rosout``: :func:`report_startup_error`) and the status
    is :data:`EXIT_BAD_INPUT`, without a traceback. The node
    also stops once ``finished(node)`` is true, once its last messages are delivered
    (:func:`deliver_last_words`); the status is then the node's ``exit_status``
    attribute if it has one (a recorder that could not write), else 0.
    """
    name = getattr(factory, "__name__", "node")
    if table is not None and asks_for_help(args):
        print(help_text(node_name(name), summary, table), end="")
        return 0
    flag = _StopFlag()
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
    said = False
    executor = SingleThreadedExecutor()
    try:
        node = factory()
        executor.add_node(node)
        while flag.signal is None and not (finished is not None and finished(node)):
            executor.spin_once(timeout_sec=0.05)
        said = True
        say_faults(node)  # before the last words: its /rosout line goes with them
        if flag.signal is None:
            deliver_last_words(node)
        status = int(getattr(node, "exit_status", 0) or 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (*PARAMETER_ERRORS, *user_errors) as exc:
        report_startup_error(node_name(name), str(exc), node, stop=flag.raised)
        return EXIT_BAD_INPUT
    except Exception:
        if rclpy.ok():
            raise
        # a signal shut the context down while the node or its executor was being built
    finally:
        if node is not None:
            if not said:  # however the spin ended
                say_faults(node)
            node.destroy_node()  # still in the executor: it may spin to finish its work
        executor.shutdown()
        rclpy.try_shutdown()
        flag.restore()
    return status
