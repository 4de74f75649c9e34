"""Which publisher sent a message: take it with its publisher's gid, and gate on the name.

Anyone on a domain can publish on any topic, and rclpy (Jazzy) gives no publisher id
with a message: the message info it returns holds timestamps and sequence numbers
only, so :mod:`surveillance_msgs_py.graph` can *name* strangers from the ROS graph
but a node cannot drop their messages. The middleware does know: rmw's
``rmw_message_info_t`` carries ``publisher_gid``, and rcl returns it from
``rcl_take_serialized_message``. :mod:`surveillance_msgs_py.rcl_take` calls that
function through ctypes, on the ``librcl`` rclpy has already loaded, and reads the 16
gid bytes, which equal the
``endpoint_gid`` of that publisher in ``Node.get_publishers_info_by_topic`` (so the
gid gives the publisher's node name).

Every message must be taken here, none by rclpy: an rclpy executor that wakes for a
subscription takes exactly one message through rclpy, whose gid it drops, before it
calls the callback. A design where the callback gets that ``first`` message and takes
the rest by ctypes would have to treat ``first`` as *unknown* (a message whose
publisher is unknown must never pass as a named source's), so every message of a
publisher that sends one at a time (every waypoint, every step's pose) would be lost.
So the subscription is put in a callback group the executor never executes
(:func:`never_executed`), and a :class:`SourcedWaitable` waits on the same
subscription handle and drains it with :func:`drain` when it is ready:

- :class:`SourcedTake` takes serialized messages with their publisher gids, drops
  messages above a size bound, and says whether it can work here at all
  (``available``: the libraries are loaded, the ROS distribution and the rmw are ones
  whose layout is known) so that the caller can fall back to graph-only naming;
- :class:`PublisherNames` maps gids to fully qualified node names from the graph;
- :class:`SourceGate` admits messages of the expected source nodes, names strangers,
  and passes at most a few messages of one publisher per drain;
- :func:`sourced_subscription` puts the pieces on a node (or returns ``None``).

Dropped messages are never copied out of the take buffer nor deserialized.
"""

from __future__ import annotations

import enum
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from rclpy.waitable import NumberOfEntities, Waitable

from surveillance_msgs_py.rcl_take import GID_SIZE, MAX_MESSAGE, SourcedTake, library

#: Messages of one publisher passed in one drain (the newest ones). A drain deserializes at
#: most this many of one publisher (about 1.5 ms at 20 us each), and it covers two
#: seconds of a 30 Hz detector whose node a busy machine kept from draining: the
#: expected detector's older messages dropped would take the guarantee away (CI, stop
#: 35: a stall of a third of a second dropped three of eleven with 8).
PER_PUBLISHER = 64
#: Messages of publishers not yet named kept aside in one drain (:attr:`Drained.pending`).
MAX_PENDING = 64
#: Seconds between two graph looks for an unknown gid.
REFRESH_PERIOD = 0.02
#: Gids kept by :class:`PublisherNames`, publishers counted by :class:`SourceGate`.
MAX_PUBLISHERS = 1024
#: The node name the graph shows before a publisher's node is discovered.
NODE_NAME_UNKNOWN = "_NODE_NAME_UNKNOWN_"


def _full_name(namespace: str, name: str) -> str:
    """``/ns/name`` from a graph entry's namespace and node name."""
    return f"{namespace.rstrip('/')}/{name}"


class PublisherNames:
    """Publisher gid → fully qualified node name, from the graph of ``topics``.

    An unknown gid makes it look at the graph again at once, but at most every
    ``period`` seconds; a gid whose node the graph does not name yet
    (``_NODE_NAME_UNKNOWN_``) or does not show is unknown (``None``). At most
    ``MAX_PUBLISHERS`` gids are kept.
    """

    def __init__(
        self,
        node: Node,
        topics: Iterable[str],
        *,
        period: float = REFRESH_PERIOD,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.node = node
        # expanded only: rclpy remaps the names it is asked for (once; see graph.py)
        self.topics = sorted({node.resolve_topic_name(t, only_expand=True) for t in topics})
        self.period = period
        self._clock = clock
        self._names: dict[bytes, str] = {}
        self._looked = -float("inf")
        #: graph looks so far (for tests and the status)
        self.looks = 0

    def refresh(self) -> None:
        """Look at the graph now."""
        fresh: dict[bytes, str] = {}
        for topic in self.topics:
            for info in self.node.get_publishers_info_by_topic(topic):
                gid = bytes(info.endpoint_gid)
                name = str(info.node_name)
                if len(gid) != GID_SIZE or not name or name == NODE_NAME_UNKNOWN:
                    continue
                if len(fresh) < MAX_PUBLISHERS:
                    fresh[gid] = _full_name(str(info.node_namespace), name)
        # a publisher that left the graph may still have messages queued: keep its name
        for gid, name in self._names.items():
            if len(fresh) >= MAX_PUBLISHERS:
                break
            fresh.setdefault(gid, name)
        self._names = fresh
        self._looked = self._clock()
        self.looks += 1

    def name(self, gid: bytes | None) -> str | None:
        """The node of ``gid``, or ``None`` if the graph does not (yet) name it."""
        if gid is None:
            return None
        name = self._names.get(gid)
        if name is None and self._clock() - self._looked >= self.period:
            self.refresh()
            name = self._names.get(gid)
        return name


class Kind(enum.Enum):
    """What :meth:`SourceGate.admit` says of a message's publisher."""

    NAMED = "named"  # an expected source (or anyone, when none is expected)
    STRANGER = "stranger"  # a node the graph names, not expected
    UNKNOWN = "unknown"  # a gid the graph does not (yet) name, or no gid


@dataclass(frozen=True)
class Admit:
    """The verdict on one message: its kind and, when known, its publisher's name."""

    kind: Kind
    name: str | None = None


_UNKNOWN = Admit(Kind.UNKNOWN)
_ANYONE = Admit(Kind.NAMED)


@dataclass
class PublisherCount:
    """Messages of one publisher: passed on, and dropped (not expected or a flood)."""

    taken: int = 0
    dropped: int = 0


@dataclass
class Drained:
    """One drain: the admitted messages, oldest first, and what was dropped, by kind."""

    messages: list[tuple[bytes, str | None]] = field(default_factory=list)
    #: messages of publishers the graph does not name yet, with their gids (at most
    #: :data:`MAX_PENDING` a drain): the caller may admit them again in a moment
    pending: list[tuple[bytes, bytes | None]] = field(default_factory=list)
    stranger: int = 0
    unknown: int = 0
    flood: int = 0
    oversize: int = 0

    @property
    def dropped(self) -> int:
        """Messages taken and not passed on."""
        return self.stranger + self.unknown + self.flood + self.oversize


class SourceGate:
    """Whose messages a node takes: the ``expected`` source nodes (empty: anyone).

    The names follow :class:`~surveillance_msgs_py.graph.PublisherWatch`: a relative
    name is resolved in the node's namespace. At most ``per_publisher`` messages of
    one publisher (the newest) pass in one :func:`drain`, so that one publisher's
    flood neither fills the node's work nor delays another publisher's messages.
    """

    def __init__(
        self,
        node: Node,
        topics: Iterable[str],
        expected: Iterable[str],
        *,
        per_publisher: int = PER_PUBLISHER,
        names: PublisherNames | None = None,
    ) -> None:
        self.names = names if names is not None else PublisherNames(node, topics)
        wanted = [str(n) for n in expected if str(n)]
        self.expected = frozenset(node.resolve_topic_name(n).rstrip("/") for n in wanted)
        self.per_publisher = max(1, int(per_publisher))
        self._counts: dict[str, PublisherCount] = {}
        self._strangers: set[str] = set()
        self.unknown = 0
        self.lock = threading.Lock()
        # verdicts on named gids (a gid's node never changes): no graph look, no object
        self._verdicts: dict[bytes, Admit] = {}

    def admit(self, gid: bytes | None) -> Admit:
        """The verdict on a message of publisher ``gid`` (not yet counted)."""
        if gid is not None and (known := self._verdicts.get(gid)) is not None:
            return known
        name = self.names.name(gid)
        if name is None:
            return _ANYONE if not self.expected else _UNKNOWN
        verdict = Admit(
            Kind.NAMED if not self.expected or name in self.expected else Kind.STRANGER, name
        )
        if gid is not None and len(self._verdicts) < MAX_PUBLISHERS:
            self._verdicts[gid] = verdict
        return verdict

    def count(self, name: str | None, *, taken: int = 0, dropped: int = 0) -> None:
        """Add to the counters of publisher ``name`` (``None``: an unknown one)."""
        if name is None:
            self.unknown += dropped
            return
        entry = self._counts.get(name)
        if entry is None:
            if len(self._counts) >= MAX_PUBLISHERS:
                name = "(others)"
            entry = self._counts.setdefault(name, PublisherCount())
        entry.taken += taken
        entry.dropped += dropped

    def note_stranger(self, name: str) -> None:
        """Remember ``name`` as a stranger seen on the topics (bounded)."""
        if len(self._strangers) < MAX_PUBLISHERS:
            self._strangers.add(name)

    def counts(self) -> dict[str, PublisherCount]:
        """Per publisher name, its messages passed and dropped so far (a copy)."""
        return {k: PublisherCount(v.taken, v.dropped) for k, v in sorted(self._counts.items())}

    def strangers(self) -> list[str]:
        """The strangers whose messages were dropped, sorted."""
        return sorted(self._strangers)


def drain(sub: SourcedTake, gate: SourceGate, limit: int) -> Drained:
    """Take up to ``limit`` messages of ``sub`` and pass those ``gate`` admits.

    Messages of strangers and of unknown publishers are counted and dropped without
    being copied; of one publisher only the newest ``gate.per_publisher`` pass (the
    rest count as ``flood``). Use a ``limit`` of at least the subscription's depth,
    so that a drain that starts after a message arrived reaches it.
    """
    out = Drained()
    with gate.lock:
        oversize = sub.oversize
        kept: list[tuple[Admit, bytes | None]] = []
        refused: dict[Admit, int] = {}
        named = Kind.NAMED

        order: list[bool] = []  # per message taken: named (True) or pending (False)
        pending = [0]

        def keep(gid: bytes | None) -> bool:
            verdict = gate.admit(gid)
            if verdict.kind is named:
                kept.append((verdict, gid))
                order.append(True)
                return True
            if verdict.kind is Kind.UNKNOWN and gid is not None and pending[0] < MAX_PENDING:
                order.append(False)  # its publisher may be named in a moment: kept aside
                pending[0] += 1
                return True
            refused[verdict] = refused.get(verdict, 0) + 1
            return False

        taken_all = sub.take(limit, keep)
        taken = [t for t, is_named in zip(taken_all, order, strict=True) if is_named]
        out.pending = [t for t, is_named in zip(taken_all, order, strict=True) if not is_named]
        for verdict, n in refused.items():
            if verdict.kind is Kind.STRANGER:
                out.stranger += n
                if verdict.name is not None:
                    gate.note_stranger(verdict.name)
            else:
                out.unknown += n
            gate.count(verdict.name, dropped=n)
        out.oversize = sub.oversize - oversize
        # the newest per_publisher messages of each publisher, in arrival order
        newest: dict[bytes | str | None, deque[int]] = {}
        for index, (verdict, gid) in enumerate(kept):
            key: bytes | str | None = gid if gid is not None else verdict.name
            newest.setdefault(key, deque(maxlen=gate.per_publisher)).append(index)
        passed = sorted(i for indices in newest.values() for i in indices)
        out.flood = len(kept) - len(passed)
        passing = set(passed)
        tally: dict[str | None, list[int]] = {}
        for index, (verdict, _) in enumerate(kept):
            pair = tally.setdefault(verdict.name, [0, 0])
            pair[0 if index in passing else 1] += 1
        for name, (passed_n, flooded_n) in tally.items():
            gate.count(name, taken=passed_n, dropped=flooded_n)
        out.messages = [(taken[i][0], kept[i][0].name) for i in passed]
    return out


class _NeverExecuted(CallbackGroup):
    """A callback group whose entities an executor neither waits on nor runs."""

    def can_execute(self, entity: object) -> bool:
        """Never."""
        return False

    def beginning_execution(self, entity: object) -> bool:
        """Never."""
        return False

    def ending_execution(self, entity: object) -> None:
        """Nothing began."""


def never_executed() -> CallbackGroup:
    """A callback group for a subscription that :class:`SourcedWaitable` takes from."""
    return _NeverExecuted()


class SourcedWaitable(Waitable):
    """Wakes the executor for a subscription and drains it with :func:`drain`.

    The subscription must be in a :func:`never_executed` group, so that rclpy takes
    nothing from it; ``callback(drained)`` runs in ``callback_group``.
    """

    def __init__(
        self,
        take: SourcedTake,
        gate: SourceGate,
        callback: Callable[[Drained], None],
        *,
        limit: int,
        callback_group: CallbackGroup,
    ) -> None:
        super().__init__(callback_group)
        self.take = take
        self.gate = gate
        self.callback = callback
        self.limit = limit
        self._index: int | None = None
        self._in_use = False

    def __enter__(self) -> None:
        self.take.subscription.handle.__enter__()
        self._in_use = True

    def __exit__(self, *exc: object) -> None:
        if self._in_use:
            self._in_use = False
            self.take.subscription.handle.__exit__(*exc)

    def get_num_entities(self) -> NumberOfEntities:
        """One subscription."""
        return NumberOfEntities(num_subs=1)

    def add_to_wait_set(self, wait_set: Any) -> None:
        """Add the subscription (unless it was destroyed)."""
        self._index = (
            wait_set.add_subscription(self.take.subscription.handle) if self._in_use else None
        )

    def is_ready(self, wait_set: Any) -> bool:
        """Whether the subscription has messages."""
        return self._index is not None and bool(wait_set.is_ready("subscription", self._index))

    def take_data(self) -> Drained:
        """Drain the subscription."""
        return drain(self.take, self.gate, self.limit)

    async def execute(self, taken_data: Drained) -> None:
        """Hand the drain to the callback."""
        self.callback(taken_data)


@dataclass
class SourcedSubscription:
    """A raw subscription drained with publisher names (see :func:`sourced_subscription`)."""

    node: Node
    subscription: Subscription
    take: SourcedTake
    waitable: SourcedWaitable

    def destroy(self) -> None:
        """Take the subscription off the node and free the take buffer."""
        self.node.remove_waitable(self.waitable)
        self.node.destroy_subscription(self.subscription)
        self.take.close()


def sourced_subscription(
    node: Node,
    msg_type: type,
    topic: str,
    qos: QoSProfile | int,
    *,
    gate: SourceGate,
    callback: Callable[[Drained], None],
    limit: int,
    max_size: int = MAX_MESSAGE,
    callback_group: CallbackGroup | None = None,
) -> SourcedSubscription | None:
    """A subscription to ``topic`` whose drains go to ``callback``; ``None`` if unavailable.

    ``None`` (nothing created) when messages cannot be taken with gids here
    (:func:`library_problem` says why): the caller subscribes as before.
    """
    if library() is None:
        return None
    subscription = node.create_subscription(
        msg_type, topic, _ignore, qos, callback_group=never_executed(), raw=True
    )
    take = SourcedTake(subscription, max_size)
    if not take.available:
        node.destroy_subscription(subscription)
        return None
    group = callback_group if callback_group is not None else node.default_callback_group
    waitable = SourcedWaitable(take, gate, callback, limit=limit, callback_group=group)
    node.add_waitable(waitable)
    return SourcedSubscription(node, subscription, take, waitable)


def _ignore(message: object) -> None:
    """The callback of a subscription rclpy never runs."""
