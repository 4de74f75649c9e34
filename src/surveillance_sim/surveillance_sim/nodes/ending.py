"""How a simulator node ends: at ``max_steps`` or ``duration``, by itself, with exit status 0.

Once its run is done the node stays up only until every subscriber of its reliable
topics has acknowledged its last messages (a recorder that fell behind catches up; the
publishers are still there to resend), at most ``linger`` seconds, and then leaves
(a subscriber acknowledges at the publisher's next heartbeat: a few seconds at most)
(:func:`surveillance_msgs_py.node_main.run_node`'s ``finished``). At exit, however it
ends (by itself or by a signal), ``run_node`` says its fault counts in one line through
its logger (its ``fault_counts()``). A signal that comes
while the process is leaving (a user's Ctrl-C, or a launcher's stop, just as the run
ends) does not change its exit status (:func:`run_simulator`).
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Iterable, Sequence

from rclpy.duration import Duration
from rclpy.node import Node

from surveillance_msgs_py.diagnostics import Diagnostics
from surveillance_msgs_py.node_main import run_node
from surveillance_msgs_py.param_table import Param

LINGER = Param(
    "linger",
    10.0,
    "Once the run is done (max_steps, duration): seconds at most to stay up until every "
    "subscriber has the last messages; the node exits 0 as soon as they all have.",
    0.0,
    3600.0,
)


def delivered(node: Node) -> bool:
    """Whether every subscriber of the node's reliable publishers acknowledged all (now)."""
    return all(pub.wait_for_all_acked(Duration()) for pub in list(node.publishers))


class RunEnd:
    """The end of ``node``'s run: when it may leave.

    ``diagnostics``: the node's ``/diagnostics`` publisher, flushed at the end so that the
    run's last status is there before the node leaves.
    """

    def __init__(self, node: Node, linger: float, diagnostics: Diagnostics) -> None:
        self.node = node
        self.linger = linger
        self.diagnostics = diagnostics
        self.at: float | None = None

    def reached(self) -> None:
        """The run is done (the first time counts): its last status on ``/diagnostics`` now."""
        self.diagnostics.flush()
        if self.at is None:
            self.at = time.monotonic()

    def resumed(self) -> None:
        """A reset started the run again: no end."""
        self.at = None

    def over(self) -> bool:
        """Whether the node may leave: its run is done and its last messages are taken.

        Or ``linger`` s have passed since the run was done.
        """
        if self.at is None:
            return False
        return time.monotonic() >= self.at + self.linger or delivered(self.node)


def run_simulator(
    factory: Callable[[], Node],
    args: Sequence[str] | None,
    user_errors: tuple[type[Exception], ...],
    *,
    table: Iterable[Param],
    summary: str,
) -> int:
    """A simulator's ``main``: :func:`run_node` until a signal or the end of its run.

    The node ends its run when its ``finished`` attribute says so (:meth:`RunEnd.over`).
    Once ``run_node`` is back the process only leaves: SIGINT and SIGTERM are ignored
    from then on, and one that came just as ``run_node`` gave its handlers back is no
    error.
    """
    try:
        status = run_node(
            factory,
            args,
            user_errors,
            finished=lambda node: bool(getattr(node, "finished", False)),
            table=table,
            summary=summary,
        )
    except KeyboardInterrupt:  # SIGINT between run_node's handlers and these
        status = 0
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.SIG_IGN)
    return status
