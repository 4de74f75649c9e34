"""QoS profiles of the surveillance suite.

``STEP`` carries per-step data: reliable, so a lockstep run loses no step, with a depth
that lets a slow listener (a recorder, a test on a loaded machine) fall a thousand
steps behind a fast lockstep run without losing one. ``LATCHED`` carries data a late
joiner must still get (the map, a synthesis summary): reliable and transient-local with
depth one.
"""

from collections.abc import Sequence
from typing import Any

from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STEP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: What the executor subscribes its inputs with: reliable, KEEP_LAST with a deep history.
#: It takes its queues in batches (faster than a flood of 22 000 messages a second), so
#: the history holds ten thousand messages while a genuine one waits behind a flood.
#: KEEP_ALL was measured and refused: a full history rejects samples, and the reliable
#: writer sends them again only at its next heartbeat, seconds later. History is not part
#: of QoS matching: the publishers keep ``STEP``.
INPUT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10_000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: ``/clock``: the latest time only; reliable publishers serve the best-effort
#: subscribers rclpy's time source uses as well.
CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def may_match(publisher: QoSProfile, subscription: QoSProfile) -> bool:
    """Whether a subscription can match the publisher, judged on reliability and durability.

    A reliable subscription needs a reliable publisher, a transient-local one a
    transient-local publisher; those are the policies the suite sets, and the ones a
    tool's subscription (RViz, a recorder) differs in. rclpy's ``qos_check_compatible``
    is not used: a subscription's profile as the graph lists it has an infinite deadline
    and liveliness lease, which it judges to clash with the publisher's unset ones, so
    it answers ERROR for endpoints that do match.
    """
    reliable = ReliabilityPolicy.RELIABLE
    latched = DurabilityPolicy.TRANSIENT_LOCAL
    if subscription.reliability == reliable and publisher.reliability != reliable:
        return False
    return not (subscription.durability == latched and publisher.durability != latched)


def shared_by_all(
    reliable: Sequence[bool], latched: Sequence[bool], depth: int, *, none_reliable: bool = False
) -> QoSProfile:
    """One profile for the endpoints described: reliable, or latched, only if all of them are.

    ``reliable`` and ``latched`` say, per endpoint, whether it is reliable and whether it
    is transient-local. A subscription with this profile hears every publisher (the
    recorder's), a publisher with it serves every recorded publisher's subscribers (the
    player's, as ``ros2 bag play`` does). ``none_reliable`` is the reliability when no
    endpoint is described; a latched profile keeps depth one (the last message).
    """
    is_reliable = all(reliable) if reliable else none_reliable
    is_latched = bool(latched) and all(latched)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1 if is_latched else depth,
        reliability=ReliabilityPolicy.RELIABLE if is_reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if is_latched else DurabilityPolicy.VOLATILE,
    )


def quiet_publisher(node: Node, msg_type: type, topic: str, profile: QoSProfile | int) -> Any:
    """A publisher without rclpy's default QoS-event handlers (incompatible QoS and type).

    Each handler is a waitable that every turn of the executor adds to its wait set and
    asks whether it is ready: two a publisher, most of a lockstep node's overhead beside
    publishing itself (the simulator and executor publish eight topics each, hundreds of
    times a second). An incompatible subscriber is still reported on its own side (rclpy
    and rclcpp both warn there by default), which is where it can be fixed.
    """
    return node.create_publisher(
        msg_type,
        topic,
        profile,
        event_callbacks=PublisherEventCallbacks(use_default_callbacks=False),
    )
