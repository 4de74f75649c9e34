"""``recorder_node``: record a run's topics into a rosbag2 bag.

Subscribes to the suite's topics (:data:`surveillance_msgs_py.topics.ALL_TOPICS`) or to
the ``topics`` parameter's list, and writes every message as it arrives, in CDR as it
came off the wire, to a standard rosbag2 bag (:mod:`surveillance_sim.recording.bag`): MCAP by
default, sqlite3 with ``storage:=sqlite3``. Each topic is added to the bag at its first
message with the QoS profiles its publishers offer, which ``ros2 bag play`` uses to
publish it again (the map and the synthesis summary come back latched).

The suite's topics are subscribed at once with the suite's QoS (latched topics with
transient-local durability, so a map published before the recorder started is still
recorded). Other topics are subscribed once discovery shows a publisher, with a QoS
matching what the publishers offer. Every ``flush_period`` seconds the bag's storage
file gets what arrived so far. A message's timestamp is the time DDS received it (ns
since the epoch), made strictly increasing. SIGINT and SIGTERM are taken between
callbacks: the recorder then takes the messages published before the signal that are
still queued or on their way (until none of those came for 0.5 s, at most 5 s) and
closes the bag (index and ``metadata.yaml``) before it exits, so a
stopped run loses nothing it was sent before the signal.

With ``foxglove:=true`` it also draws the run's scene in Foxglove's schemas from what it
records (:func:`surveillance_sim.view.foxglove_run.recording_scene`) into
``BAG/foxglove.mcap``, the channels of the live view ``foxglove_view``.

Four times a second the recorder publishes its status (latched, on
``surveillance/recorder/status``): per topic the publishers it has discovered and the
messages it wrote, so a launcher can start a run only once the recorder hears it all.
"""

from __future__ import annotations

import importlib
import sqlite3
import sys
import time
from collections.abc import Sequence
from typing import Any, cast

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.exceptions import InvalidTopicNameException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.validate_topic_name import validate_topic_name

from surveillance_msgs_py import exit_status, qos, topics
from surveillance_msgs_py.burst import burst
from surveillance_msgs_py.diagnostics import Diagnostics
from surveillance_msgs_py.node_main import run_node
from surveillance_msgs_py.param_table import Param
from surveillance_msgs_py.params import declare_params
from surveillance_msgs_py.status import ERROR, OK, to_status
from surveillance_sim.recording.bag import STORAGES, BagError, BagWriter, make_qos
from surveillance_sim.view.foxglove_feed import FeedError
from surveillance_sim.view.foxglove_run import RunScene, recording_scene, world_regions
from surveillance_synth.formats.errors import InputError

#: Depth of the recorder's subscriptions to other topics (the suite's use ``qos.STEP``).
DEPTH = qos.STEP.depth

#: What a storage file that cannot grow raises (a full disk, a file size limit, EIO).
WRITE_ERRORS = (OSError, sqlite3.Error)

#: Seconds between the recorder's status messages.
STATUS_PERIOD = 0.25
#: Messages a topic's callback takes from its queue at most (then the other topics' turn).
DRAIN_BATCH = 256


def message_class(msgtype: str) -> type:
    """The Python class of ``pkg/msg/Name``; ``ValueError`` when it cannot be imported."""
    parts = msgtype.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        raise ValueError(f"expected a message type 'pkg/msg/Name', got {msgtype!r}")
    try:
        cls = getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"message type {msgtype!r} is not installed") from exc
    if not isinstance(cls, type):
        raise ValueError(f"{msgtype!r} is not a message type")
    return cls


def offered_qos(infos: Sequence[TopicEndpointInfo]) -> list[Any]:
    """The publishers' QoS profiles in the bag's (``rosbags``) form."""
    out = []
    for info in infos:
        q = info.qos_profile
        out.append(
            make_qos(
                reliable=q.reliability == ReliabilityPolicy.RELIABLE,
                transient_local=q.durability == DurabilityPolicy.TRANSIENT_LOCAL,
                depth=int(q.depth),
                history=int(q.history),
                deadline_ns=q.deadline.nanoseconds or 2**63 - 1,
                lifespan_ns=q.lifespan.nanoseconds or 2**63 - 1,
                lease_ns=q.liveliness_lease_duration.nanoseconds or 2**63 - 1,
                liveliness=int(q.liveliness),
            )
        )
    return out


def subscription_qos(infos: Sequence[TopicEndpointInfo]) -> QoSProfile:
    """A QoS that hears every publisher: reliable or transient-local only if all are."""
    profiles = [i.qos_profile for i in infos]
    subscription = qos.shared_by_all(
        [p.reliability == ReliabilityPolicy.RELIABLE for p in profiles],
        [p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles],
        DEPTH,
    )
    subscription.depth = DEPTH  # a latched topic too: every message a publisher sends
    return subscription


#: The recorder's parameters.
TABLE = (
    Param("bag", "", "Folder of the bag to write; must not exist (required)."),
    Param("storage", "mcap", "Storage plugin.", choices=tuple(STORAGES)),
    Param("topics", list(topics.ALL_TOPICS), "Topics to record (default: all of the suite's)."),
    Param("flush_period", 0.2, "Seconds between writes to the storage file.", 0.01, 60.0),
    Param(
        "discovery_period", 0.5, "Seconds between looks for publishers of other topics.", 0.05, 60.0
    ),
    Param(
        "drain_quiet",
        0.5,
        "On a signal: stop taking messages after this many quiet seconds.",
        0.0,
        60.0,
    ),
    Param(
        "drain_limit", 5.0, "On a signal: take messages for at most this many seconds.", 0.0, 600.0
    ),
    Param("foxglove", False, "Also draw the run's scene into BAG/foxglove.mcap (Foxglove's)."),
    Param("foxglove_world", "", "With foxglove: a world file whose regions to outline."),
)

SUMMARY = """\
Records the suite's topics (or the ones given) into a rosbag2 bag, MCAP or SQLite, as
they arrive; on SIGINT/SIGTERM it takes what is still in flight and closes the bag whole.
Exit status 0; 2 for bad parameters; 1 when the bag could not be written."""


class RecorderNode(Node):
    """Writes the messages of its topics to a bag as they arrive."""

    def __init__(self, **options: Any) -> None:
        super().__init__("recorder_node", **options)
        self.values = values = declare_params(self, TABLE)
        bag = str(values["bag"])
        if not bag:
            raise BagError("bag: a folder for the bag is required (-p bag:=PATH)")
        names = [str(t) for t in values["topics"]]
        if not names or any(not t.strip() for t in names):
            raise BagError("topics: expected a list of topic names, got an empty name")
        for name in names:
            try:
                validate_topic_name(name)
                self.resolve_topic_name(name)
            except (InvalidTopicNameException, _rclpy.RCLError) as exc:
                first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise BagError(f"topics: {name!r} is not a valid topic name ({first})") from None
        #: Why recording stopped (a full disk), and the exit status it gives.
        self.failure = ""
        self.exit_status = 0
        regions = world_regions(str(values["foxglove_world"]))  # refused before the bag is made
        self.writer = BagWriter(bag, str(values["storage"]))
        #: Topics waiting for a publisher to tell their type; topics that cannot be recorded.
        self.pending: set[str] = set()
        self.skipped: dict[str, str] = {}
        self.last_sent = 0
        self.names = [self.resolve_topic_name(n) for n in names]
        self.scene: RunScene | None = None
        if values["foxglove"]:
            self.scene = recording_scene(self.writer.path, self.names, regions)
        suite = {self.resolve_topic_name(t): t for t in topics.TYPES}
        for topic in self.names:
            if topic in suite:
                ours = suite[topic]
                latched = ours in topics.LATCHED_TOPICS
                self._subscribe(topic, topics.TYPES[ours], qos.LATCHED if latched else qos.STEP)
            else:
                self.pending.add(topic)
        self.dropped = 0
        #: messages written as of the last flush (in the storage file, should we die now)
        self.flushed = 0
        self.create_timer(float(self.values["flush_period"]), self._flush)
        self.pub_status = self.create_publisher(
            DiagnosticStatus, topics.RECORDER_STATUS, qos.LATCHED
        )
        self.diagnostics = Diagnostics(self)
        self.create_timer(STATUS_PERIOD, self._status)
        if self.pending:
            self.create_timer(float(self.values["discovery_period"]), self._discover)
        self.get_logger().info(
            f"recording {len(names)} topics to {bag} ({self.writer.storage}); "
            f"{len(self.pending)} wait for a publisher"
        )

    def _subscribe(self, topic: str, msgtype: str, profile: QoSProfile) -> None:
        try:
            cls = message_class(msgtype)
        except ValueError as exc:
            self.get_logger().error(f"{topic}: not recorded: {exc}")
            self.skipped[topic] = str(exc)
            return

        def take(first: bytes, first_info: dict[str, Any]) -> None:
            # the rest of the queue in this callback: one wait set for a burst
            for data, info in burst(sub, cls, first, first_info, limit=DRAIN_BATCH):
                self._write(topic, msgtype, data, info)

        # rclpy passes the message info to a callback of two arguments
        sub = self.create_subscription(cls, topic, cast(Any, take), profile, raw=True)

    def _write(self, topic: str, msgtype: str, data: bytes, info: dict[str, Any]) -> None:
        """One serialized message into the bag, at its reception time."""
        received = int(info.get("received_timestamp") or 0) or time.time_ns()
        self.last_sent = int(info.get("source_timestamp") or 0) or received
        if self.failure:
            self.dropped += 1
            return
        try:
            if not self.writer.has_topic(topic):
                publishers = self.get_publishers_info_by_topic(topic)
                self.writer.add_topic(topic, msgtype, offered_qos(publishers))
            self.writer.write(topic, data, received)
        except WRITE_ERRORS as exc:
            self._fail(exc)
            return
        if self.scene is not None:
            self.scene.take_cdr(topic, msgtype, data)

    def _fail(self, exc: Exception) -> None:
        """The bag cannot be written (ENOSPC, EIO...): close it with what is on disk, stop."""
        why = getattr(exc, "strerror", None) or str(exc).splitlines()[0]
        self.failure = f"cannot write the bag: {why}"
        self.exit_status = exit_status.FAILED
        self.get_logger().error(f"{self.writer.path}: {self.failure}; closing it and stopping")
        self.diagnostics.logged(self.failure)  # its status says the same: one line
        try:
            self.writer.close()
        except WRITE_ERRORS as again:  # sqlite3 says "disk I/O error" as often as ENOSPC
            why = getattr(again, "strerror", None) or str(again).splitlines()[0]
            self.get_logger().error(f"{self.writer.path}: not closed whole: {why}")
        self._status()

    def _flush(self) -> None:
        if self.failure or self.writer.closed:
            return
        try:
            written = sum(self.writer.counts.values())
            self.writer.flush()
            self.flushed = written
        except WRITE_ERRORS as exc:
            self._fail(exc)

    def _status(self) -> None:
        """What the recorder hears: publishers discovered and messages written, per topic."""
        values: dict[str, object] = {
            "bag": str(self.writer.path),
            "storage": self.writer.storage,
            "messages": sum(self.writer.counts.values()),
            "dropped": self.dropped,
            "flushed": self.flushed,
            "failure": self.failure,
        }
        for topic in self.names:
            values[f"publishers:{topic}"] = self.count_publishers(topic)
            values[f"messages:{topic}"] = self.writer.counts.get(topic, 0)
        for topic, reason in self.skipped.items():
            values[f"skipped:{topic}"] = reason
        status = to_status(
            self.get_fully_qualified_name(),
            values,
            level=ERROR if self.failure else OK,
            message=self.failure,
        )
        self.pub_status.publish(status)
        self.diagnostics.update(status)

    def _discover(self) -> None:
        if not self.pending:
            return
        known = dict(self.get_topic_names_and_types())
        for topic in list(self.pending):
            types = known.get(topic)
            if not types:
                continue
            self.pending.discard(topic)
            if len(types) > 1:
                self.get_logger().warning(f"{topic}: several types {types}; recording {types[0]}")
            infos = self.get_publishers_info_by_topic(topic)
            self._subscribe(topic, types[0], subscription_qos(infos))

    def drain(self, limit_s: float, quiet_s: float) -> None:
        """Take the messages published before now that are still on their way.

        A recorder behind a fast run (or starved of CPU) has messages queued in DDS or
        not yet received. It goes on taking messages (later ones too, as they come in
        any order across topics) until none published before now came for
        ``quiet_s``, or ``limit_s`` passed. (What a recorder did not receive at all,
        frozen or with its socket buffers full, the publishers send again after their
        next heartbeat, seconds later: a ``quiet_s`` above that waits for it.)
        """
        executor = self.executor
        if executor is None:
            return  # not being spun: nothing comes in
        stop_ns = time.time_ns()
        end = time.monotonic() + limit_s
        quiet_until = time.monotonic() + quiet_s
        while time.monotonic() < min(end, quiet_until):
            before = sum(self.writer.counts.values())
            executor.spin_once(timeout_sec=0.02)
            took = sum(self.writer.counts.values()) != before
            if took and self.last_sent <= stop_ns:
                quiet_until = time.monotonic() + quiet_s

    def destroy_node(self) -> None:
        """Record what DDS already received, close the bag, then destroy the node."""
        writer = getattr(self, "writer", None)
        if writer is not None and not writer.closed:
            if self.context.ok():
                self.drain(
                    float(self.values["drain_limit"]),
                    float(self.values["drain_quiet"]),
                )
            try:
                writer.close()
            except WRITE_ERRORS as exc:
                self.get_logger().error(
                    f"{writer.path}: not closed whole ({exc}); recover_bag makes a bag of it"
                )
                self.exit_status = exit_status.FAILED
            if self.scene is not None:
                try:
                    self.scene.close()
                except Exception as exc:  # the SDK's own error, or the rename's OSError
                    self.get_logger().error(
                        f"{writer.path}: the Foxglove scene not finished: {exc}"
                    )
            counts = ", ".join(f"{t}={n}" for t, n in writer.counts.items())
            self.get_logger().info(f"bag {writer.path} closed: {counts or 'no messages'}")
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run surveillance_sim recorder_node``.

    Exit status 0; 2 for bad parameters; 1 when the bag could not be written (a full
    disk): the node stops then, after closing the bag with what is on disk.
    """
    return run_node(
        RecorderNode,
        args,
        (BagError, FeedError, InputError),
        finished=lambda n: bool(getattr(n, "failure", "")),
        table=TABLE,
        summary=SUMMARY,
    )


if __name__ == "__main__":
    sys.exit(main())
