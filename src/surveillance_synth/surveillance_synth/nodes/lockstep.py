"""The executor node in lockstep (``clock:=lockstep``): messages in, a run's outputs out.

Poses and detections stamped with the simulator's step (and a team's peers' own) are
read off their messages and handed to the ROS-free
:class:`~surveillance_synth.runtime.strategy_run.StrategyRun`, whose outputs go out
through :class:`~surveillance_synth.nodes.decision_topics.DecisionTopics`. The inputs
are taken raw: a flood of one message costs a dictionary look-up each, and is dropped
before it is deserialized, so the genuine messages behind it are reached in time.
"""

from __future__ import annotations

import functools
from typing import Any, Literal

from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.burst import burst
from surveillance_msgs_py.convert import detection_cell, pose_cell
from surveillance_msgs_py.graph import PublisherWatch
from surveillance_msgs_py.grid import MessageError
from surveillance_msgs_py.rcl_take import library_problem
from surveillance_msgs_py.sources import Drained, SourceGate, sourced_subscription
from surveillance_synth.formats.errors import InputError
from surveillance_synth.model import bitset
from surveillance_synth.nodes.decision_topics import DecisionTopics
from surveillance_synth.runtime.decision import Output
from surveillance_synth.runtime.strategy_run import StrategyRun

#: Messages taken from a subscription's queue in one callback.
DRAIN_BATCH = 4096
#: Messages remembered to drop exact repeats without deserializing them.
RECENT = 256
#: Seconds between looks at a held waypoint's way-back jobs.
HOLD_POLL = 0.005


def passed(data: bytes, last: int | None) -> bool:
    """Whether a serialized stamped message is for a step before ``last``, but not step 0.

    Step 0 after later steps may start a new run (the simulator was reset): it goes on
    to the pairing even when its bytes repeat the run's first step 0.
    """
    if last is None or len(data) < 8:
        return False
    order: Literal["little", "big"] = "little" if data[1] & 1 else "big"
    step = int.from_bytes(data[4:8], order, signed=True)
    return 0 < step < last or (step == last and last > 0)


class LockstepInputs:
    """The lockstep subscriptions of an executor node (module docstring)."""

    def __init__(
        self, node: Node, run: StrategyRun, out: DecisionTopics, watch: PublisherWatch
    ) -> None:
        self.node, self.run, self.out, self.watch = node, run, out, watch
        self._recent: dict[bytes, None] = {}
        # raw: a message is deserialized only when it is not a repeat of one just seen,
        # and (where messages come with their publisher's gid) only from the sources
        sources = [n for n in watch.expected_names if n]
        self.gate = SourceGate(node, (topics.AGENT_POSE, topics.DETECTION), sources)
        self.gated = True
        self.sub_pose: Subscription | None = None
        self.sub_detection: Subscription | None = None
        for msg_type, topic, pose in (
            (PoseStamped, topics.AGENT_POSE, True),
            (PointStamped, topics.DETECTION, False),
        ):
            sourced = sourced_subscription(
                node,
                msg_type,
                topic,
                qos.INPUT,
                gate=self.gate,
                callback=functools.partial(self._drained, msg_type, pose=pose),
                limit=DRAIN_BATCH,
            )
            if sourced is None:
                self.gated = False
                callback = self._on_pose if pose else self._on_detection
                sub = node.create_subscription(msg_type, topic, callback, qos.INPUT, raw=True)
                if pose:
                    self.sub_pose = sub
                else:
                    self.sub_detection = sub
        if not self.gated:
            node.get_logger().warning(
                f"inputs not gated by publisher ({library_problem()}): strangers are named only"
            )
        # runs only while a waypoint is held (a timer always on woke the node 200 times
        # a second: a lockstep run's largest cost after publishing)
        self.hold_timer = node.create_timer(HOLD_POLL, self._release_held)
        self.hold_timer.cancel()

    def listen_to_peers(self, peers: list[str]) -> None:
        """Subscribe to each peer's pose and detection (absolute: in its namespace)."""
        world = self.run.world
        if world is None:
            raise InputError("peers: the executor needs its world to know what a peer sees")
        grid = world.grid
        visible, free = grid.visibility(), grid.free
        row = {c: i for i, c in enumerate(free)}

        def sight(cell: int) -> set[int]:
            return {free[t] for t in bitset.members(visible[row[cell]])} if cell in row else set()

        self.run.listen_to_peers(len(peers), sight)
        for i, name in enumerate(peers):
            base = "/" + name.strip("/")
            for msg_type, topic, pose in (
                (PoseStamped, topics.AGENT_POSE, True),
                (PointStamped, topics.DETECTION, False),
            ):
                callback = functools.partial(self._on_peer, i, pose=pose)
                self.node.create_subscription(msg_type, f"{base}/{topic}", callback, qos.INPUT)

    def _on_peer(self, peer: int, msg: Any, *, pose: bool) -> None:
        """A peer's pose or detection: checked, then paired by step (PeerEvidence)."""
        g = self.run.geometry
        if g is None:
            self.run.counts["before_map"] += 1
            return
        what = "peer_pose" if pose else "peer_detection"
        try:
            step, cell = (pose_cell if pose else detection_cell)(g, msg)
            self.run.peer_evidence(peer, step, cell, pose=pose)
        except MessageError as exc:
            self._refuse(what, exc)

    def _refuse(self, what: str, exc: Exception) -> None:
        self.node.get_logger().warning(self.run.refused(what, exc))

    def _on_pose(self, data: bytes) -> None:
        assert self.sub_pose is not None
        self._take(self.sub_pose, data, PoseStamped, pose=True)

    def _on_detection(self, data: bytes) -> None:
        assert self.sub_detection is not None
        self._take(self.sub_detection, data, PointStamped, pose=False)

    def _take(self, sub: Subscription, first: bytes, msg_type: type, *, pose: bool) -> None:
        """Take ``first``, then what else is queued on ``sub`` (at most :data:`DRAIN_BATCH`).

        Taking the queue in one callback skips the executor's cost per message, and a
        message whose bytes repeat one of the last :data:`RECENT` is dropped before it
        is deserialized (counted).
        """
        what = "pose" if pose else "detection"
        recent, dropped = self._recent, 0
        for data, _ in burst(sub, msg_type, first, limit=DRAIN_BATCH):
            # exact repeats of a past step are dropped here; the step to come and a
            # repeated step 0 (answered again) go on to the pairing
            if data in recent and passed(data, self.run.pairing.last_step):
                dropped += 1
            else:
                self._fresh(data, msg_type, pose=pose)
        self.run.counts[f"dropped_repeated_{what}"] += dropped

    def _drained(self, msg_type: type, drained: Drained, *, pose: bool) -> None:
        """A drain of the gate's admitted messages: :meth:`_take`'s, without the burst."""
        what = "pose" if pose else "detection"
        counts = self.run.counts
        counts[f"stranger_{what}"] += drained.stranger
        # (a step's message is sent again until answered: one of a publisher the graph
        # does not name yet is not kept aside here)
        counts[f"unknown_publisher_{what}"] += drained.unknown + len(drained.pending)
        counts[f"flood_{what}"] += drained.flood + drained.oversize
        dropped = 0
        for data, _ in drained.messages:
            if data in self._recent and passed(data, self.run.pairing.last_step):
                dropped += 1
            else:
                self._fresh(data, msg_type, pose=pose)
        counts[f"dropped_repeated_{what}"] += dropped

    def _fresh(self, data: bytes, msg_type: type, *, pose: bool) -> None:
        what = "pose" if pose else "detection"
        self._recent[data] = None
        if len(self._recent) > RECENT:
            del self._recent[next(iter(self._recent))]
        try:
            msg = deserialize_message(data, msg_type)
        except Exception as exc:  # bytes that are no such message
            self._refuse(what, exc)
            return
        g = self.run.geometry
        if g is None:
            self.run.counts["before_map"] += 1
            return
        watch = self.watch
        try:
            step, cell = (pose_cell if pose else detection_cell)(g, msg)
            # another simulator on the topics (or a publisher whose name is not known
            # yet) is named, and cannot start a new run here; a step 0 after later steps
            # may start one: the graph is looked at now, so a second simulator that came
            # up since the last look is seen before it is followed
            fresh = step == 0 and bool(self.run.pairing.last_step)
            guarded = bool(watch.others(fresh=fresh)) or (bool(watch.expected) and watch.unnamed)
            strangers = sorted(set(watch.others()) | set(self.gate.strangers()))
            outputs = self.run.evidence(step, cell, pose=pose, guarded=guarded, strangers=strangers)
        except MessageError as exc:
            self._refuse(what, exc)
            return
        for out in outputs:
            self._publish(out)

    def _publish(self, out: Output) -> None:
        g = self.run.geometry
        assert g is not None
        self.out.publish(out, g, self.run.obstacles)
        if self.run.holding:
            self.hold_timer.reset()
        else:
            self.hold_timer.cancel()

    def _release_held(self) -> None:
        """Publish a held waypoint once its way-back jobs answered, or its time is up."""
        released = self.run.release_held()
        if released is not None:
            g = self.run.geometry
            assert g is not None
            self.hold_timer.cancel()
            self.out.send_waypoint(g, *released)
