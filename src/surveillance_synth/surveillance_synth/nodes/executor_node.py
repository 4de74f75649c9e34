"""``executor_node``: runs a synthesized strategy against the simulator or a robot.

A thin adapter around :class:`surveillance_synth.runtime.execution.Executor` and
:class:`surveillance_synth.runtime.evidence.StepPairing` (which pairs each step's agent pose and
detection by their step stamp, ROS-free). It takes the grid geometry from its ``world``
(a world file, or a Nav2 map with its overlay: cell size and origin), or else from the
latched map, checked against the strategy's game and the expected cell size and origin
(``cell_size``, 1 m, and the frame's origin without a world); it checks
every message, and answers each step with its waypoint, both beliefs as OccupancyGrids
and a status (step, strategy node, belief sizes, threshold, predicate values, fault
counters; WARN while lost). Malformed messages and faults are
logged and counted; the node never stops on input.
"""

from __future__ import annotations

import functools
import sys
import time
from collections import Counter
from typing import Any, Literal

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from visualization_msgs.msg import MarkerArray

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import (
    belief_msg,
    detection_cell,
    map_from_msg,
    pose_cell,
    pose_msg,
)
from surveillance_msgs_py.diagnostics import Diagnostics
from surveillance_msgs_py.graph import PublisherWatch
from surveillance_msgs_py.grid import GridGeometry, MessageError
from surveillance_msgs_py.markers import MARKERS_RATE, MarkerStream, layout_markers, step_markers
from surveillance_msgs_py.node_main import run_node
from surveillance_msgs_py.param_table import Param
from surveillance_msgs_py.params import declare_params, frame_param
from surveillance_msgs_py.queued import queued
from surveillance_msgs_py.robot import restamp
from surveillance_msgs_py.status import ERROR, OK, WARN, to_status
from surveillance_synth.check.composition import region_games, region_named
from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.inputs import load_strategy
from surveillance_synth.formats.world import World
from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.region import margin_of
from surveillance_synth.nodes import on_time
from surveillance_synth.runtime.evidence import NOT_ERRORS, StepPairing
from surveillance_synth.runtime.execution import (
    FAULTS,
    RECOVERY_STATES,
    Decision,
    Executor,
)
from surveillance_synth.runtime.recovery import BackgroundRecovery
from surveillance_synth.runtime.region_execution import (
    PEER_INFO,
    PeerEvidence,
    PeerSightings,
    RegionLayout,
    map_layout,
)
from surveillance_synth.runtime.world_params import load_world, world_geometry, world_params

PENDING_LIMIT = 16
#: The node's default for ``recovery_seconds``: the synthesis runs in a thread, so it
#: may take longer than the executor's in-line default (RESOLVE_SECONDS).
RECOVERY_SECONDS = 5.0
#: Counts that are no input errors: what a healthy run does too (the simulator repeats
#: step 0 until it is answered, and a repeat within AGAIN_PERIOD is not answered again;
#: a pose may come before the latched map).
INFO = NOT_ERRORS | {"dropped_repeated_answer", "before_map", *PEER_INFO}
#: Messages taken from a subscription's queue in one callback.
DRAIN_BATCH = 4096
#: Messages remembered to drop exact repeats without deserializing them.
RECENT = 256
#: Seconds between two repeated answers to a repeated step 0 (a flood of them is not
#: answered with a flood).
AGAIN_PERIOD = 0.02
#: Steps whose detection is kept for the markers' sighting.
SEEN_KEPT = 64
#: Seconds between looks at a held waypoint's recovery jobs.
HOLD_POLL = 0.005
#: The partition and label markers go out with the first markers and every this many
#: arrays after (they do not change, and on a large map they are the markers' whole cost).
LAYOUT_EVERY = 50


def _passed(data: bytes, last: int | None) -> bool:
    """Whether a serialized stamped message is for a step before ``last``, but not step 0.

    Step 0 after later steps may start a new run (the simulator was reset): it goes on
    to the pairing even when its bytes repeat the run's first step 0.
    """
    if last is None or len(data) < 8:
        return False
    order: Literal["little", "big"] = "little" if data[1] & 1 else "big"
    step = int.from_bytes(data[4:8], order, signed=True)
    return 0 < step < last or (step == last and last > 0)


WORLD_HELP = (
    "Optional: the strategy's world file, or a Nav2 map with 'overlay'; "
    "gives the geometry (a map of another resolution or origin is refused)."
)

#: The executor's parameters besides the world's (:func:`world_params`).
PARAMS = (
    Param("strategy", "", "surveillance-strategy/1 file to run (required)."),
    Param(
        "clock",
        "lockstep",
        "'lockstep': steps are the simulator's step stamps; 'time': a robot's poses, "
        "detections and clock (see on_time).",
    ),
    Param(
        "sources",
        ["sim_node"],
        "The nodes whose poses and detections are followed (relative names; [''] for any): "
        "while another publishes there it is named, and no new run starts.",
    ),
    Param(
        "recovery_wait",
        0.3,
        "Lockstep, lost: seconds a waypoint waits for the recovery jobs of the state it "
        "leads to (the simulator waits for it; keep it under its waypoint_timeout).",
        0.0,
        60.0,
    ),
    Param("max_step_gap", 100, "A step this far past the last one is implausible and refused.", 1),
    Param(
        "recovery_states",
        RECOVERY_STATES,
        "Lost: belief states a search for a way back may explore; 0: none.",
        0,
    ),
    Param(
        "recovery_seconds",
        RECOVERY_SECONDS,
        "Lost: seconds a synthesis from the current belief may take, in a thread while "
        "the agent searches; 0: none.",
        0.0,
        600.0,
    ),
    Param(
        "peers",
        [""],
        "A team's other drones (their namespaces, e.g. ['drone_b']): their poses and "
        "detections narrow this drone's exact belief (needs 'world'). [''] for none.",
    ),
    MARKERS_RATE,
)
#: Most peers a drone listens to.
MAX_PEERS = 16


class ExecutorNode(Node):
    """Strategy, exact and abstract belief, waypoints and faults over DDS."""

    def __init__(self) -> None:
        super().__init__("executor_node")
        values = declare_params(self, (*PARAMS, *on_time.PARAMS, *world_params(WORLD_HELP)))
        if values["clock"] not in ("lockstep", "time"):
            raise InputError(f"clock: expected 'lockstep' or 'time', got {values['clock']!r}")
        self.frame = frame_param(self)
        path = str(values["strategy"])
        if not path:
            raise InputError("strategy: the executor needs a strategy file (parameter 'strategy')")
        self.max_gap = int(values["max_step_gap"])
        self.runner = Executor(load_strategy(path))
        self.runner.recovery_states = int(values["recovery_states"])
        self.runner.resolve_seconds = float(values["recovery_seconds"])
        # a lost executor searches while its way back is computed in a thread: pose and
        # detection handling never waits for it
        self.runner.deferred = True
        self.recovery = BackgroundRecovery()  # plans back: milliseconds
        self.synthesis = BackgroundRecovery()  # strategies from the belief: seconds
        self.recovery_wait = float(values["recovery_wait"])
        self._held: tuple[PoseStamped, float] | None = None
        # runs only while a waypoint is held (a timer always on woke the node 200 times
        # a second: a lockstep run's largest cost after publishing)
        self.hold_timer = self.create_timer(HOLD_POLL, self._release_held)
        self.hold_timer.cancel()
        self.pairing = StepPairing(self.runner, max_gap=self.max_gap, pending_limit=PENDING_LIMIT)
        game = self.runner.game
        # where the game sits on the map: a grid game's cells for both sides, or a
        # region's (its drone's area; the region's cells, and 'out', which has no cell)
        self.layout = map_layout(game)
        self.cells = self.layout.cells
        self.agent_cells = self.layout.area
        self.location = self.layout.cell_index
        self.agent_location = {c: i for i, c in enumerate(self.agent_cells)}
        self.region = self.layout.outside is not None
        self._place(values)
        self.counts: Counter[str] = Counter()
        self.buchi_visits: Counter[str] = Counter()
        self.last: Decision | None = None

        self._create_publishers(values)
        strategy = self.runner.strategy
        self.blocks = [self._cells_of(b) for b in strategy.partition.blocks]
        self.labels = {
            name: [self.agent_cells[a] for a in sorted(locs)]
            for name, locs in game.agent_labels.items()
        }
        self._seen_at: dict[int, int | None] = {}
        self._layout_in = 0  # marker arrays until the layout goes out again
        self.diagnostics = Diagnostics(self)
        self.map_topic = self.create_subscription(
            OccupancyGrid, topics.MAP, self._on_map, qos.LATCHED
        ).topic_name
        self._recent: dict[bytes, None] = {}
        self._again_at = 0.0
        self.on_time: on_time.OnTime | None = None
        if values["clock"] == "time":
            self.on_time = on_time.OnTime(self, values)
        else:
            # raw: a message is deserialized only when it is not a repeat of one just seen
            self.sub_pose = self.create_subscription(
                PoseStamped, topics.AGENT_POSE, self._on_pose, qos.INPUT, raw=True
            )
            self.sub_detection = self.create_subscription(
                PointStamped, topics.DETECTION, self._on_detection, qos.INPUT, raw=True
            )
        self._listen_to_peers([str(p) for p in values["peers"] if str(p)])
        self.pose_topic = self.resolve_topic_name(topics.AGENT_POSE)
        self.source_watch = PublisherWatch(
            self, [topics.AGENT_POSE, topics.DETECTION], [str(n) for n in values["sources"]]
        )
        self.get_logger().info(
            f"strategy {path}: {len(self.runner.strategy)} nodes, spec {self.runner.spec.text}"
        )

    def _listen_to_peers(self, peers: list[str]) -> None:
        """Subscribe to each peer's pose and detection (absolute: in its namespace).

        On time, to each peer's detections alone (:class:`PeerSightings`).
        """
        self.peer_names = peers
        self.peers: PeerEvidence | None = None
        self.sightings: PeerSightings | None = None
        if not peers:
            return
        if len(peers) > MAX_PEERS:
            raise InputError(f"peers: at most {MAX_PEERS} drones, got {len(peers)}")
        if self.on_time is not None:
            self.sightings = self.on_time.listen_to(peers)
            return
        if self.world is None:
            raise InputError("peers: the executor needs its world to know what a peer sees")
        grid = self.world.grid
        visible = grid.visibility()
        free = grid.free
        row = {c: i for i, c in enumerate(free)}

        def sight(cell: int) -> set[int]:
            return {free[t] for t in bitset.members(visible[row[cell]])} if cell in row else set()

        self.peers = PeerEvidence(self.runner, self.layout, sight, len(peers))
        for i, name in enumerate(peers):
            base = "/" + name.strip("/")
            for msg_type, topic, pose in (
                (PoseStamped, topics.AGENT_POSE, True),
                (PointStamped, topics.DETECTION, False),
            ):
                callback = functools.partial(self._on_peer, i, pose=pose)
                self.create_subscription(msg_type, f"{base}/{topic}", callback, qos.INPUT)

    def _on_peer(self, peer: int, msg: Any, *, pose: bool) -> None:
        """A peer's pose or detection: checked, then paired by step (PeerEvidence)."""
        assert self.peers is not None
        if self.geometry is None:
            self.counts["before_map"] += 1
            return
        try:
            step, cell = (pose_cell if pose else detection_cell)(self.geometry, msg)
            if cell is not None and cell in self.obstacles:
                raise MessageError(f"cell {cell} is an obstacle")
        except MessageError as exc:
            self._reject("peer_pose" if pose else "peer_detection", exc)
            return
        if pose:
            assert cell is not None
            self.peers.pose(peer, step, cell)
        else:
            self.peers.detection(peer, step, cell)

    def _cells_of(self, locations: int) -> list[int]:
        """The map cells of a set of target locations (a region's 'out' has none)."""
        cells = self.cells
        return [cells[t] for t in bitset.members(locations) if t < len(cells)]

    def layout_cells(self) -> set[int]:
        """Every map cell the strategy's game names (both sides')."""
        return set(self.cells) | set(self.agent_cells)

    def _location_of(self, cell: int, *, pose: bool) -> int | None:
        """A pose's agent location, or a detection's target location (None: unseen there).

        A region's drone outside its area is refused; a sighting outside its region is
        "not seen" in its region's game (the target is at 'out').
        """
        if pose:
            loc = self.agent_location.get(cell)
            if loc is None:
                where = "outside the strategy's area" if self.region else "an obstacle"
                raise MessageError(f"cell {cell} is {where}")
            return loc
        if cell in self.obstacles:
            raise MessageError(f"cell {cell} is an obstacle")
        loc = self.location.get(cell)
        if loc is None and not self.region:
            raise MessageError(f"cell {cell} is an obstacle")
        return loc

    def _place(self, values: dict[str, Any]) -> None:
        """The geometry: the world's when given, else the map's when it comes."""
        self.geometry: GridGeometry | None = None
        self.obstacles: frozenset[int] = frozenset()
        self.world = world = load_world(values, team=self.region)
        #: the game's target speed in cells a step (the world's; else read off the moves)
        self.target_speed_cells = world.grid.target_speed if world is not None else None
        if world is not None:
            if not _world_game(world, self.layout).same_as(self.runner.game):
                raise InputError(f"world: {values['world']} is not the strategy's game")
            self.geometry = world_geometry(world, self.frame)
            self.obstacles = world.grid.obstacles
        cell = float(values["cell_size"]) or 1.0
        self.expected = (
            (self.geometry.cell_size, self.geometry.origin) if self.geometry else (cell, (0.0, 0.0))
        )

    def _create_publishers(self, values: dict[str, Any]) -> None:
        """The per-decision outputs (lockstep waypoints, beliefs, status, markers)."""
        self.pub_waypoint = qos.quiet_publisher(self, PoseStamped, topics.WAYPOINT, qos.STEP)
        self.pub_exact = qos.quiet_publisher(self, OccupancyGrid, topics.BELIEF_EXACT, qos.STEP)
        self.pub_abstract = qos.quiet_publisher(
            self, OccupancyGrid, topics.BELIEF_ABSTRACT, qos.STEP
        )
        self.pub_status = qos.quiet_publisher(
            self, DiagnosticStatus, topics.EXECUTOR_STATUS, qos.STEP
        )
        self.markers = MarkerStream(
            self,
            qos.quiet_publisher(self, MarkerArray, topics.MARKERS, qos.STEP),
            float(values["markers_rate_hz"]),
        )

    # -- input ----------------------------------------------------------------------
    def _reject(self, what: str, exc: Exception) -> None:
        self.counts[f"malformed_{what}"] += 1
        self.get_logger().warning(f"malformed {what}: {exc}")

    def _on_map(self, msg: OccupancyGrid) -> None:
        try:
            geometry, obstacles = map_from_msg(msg, self.frame)
        except MessageError as exc:
            self._reject("map", exc)
            return
        free = {c for c in range(geometry.rows * geometry.cols) if c not in obstacles}
        why = ""
        if free != set(self.cells) and not (self.region and free >= self.layout_cells()):
            why = "the map's free cells are not the strategy's game"
        elif geometry.cell_size != self.expected[0]:
            why = (
                f"the map's resolution {geometry.cell_size:g} m is not the cell size "
                f"{self.expected[0]:g} m (parameter cell_size, or the world's)"
            )
        elif geometry.origin != self.expected[1]:
            why = (
                f"the map's origin ({geometry.origin[0]:g}, {geometry.origin[1]:g}) is not "
                f"({self.expected[1][0]:g}, {self.expected[1][1]:g}) (the world's geometry)"
            )
        if why:
            self.counts["map_mismatch"] += 1
            self.get_logger().error(f"{why}: map ignored")
            values = {f"input:{k}": n for k, n in sorted(self.counts.items())}
            self.diagnostics.update(to_status(self.get_name(), values, level=ERROR, message=why))
            return
        self.geometry, self.obstacles = geometry, obstacles
        self.get_logger().info(f"map {geometry.rows}x{geometry.cols}, cell {geometry.cell_size} m")

    def _on_pose(self, data: bytes) -> None:
        self._take(self.sub_pose, data, PoseStamped, pose=True)

    def _on_detection(self, data: bytes) -> None:
        self._take(self.sub_detection, data, PointStamped, pose=False)

    def _take(self, sub: Subscription, first: bytes, msg_type: type, *, pose: bool) -> None:
        """Take ``first``, then what else is queued on ``sub`` (at most :data:`DRAIN_BATCH`).

        Taking the queue in one callback skips the executor's cost per message, and a
        message whose bytes repeat one of the last :data:`RECENT` is dropped before it
        is deserialized (counted): a flood of one message costs a dictionary look-up each,
        so the genuine messages behind it are reached in time.
        """
        what = "pose" if pose else "detection"
        recent, dropped = self._recent, 0
        for data, _ in queued(sub, msg_type, first, limit=DRAIN_BATCH):
            # exact repeats of a past step are dropped here; the step to come and a
            # repeated step 0 (answered again) go on to the pairing
            if data in recent and _passed(data, self.pairing.last_step):
                dropped += 1
            else:
                self._fresh(data, msg_type, pose=pose)
        self.counts[f"dropped_repeated_{what}"] += dropped

    def _fresh(self, data: bytes, msg_type: type, *, pose: bool) -> None:
        what = "pose" if pose else "detection"
        self._recent[data] = None
        if len(self._recent) > RECENT:
            del self._recent[next(iter(self._recent))]
        try:
            msg = deserialize_message(data, msg_type)
        except Exception as exc:  # bytes that are no such message
            self._reject(what, exc)
            return
        self._evidence(msg, pose=pose)

    def _evidence(self, msg: Any, *, pose: bool) -> None:
        """Check a pose or detection message, then hand it to the step pairing."""
        what = "pose" if pose else "detection"
        if self.geometry is None:
            self.counts["before_map"] += 1
            return
        try:
            cell: int | None
            step, cell = (pose_cell if pose else detection_cell)(self.geometry, msg)
            loc = None if cell is None else self._location_of(cell, pose=pose)
        except MessageError as exc:
            self._reject(what, exc)
            return
        start = time.perf_counter()
        # another simulator on the topics (or a publisher whose name is not known yet):
        # it is named, and cannot start a new run here
        watch = self.source_watch
        # a step 0 after later steps may start a new run: the graph is looked at now, so
        # a second simulator that came up since the last look is seen before it is followed
        fresh = step == 0 and bool(self.pairing.last_step)
        self.pairing.guarded = bool(watch.others(fresh=fresh)) or (
            bool(watch.expected) and watch.unnamed
        )
        self.take_recovery()
        if not pose:
            self._seen_at[step] = cell
            if len(self._seen_at) > SEEN_KEPT:
                del self._seen_at[next(iter(self._seen_at))]
        if pose:
            assert loc is not None
            answers = self.pairing.pose(step, loc)
        else:
            answers = self.pairing.detection(step, loc)
        for answer in answers:
            if answer.again:
                now = time.monotonic()
                if now - self._again_at < AGAIN_PERIOD:
                    self.counts["dropped_repeated_answer"] += 1
                    continue
                self._again_at = now
            if self.peers is not None:
                # the peers' evidence of this step narrows the belief before it goes out
                self.peers.decided(answer.decision.step)
                answer.decision.exact = self.runner.exact
            self.publish_decision(
                answer.decision,
                again=answer.again,
                decide_s=answer.seconds,
                evidence_s=time.perf_counter() - start,
            )

    # -- output ---------------------------------------------------------------------
    def publish_decision(
        self,
        d: Decision,
        *,
        again: bool = False,
        decide_s: float = 0.0,
        evidence_s: float = 0.0,
        stamp: Time | None = None,
        extra: dict[str, Any] | None = None,
    ) -> None:
        """Publish a decision: waypoint (lockstep), beliefs, markers, status.

        In lockstep everything is stamped with the step; on time (``stamp`` given) with
        the node's clock, the waypoint being the caller's (a goal with altitude and
        heading), and ``extra`` adds the time assumption's figures to the status.
        """
        g = self.geometry
        assert g is not None
        if stamp is None:
            self._send_waypoint(d, again=again)
        exact = self._cells_of(d.exact)
        abstract = [] if d.abstract is None else self._cells_of(d.abstract)
        seen = (
            self._seen_at.get(d.step) if stamp is None else _seen_cell(d, self.cells, self.runner)
        )
        for pub, msg in (
            (self.pub_exact, belief_msg(g, self.obstacles, exact, d.step)),
            (self.pub_abstract, belief_msg(g, self.obstacles, abstract, d.step)),
        ):
            if stamp is not None:
                restamp(msg, stamp)
            pub.publish(msg)
        self.markers.offer(lambda: self._marker_arrays(d, exact, seen, _sizes(extra), stamp))
        others = self.source_watch.others()
        values = self._status_values(d, again=again, decide_s=decide_s, evidence_s=evidence_s)
        values["foreign_sources"] = " ".join(others)
        values.update(extra or {})
        level, message = self._status_level(d, values, others)
        status = to_status(self.get_name(), values, level=level, message=message)
        self.pub_status.publish(status)
        self.diagnostics.update(status)
        self.last = d
        self._ask_recovery()

    def _send_waypoint(self, d: Decision, *, again: bool) -> None:
        """Lockstep: the waypoint for the step, or held for the recovery jobs when lost."""
        g = self.geometry
        assert g is not None
        self._release_held()
        waypoint = pose_msg(g, self.agent_cells[d.waypoint], d.step)
        if self.runner.wanted is not None and self.recovery_wait > 0 and not again:
            # lost, in lockstep: the simulator waits for this waypoint, so it waits for
            # the recovery jobs (for the state it leads to), at most recovery_wait
            self._held = (waypoint, time.monotonic() + self.recovery_wait)
            self.hold_timer.reset()
        else:
            self.pub_waypoint.publish(waypoint)

    def _status_values(
        self, d: Decision, *, again: bool, decide_s: float, evidence_s: float
    ) -> dict[str, Any]:
        """The status keys of a decision (README, "Status keys"); counts a GF visit."""
        ex, cells = self.runner, self.agent_cells
        values: dict[str, Any] = {
            "step": d.step,
            "node": "" if d.node is None else d.node,
            "agent": cells[d.agent],
            "waypoint": cells[d.waypoint],
            "exact_size": d.exact.bit_count(),
            "exact_unknown": ex.unknown(d),
            "abstract_size": "" if d.abstract is None else d.abstract.bit_count(),
            "exact_in_abstract": d.exact_in_abstract,
            "threshold": "" if ex.threshold is None else ex.threshold,
            # what the status claims: on a strategy node, from evidence without a fault
            "guarantee": d.node is not None and not d.faults and not ex.sighting,
            "resynced": d.resynced,
            "resyncs": ex.resyncs,
            "recovery": d.recovery,
            "resolves": ex.resolves,
            "recovery_jobs": self.recovery.jobs + self.synthesis.jobs,
            "recovery_busy": self.recovery.busy or self.synthesis.busy,
            "decide_us": round(decide_s * 1e6),
            "evidence_us": round(evidence_s * 1e6),
        }
        for atom in (*ex.spec.safety, *ex.spec.buchi):
            holds = ex.holds(atom, d)
            values[f"holds:{atom}"] = holds
            if atom in ex.spec.buchi and holds and not again:
                self.buchi_visits[str(atom)] += 1
        for atom in ex.spec.buchi:
            values[f"visits:{atom}"] = self.buchi_visits[str(atom)]
        for fault in FAULTS:
            values[f"fault:{fault}"] = ex.faults[fault]
        peer_counts = self.peers.counts if self.peers is not None else Counter()
        if self.sightings is not None:
            peer_counts = peer_counts + self.sightings.counts
        for key, n in sorted((self.counts + self.pairing.counts + peer_counts).items()):
            values[f"{'info' if key in INFO else 'input'}:{key}"] = n
        return values

    def _status_level(
        self, d: Decision, values: dict[str, Any], others: list[str]
    ) -> tuple[int, str]:
        """The status's level and message: faults, lost, recovered, refused input, strangers."""
        ex = self.runner
        message = ", ".join(d.faults)
        if d.node is None:
            message = ", ".join([*d.faults, "lost: no strategy node covers the exact belief"])
        elif d.recovery:
            message = ", ".join([*d.faults, f"recovered ({d.recovery})"])
        if ex.sighting:
            message = ", ".join([message, "finding the target: the spec is out of reach here"])
            message = message.strip(", ")
        refusing = self.on_time.refusing_now() if self.on_time is not None else ""
        if refusing:
            message = ", ".join(m for m in (message, refusing) if m)
        if others:
            message = ", ".join(m for m in (message, f"not following {' '.join(others)}") if m)
        level = WARN if d.faults or d.node is None or ex.sighting or refusing or others else OK
        broken = [str(a) for a in ex.spec.safety if not values[f"holds:{a}"]]
        if "belief_escaped" in d.faults or broken:
            level = ERROR
            message = ", ".join([message, *(f"G {a} violated" for a in broken)]).strip(", ")
        return level, message

    def _ask_recovery(self) -> None:
        """Lost (or a search found the target): ask the idle recovery jobs for the way back."""
        ex = self.runner
        wanted = ex.wanted
        if wanted is not None:
            if not self.recovery.busy:
                self.recovery.ask(lambda: ex.prepare(*wanted))
            if not self.synthesis.busy:
                self.synthesis.ask(lambda: ex.prepare(*wanted, synthesis=True))

    def _marker_arrays(
        self, d: Decision, exact: list[int], seen: int | None, text: str, stamp: Time | None
    ) -> list[MarkerArray]:
        """A decision's markers (and now and then the layout's), when they go out."""
        g = self.geometry
        assert g is not None
        cells = self.agent_cells
        arrays = [
            step_markers(
                g,
                d.step,
                agent=cells[d.agent],
                waypoint=cells[d.waypoint],
                seen=seen,
                belief=exact,
                text=text,
            )
        ]
        if self._layout_in == 0:
            self._layout_in = LAYOUT_EVERY
            arrays.append(layout_markers(g, d.step, blocks=self.blocks, labels=self.labels))
        self._layout_in -= 1
        if stamp is not None:
            for array in arrays:
                restamp(array, stamp)
        return arrays

    def _release_held(self) -> None:
        """Publish a held waypoint once its recovery jobs answered, or its time is up."""
        if self._held is None:
            return
        waypoint, deadline = self._held
        busy = self.recovery.busy or self.synthesis.busy
        if busy and time.monotonic() < deadline:
            return
        self._held = None
        self.hold_timer.cancel()
        self.pub_waypoint.publish(waypoint)

    def take_recovery(self) -> None:
        """Before evidence is decided: hand the executor the last recovery job's answer.

        The job was asked for the state after the move just sent; the next decision is
        where it applies.
        """
        for worker in (self.recovery, self.synthesis):
            answer = worker.take()
            if answer is not None:
                self.runner.adopt(answer)


def _world_game(world: World, layout: RegionLayout) -> SurveillanceGame:
    """The game a world makes for a strategy: its map's, or the region's of the layout."""
    if layout.outside is None:
        return world.to_game()
    name = region_named(world, set(layout.cells))
    region = world.regions[name]
    margin = margin_of(world.grid, region, set(layout.area))
    return region_games(world, {name: region}, margin)[0].game


def _sizes(extra: dict[str, Any] | None) -> str:
    """On time: the belief sizes the game assumes and time allows, for the markers."""
    if not extra or "belief_assumed" not in extra:
        return ""
    return f"belief {extra['belief_assumed']} (game) / {extra['belief_allowed']} (time)"


def _seen_cell(d: Decision, cells: tuple[int, ...], ex: Executor) -> int | None:
    """The grid cell a decision saw the target in (a belief of one cell in view), if any."""
    if d.exact.bit_count() == 1:
        t = d.exact.bit_length() - 1
        if ex.game.vis(d.agent, t):
            return cells[t]
    return None


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run surveillance_synth executor_node``."""
    return run_node(ExecutorNode, args, user_errors=(InputError,))


if __name__ == "__main__":
    sys.exit(main())
