"""A subscription's burst taken in one callback: what a node does at hundreds of messages a second.

rclpy's executor rebuilds its wait set for every message it hands a callback; with a
node's publishers, subscriptions, timers and their event handlers that costs more than
the message itself. A callback that takes the rest of its subscription's queue at once
(:func:`burst`) pays that once for a burst, so a recorder keeps up with a lockstep run
and an executor reaches a genuine message behind a flood in time.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from rclpy.exceptions import InvalidHandle
from rclpy.subscription import Subscription


def burst(
    sub: Subscription, msg_type: type, first: Any, info: Any = None, *, limit: int
) -> Iterator[tuple[Any, Any]]:
    """``(first, info)``, then the serialized messages queued on ``sub`` (at most ``limit``).

    ``sub`` is a raw subscription (its callback gets bytes). Each further item is
    ``(bytes, message info)``; a subscription destroyed at shutdown ends the iteration.
    """
    yield first, info
    try:
        with sub.handle:
            for _ in range(limit - 1):
                got = sub.handle.take_message(msg_type, True)
                if got is None:
                    return
                yield got
    except InvalidHandle:  # destroyed at shutdown: nothing more to take
        return
