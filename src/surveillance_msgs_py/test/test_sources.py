"""Messages taken with their publisher's gid, named from the graph, gated on the source.

The pure tests give the gate fake gids and a fake graph. The DDS tests run several
rclpy nodes on one context of the test's own domain (loopback discovery): their
messages go through the middleware as between processes, and the rmw delivers a
message to a subscription of the same process before ``publish`` returns, so "the
first drain after it was published" is exact here. Nothing waits on time: every wait
is a bounded loop on a condition.
"""

from __future__ import annotations

import ctypes
import fcntl
import os
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
import rclpy
from geometry_msgs.msg import PointStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from surveillance_msgs_py import rcl_take, sources
from surveillance_msgs_py.sources import (
    Drained,
    Kind,
    PublisherNames,
    SourcedTake,
    SourceGate,
    drain,
    never_executed,
    sourced_subscription,
)

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.pop("ROS_LOCALHOST_ONLY", None)

GID_A, GID_B, GID_C = b"A" * 16, b"B" * 16, b"C" * 16


# ---------------------------------------------------------------- pure: fake graph


class FakeNode:
    """The parts of a node the gate uses: name resolution and a settable graph."""

    def __init__(self, namespace: str = "/") -> None:
        self.namespace = namespace
        self.graph: dict[str, list[SimpleNamespace]] = {}
        self.looks = 0

    def resolve_topic_name(self, name: str, *, only_expand: bool = False) -> str:
        if name.startswith("/"):
            return name
        return f"{self.namespace.rstrip('/')}/{name}"

    def publish_as(self, topic: str, gid: bytes, node: str, namespace: str = "/") -> None:
        entry = SimpleNamespace(endpoint_gid=list(gid), node_name=node, node_namespace=namespace)
        self.graph.setdefault(self.resolve_topic_name(topic), []).append(entry)

    def get_publishers_info_by_topic(self, topic: str) -> list[SimpleNamespace]:
        self.looks += 1
        return list(self.graph.get(topic, []))


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def fake_gate(
    node: FakeNode, expected: list[str], clock: Clock | None = None, per_publisher: int = 8
) -> SourceGate:
    names = PublisherNames(node, ["pose"], clock=clock or Clock())  # type: ignore[arg-type]
    return SourceGate(
        node,  # type: ignore[arg-type]
        ["pose"],
        expected,
        per_publisher=per_publisher,
        names=names,
    )


def test_gate_admits_the_expected_source_and_names_a_stranger() -> None:
    node = FakeNode("/team")
    node.publish_as("pose", GID_A, "sim", "/team")
    node.publish_as("pose", GID_B, "forger", "/elsewhere")
    gate = fake_gate(node, ["sim"])  # relative: /team/sim
    assert gate.expected == {"/team/sim"}
    assert gate.admit(GID_A) == sources.Admit(Kind.NAMED, "/team/sim")
    assert gate.admit(GID_B) == sources.Admit(Kind.STRANGER, "/elsewhere/forger")
    assert gate.admit(GID_C).kind is Kind.UNKNOWN
    assert gate.admit(None).kind is Kind.UNKNOWN


def test_an_unknown_gid_is_unknown_until_the_graph_names_it() -> None:
    node, clock = FakeNode(), Clock()
    node.publish_as("pose", GID_A, sources.NODE_NAME_UNKNOWN)  # discovered, node not yet
    gate = fake_gate(node, ["sim"], clock)
    assert gate.admit(GID_A).kind is Kind.UNKNOWN
    looks = node.looks
    node.graph.clear()
    node.publish_as("pose", GID_A, "sim")
    # within the refresh period the graph is not looked at again (a flood of unknown
    # gids costs one look per period)
    for _ in range(100):
        assert gate.admit(GID_A).kind is Kind.UNKNOWN
    assert node.looks == looks
    clock.now += sources.REFRESH_PERIOD + 1e-6
    assert gate.admit(GID_A) == sources.Admit(Kind.NAMED, "/sim")
    assert node.looks == looks + 1
    assert gate.admit(GID_A).kind is Kind.NAMED  # known: no look
    assert node.looks == looks + 1


def test_no_expected_source_admits_anyone() -> None:
    node = FakeNode()
    node.publish_as("pose", GID_A, "sim")
    gate = fake_gate(node, [])
    assert gate.admit(GID_A) == sources.Admit(Kind.NAMED, "/sim")
    assert gate.admit(GID_C) == sources.Admit(Kind.NAMED, None)


def test_the_name_cache_is_bounded() -> None:
    node = FakeNode()
    for i in range(sources.MAX_PUBLISHERS + 50):
        node.publish_as("pose", i.to_bytes(16, "big"), f"n{i}")
    node.publish_as("pose", b"short", "bad")  # not a Jazzy gid: never named
    names = PublisherNames(node, ["pose"])  # type: ignore[arg-type]
    names.refresh()
    assert len(names._names) == sources.MAX_PUBLISHERS
    assert names.name(b"short") is None


@dataclass
class FakeTake:
    """A take over a list of ``(bytes, gid)``: what :func:`drain` asks of a take."""

    queue: list[tuple[bytes, bytes | None]]
    oversize: int = 0
    copied: int = 0

    def take(
        self, limit: int, keep: Callable[[bytes | None], bool] | None = None
    ) -> list[tuple[bytes, bytes | None]]:
        out = []
        while self.queue and limit > 0:
            data, gid = self.queue.pop(0)
            limit -= 1
            if keep is None or keep(gid):
                self.copied += 1
                out.append((data, gid))
        return out


def test_one_publisher_passes_at_most_its_newest_few_per_drain() -> None:
    node = FakeNode()
    node.publish_as("pose", GID_A, "sim")
    node.publish_as("pose", GID_B, "sim2")
    node.publish_as("pose", GID_C, "forger")
    gate = fake_gate(node, ["sim", "sim2"], per_publisher=3)
    queue = [(b"a%d" % i, GID_A) for i in range(10)]
    queue.insert(4, (b"b0", GID_B))
    queue.insert(6, (b"c0", GID_C))
    queue.append((b"u0", GID_C[:8] + b"?" * 8))
    take = FakeTake(queue)
    got = drain(take, gate, 100)  # type: ignore[arg-type]
    assert got.messages == [(b"b0", "/sim2")] + [(b"a%d" % i, "/sim") for i in (7, 8, 9)]
    assert (got.flood, got.stranger, got.unknown, got.oversize) == (7, 1, 0, 0)
    # a publisher the graph does not name yet: kept aside, to be admitted again
    assert got.pending == [(b"u0", GID_C[:8] + b"?" * 8)]
    assert take.copied == 12  # the stranger's bytes were not copied
    counts = gate.counts()
    assert (counts["/sim"].taken, counts["/sim"].dropped) == (3, 7)
    assert (counts["/sim2"].taken, counts["/forger"].dropped) == (1, 1)
    assert gate.strangers() == ["/forger"]
    assert gate.unknown == 0
    # the bound is per drain: the next drain passes the publisher again
    take.queue = [(b"a10", GID_A)]
    assert drain(take, gate, 100).messages == [(b"a10", "/sim")]  # type: ignore[arg-type]


def test_a_drain_takes_at_most_its_limit() -> None:
    node = FakeNode()
    node.publish_as("pose", GID_A, "sim")
    take = FakeTake([(b"x", GID_A)] * 10)
    got = drain(take, fake_gate(node, ["sim"], per_publisher=100), 4)  # type: ignore[arg-type]
    assert len(got.messages) == 4
    assert len(take.queue) == 6


# ---------------------------------------------------------------- DDS in one process


@pytest.fixture
def domain_id() -> Iterator[int]:
    """A ``ROS_DOMAIN_ID`` this test alone holds: the flock files of ``scripts/ros_env.sh``
    (``test/ros_harness.py`` is not imported: this package's tests need no simulator)."""
    default = Path(os.environ.get("TMPDIR", "/tmp")) / "surveillance-ros-domains"
    folder = Path(os.environ.get("SURVEILLANCE_DOMAIN_LOCK_DIR", default))
    folder.mkdir(parents=True, exist_ok=True)
    for domain in range(1, 102):
        fd = os.open(folder / f"{domain}.lock", os.O_CREAT | os.O_WRONLY, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        try:
            yield domain
        finally:
            os.close(fd)
        return
    pytest.fail("every ROS_DOMAIN_ID in 1..101 is held by another run")


@pytest.fixture
def context(domain_id: int) -> Iterator[Context]:
    """A context of its own, on the test's domain."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


DEEP = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)


def until(condition: Callable[[], bool], step: Callable[[], object], what: str) -> None:
    """Call ``step`` until ``condition()`` holds; fail after a generous bound."""
    deadline = time.monotonic() + 30.0
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        step()


class World:
    """A subscriber node and publisher nodes on one context."""

    def __init__(self, context: Context) -> None:
        self.context = context
        self.nodes: list[Node] = []
        self.sub_node = self.node("executor")

    def node(self, name: str, namespace: str | None = None) -> Node:
        node = rclpy.create_node(name, namespace=namespace, context=self.context)
        self.nodes.append(node)
        return node

    def publisher(self, name: str, namespace: str | None = None) -> Any:
        return self.node(name, namespace).create_publisher(PointStamped, "/pose", DEEP)

    def raw_take(self, max_size: int = rcl_take.MAX_MESSAGE) -> SourcedTake:
        sub = self.sub_node.create_subscription(
            PointStamped, "/pose", lambda _: None, DEEP, raw=True, callback_group=never_executed()
        )
        return SourcedTake(sub, max_size)

    def matched(self, *publishers: Any) -> None:
        until(
            lambda: all(p.get_subscription_count() >= 1 for p in publishers),
            lambda: time.sleep(0) or None,
            "the subscription to match",
        )

    def close(self) -> None:
        for node in self.nodes:
            node.destroy_node()


@pytest.fixture
def world(context: Context) -> Iterator[World]:
    w = World(context)
    yield w
    w.close()


def point(x: float) -> PointStamped:
    msg = PointStamped()
    msg.point.x = x
    return msg


def xs(messages: list[tuple[bytes, str | None]]) -> list[tuple[float, str | None]]:
    """The x of each message and its source (CDR padding bytes are not compared)."""
    return [(deserialize_message(data, PointStamped).point.x, name) for data, name in messages]


def test_the_gid_of_a_taken_message_is_its_publishers_endpoint_gid(world: World) -> None:
    pub = world.publisher("sim")
    take = world.raw_take()
    assert take.available, take.problem
    world.matched(pub)
    pub.publish(point(1.0))
    got: list[tuple[bytes, bytes | None]] = []
    until(lambda: bool(got), lambda: got.extend(take.take(10)), "the message")
    data, gid = got[0]
    assert deserialize_message(data, PointStamped).point.x == 1.0
    infos = world.sub_node.get_publishers_info_by_topic("/pose")
    assert [bytes(i.endpoint_gid) for i in infos] == [gid]
    take.close()
    assert take.take(10) == []  # closed: nothing taken, no traceback


def test_two_publishers_the_gate_admits_the_expected_and_names_the_stranger(
    world: World,
) -> None:
    sim, forger = world.publisher("sim", "/team"), world.publisher("forger")
    gate = SourceGate(world.sub_node, ["/pose"], ["/team/sim"])
    drains: list[Drained] = []
    sourced = sourced_subscription(
        world.sub_node, PointStamped, "/pose", DEEP, gate=gate, callback=drains.append, limit=2000
    )
    assert sourced is not None, rcl_take.library_problem()
    executor = SingleThreadedExecutor(context=world.context)
    executor.add_node(world.sub_node)
    world.matched(sim, forger)
    for i in range(5):
        sim.publish(point(float(i)))
        forger.publish(point(-1.0))

    def messages() -> list[tuple[bytes, str | None]]:
        return [m for d in drains for m in d.messages]

    until(
        lambda: sum(d.stranger for d in drains) == 5 and len(messages()) == 5,
        lambda: executor.spin_once(timeout_sec=0.1),
        "five messages of each",
    )
    assert xs(messages()) == [(float(i), "/team/sim") for i in range(5)]
    assert gate.strangers() == ["/forger"]
    assert gate.counts()["/forger"].dropped == 5
    assert sum(d.unknown + d.flood + d.oversize for d in drains) == 0
    executor.shutdown()
    sourced.destroy()


def test_a_stranger_flood_neither_delays_nor_reaches_the_genuine_message(
    world: World, monkeypatch: pytest.MonkeyPatch
) -> None:
    sim, forger = world.publisher("sim"), world.publisher("forger")
    take = world.raw_take()
    gate = SourceGate(world.sub_node, ["/pose"], ["sim"])
    world.matched(sim, forger)
    copies = [0]
    string_at = ctypes.string_at

    def counted(*args: Any) -> bytes:
        copies[0] += 1
        return string_at(*args)

    monkeypatch.setattr(ctypes, "string_at", counted)
    stop, sent = threading.Event(), [0]
    flood_data = serialize_message(point(-1.0))

    def flood() -> None:  # about 1 kHz, pre-serialized like test/flood.py
        while not stop.is_set():
            forger.publish(flood_data)
            sent[0] += 1
            stop.wait(0.001)

    drains: list[Drained] = []
    thread = threading.Thread(target=flood, daemon=True)
    thread.start()
    try:

        def step() -> None:
            drains.append(drain(take, gate, 2000))
            time.sleep(0.0005)  # the flooding thread gets its turns (the GIL, the rmw's lock)

        until(lambda: sum(d.stranger for d in drains) >= 50, step, "the flood")
        sim.publish(point(7.0))  # delivered within the process before publish returns
        first = drain(take, gate, 2000)
        drains.append(first)
        assert xs(first.messages) == [(7.0, "/sim")]
        until(lambda: sum(d.stranger for d in drains) >= 100, step, "more flood")
    finally:
        stop.set()
        thread.join(timeout=10)
    until(lambda: sum(d.stranger for d in drains) == sent[0], step, "the whole flood")
    assert [m for d in drains for m in d.messages] == first.messages
    assert sum(d.unknown + d.flood for d in drains) == 0
    assert copies[0] == 1  # the flood was dropped without copying, let alone deserializing
    assert gate.strangers() == ["/forger"]
    take.close()


def test_a_message_above_the_size_bound_is_dropped_and_counted(world: World) -> None:
    sim = world.publisher("sim")
    take = world.raw_take(max_size=1000)
    gate = SourceGate(world.sub_node, ["/pose"], ["sim"])
    world.matched(sim)
    big = serialize_message(point(1.0)) + bytes(100_000)  # raw bytes: a hostile publisher
    sim.publish(big)
    sim.publish(point(2.0))
    drains: list[Drained] = []
    until(
        lambda: sum(len(d.messages) + d.oversize for d in drains) >= 2,
        lambda: drains.append(drain(take, gate, 100)),
        "both messages",
    )
    assert sum(d.oversize for d in drains) == 1
    assert xs([m for d in drains for m in d.messages]) == [(2.0, "/sim")]
    assert take.oversize == 1
    assert take._buffer is not None
    assert take._buffer.buffer_capacity <= 4096  # the large buffer was given back
    take.close()


def make_unavailable_by_loader(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str) -> ctypes.CDLL:
        raise OSError(f"{name}: cannot open shared object file")

    monkeypatch.setattr(rcl_take, "_open_library", missing)


def make_unavailable_by_rmw(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(rcl_take, "get_rmw_implementation_identifier", lambda: "rmw_other")


@pytest.mark.parametrize("cause", [make_unavailable_by_loader, make_unavailable_by_rmw])
def test_without_the_library_nothing_is_taken_and_the_caller_falls_back(
    world: World,
    monkeypatch: pytest.MonkeyPatch,
    cause: Callable[[pytest.MonkeyPatch], None],
) -> None:
    cause(monkeypatch)
    rcl_take._forget_library()
    try:
        take = world.raw_take()
        assert not take.available
        assert take.problem
        assert take.take(10) == []
        gate = SourceGate(world.sub_node, ["/pose"], ["sim"])
        assert drain(take, gate, 10) == Drained()
        made = sourced_subscription(
            world.sub_node, PointStamped, "/pose", DEEP, gate=gate, callback=print, limit=10
        )
        assert made is None
        take.close()
    finally:
        monkeypatch.undo()
        rcl_take._forget_library()
    assert sources.library() is not None


def test_a_subscription_that_is_not_raw_is_not_available(world: World) -> None:
    sub = world.sub_node.create_subscription(PointStamped, "/pose", lambda _: None, DEEP)
    take = SourcedTake(sub)
    assert not take.available
    assert take.take(10) == []
