"""One run of a synthesized strategy on a robot's or a simulator's evidence (ROS-free).

:class:`StrategyRun` owns everything the executor node does between a message in and
messages out: the strategy and its belief tracking (:class:`~surveillance_synth.runtime.
execution.Executor`), the step pairing of lockstep evidence (:class:`~surveillance_synth.
runtime.evidence.StepPairing`), the team's evidence (:mod:`~surveillance_synth.runtime.
region_execution`), the workers computing a lost executor's way back, the waypoint held
for them, the map's cells, and one :class:`~surveillance_synth.runtime.status.Status`
per decision. It takes typed evidence (a pose's cell, a detection's cell, a peer's,
the map's geometry) and returns typed outputs (:class:`Output`); the node only turns
messages into those calls and outputs into messages. On a robot's clock,
:class:`~surveillance_synth.runtime.timed_run.TimedRun` makes the steps and feeds the
decisions through :meth:`StrategyRun.output`.

The guarantee the status claims (Section III): on a strategy node, from evidence
without a fault, and not while only looking for the target.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from surveillance_msgs_py.grid import GridGeometry, MessageError
from surveillance_synth.check.composition import region_games, region_named
from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.world import World
from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.region import margin_of
from surveillance_synth.runtime.decision import Decision, Output
from surveillance_synth.runtime.evidence import NOT_ERRORS, StepPairing
from surveillance_synth.runtime.execution import Executor
from surveillance_synth.runtime.region_execution import (
    PEER_INFO,
    PeerEvidence,
    PeerSightings,
    RegionLayout,
    location_cells,
    map_layout,
)
from surveillance_synth.runtime.status import (
    ASSUMPTION_BREAKS,
    Fault,
    Level,
    RecoveryKind,
    Status,
    TimedFigures,
    split_counts,
)
from surveillance_synth.runtime.way_back import WayBackWorker
from surveillance_synth.solve.strategy import Strategy

#: Counts that are no input errors: what a healthy run does too (the simulator repeats
#: step 0 until it is answered, and a repeat within AGAIN_PERIOD is not answered again;
#: a pose may come before the latched map).
INFO = NOT_ERRORS | {
    "dropped_repeated_answer",
    "before_map",
    *PEER_INFO,
    # a message of a publisher the graph names a moment later, or one of a burst of a
    # publisher's (the newest are taken): the simulator repeats a step until answered
    "unknown_publisher_pose",
    "unknown_publisher_detection",
    "flood_pose",
    "flood_detection",
}
#: Evidence of steps waiting for their pair, at most.
PENDING_LIMIT = 16
#: Seconds between two repeated answers to a repeated step 0 (a flood of them is not
#: answered with a flood).
AGAIN_PERIOD = 0.02
#: Steps whose detection is kept for the markers' sighting.
SEEN_KEPT = 64
#: Most peers a drone listens to.
MAX_PEERS = 16


@dataclass(frozen=True)
class RunConfig:
    """The executor's settings of a run (the node's parameters, validated)."""

    max_step_gap: int = 100
    recovery_states: int = 2_000
    recovery_seconds: float = 5.0
    #: lockstep, lost: seconds a waypoint waits for the way-back jobs (0: never held)
    recovery_wait: float = 0.3


class StrategyRun:
    """A strategy run on evidence: belief, pairing, peers, way back, status (module doc)."""

    def __init__(self, strategy: Strategy, config: RunConfig, world: World | None) -> None:
        self.config = config
        self.executor = ex = Executor(strategy)
        ex.way_back.states = config.recovery_states
        ex.way_back.seconds = config.recovery_seconds
        # a lost executor searches while its way back is computed in a thread: evidence
        # handling never waits for it
        ex.deferred = True
        self.plans = WayBackWorker()  # plans back: milliseconds
        self.strategies = WayBackWorker()  # strategies from the belief: seconds
        self.pairing = StepPairing(ex, max_gap=config.max_step_gap, pending_limit=PENDING_LIMIT)
        game = ex.game
        # where the game sits on the map: a grid game's cells for both sides, or a
        # region's (its drone's area; the region's cells, and 'out', which has no cell)
        self.layout = map_layout(game)
        self.cells = self.layout.cells
        #: the map cell of every target location, its misses' copies too (None: 'out')
        self.location_cells = location_cells(game, self.layout)
        self.agent_cells = self.layout.area
        self.location = self.layout.cell_index
        self.agent_location = {c: i for i, c in enumerate(self.agent_cells)}
        self.region = self.layout.outside is not None
        self.world = world
        self.geometry: GridGeometry | None = None
        self.obstacles: frozenset[int] = frozenset()
        #: the game's target speed in cells a step (the world's; else read off the moves)
        self.target_speed_cells = world.grid.target_speed if world is not None else None
        self.counts: Counter[str] = Counter()
        self.buchi_visits: Counter[str] = Counter()
        self.last: Decision | None = None
        self.blocks = [self.cells_of(b) for b in strategy.partition.blocks]
        self.labels = {
            name: [self.agent_cells[a] for a in sorted(locs)]
            for name, locs in game.agent_labels.items()
        }
        self.peers: PeerEvidence | None = None
        self.sightings: PeerSightings | None = None
        self._seen_at: dict[int, int | None] = {}
        self._again_at = 0.0
        self._held: tuple[int, int, float] | None = None

    # -- the map -------------------------------------------------------------------
    def place(self, geometry: GridGeometry, name: str) -> None:
        """The world's geometry (the world, file ``name``, checked against the game first)."""
        world = self.world
        assert world is not None
        if not _world_game(world, self.layout).same_as(self.executor.game):
            raise InputError(f"world: {name} is not the strategy's game")
        self.geometry, self.obstacles = geometry, world.grid.obstacles

    def expected(self, cell_size: float) -> tuple[float, tuple[float, float]]:
        """The cell size and origin a map must have (the world's; else ``cell_size``, 0 0)."""
        g = self.geometry
        return (g.cell_size, g.origin) if g is not None else (cell_size or 1.0, (0.0, 0.0))

    def map_received(
        self,
        geometry: GridGeometry,
        obstacles: frozenset[int],
        expected: tuple[float, tuple[float, float]],
    ) -> str:
        """A map: taken as the geometry, or why not ('' when taken; counted)."""
        free = {c for c in range(geometry.rows * geometry.cols) if c not in obstacles}
        layout = set(self.cells) | set(self.agent_cells)
        why = ""
        if free != set(self.cells) and not (self.region and free >= layout):
            why = "the map's free cells are not the strategy's game"
        elif geometry.cell_size != expected[0]:
            why = (
                f"the map's resolution {geometry.cell_size:g} m is not the cell size "
                f"{expected[0]:g} m (parameter cell_size, or the world's)"
            )
        elif geometry.origin != expected[1]:
            why = (
                f"the map's origin ({geometry.origin[0]:g}, {geometry.origin[1]:g}) is not "
                f"({expected[1][0]:g}, {expected[1][1]:g}) (the world's geometry)"
            )
        if why:
            self.counts["map_mismatch"] += 1
        else:
            self.geometry, self.obstacles = geometry, obstacles
        return why

    def cells_of(self, locations: int) -> list[int]:
        """The map cells of a set of target locations, sorted (a region's 'out' has none).

        A world whose detector misses has several locations a cell (one for each count
        of misses so far): each cell is drawn once.
        """
        table = self.location_cells
        return sorted({c for t in bitset.members(locations) if (c := table[t]) is not None})

    def size(self, locations: int) -> int:
        """How many cells a set of target locations holds (a region's 'out' is one)."""
        cells = self.executor.model.cells
        return locations.bit_count() if cells is None else cells.count(locations)

    def input_counts(self) -> dict[str, int]:
        """Every input count of the run so far (the node's, the pairing's, the peers')."""
        counts = self.counts + self.pairing.counts
        for peers in (self.peers, self.sightings):
            if peers is not None:
                counts += peers.counts
        return dict(counts)

    def refused(self, what: str, why: object) -> str:
        """Count a malformed message (``what``: pose, detection, map...); the line to log."""
        self.counts[f"malformed_{what}"] += 1
        return f"malformed {what}: {why}"

    # -- lockstep evidence ---------------------------------------------------------
    def location_of(self, cell: int, *, pose: bool) -> int | None:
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

    def evidence(
        self, step: int, cell: int | None, *, pose: bool, guarded: bool, strangers: Sequence[str]
    ) -> list[Output]:
        """A lockstep pose (``cell``) or detection (``cell`` or None) of ``step``: its outputs.

        ``guarded``: another source publishes on the inputs (no new run may start);
        ``strangers``: the publishers named in the status. A cell the game does not have
        is a :class:`~surveillance_msgs_py.grid.MessageError` (the caller counts it with
        :meth:`refused`).
        """
        start = time.perf_counter()
        loc = None if cell is None else self.location_of(cell, pose=pose)
        self.pairing.guarded = guarded
        self.take_way_back()
        if pose:
            assert loc is not None
            answers = self.pairing.pose(step, loc)
        else:
            self._seen_at[step] = cell
            if len(self._seen_at) > SEEN_KEPT:
                del self._seen_at[next(iter(self._seen_at))]
            answers = self.pairing.detection(step, loc)
        outputs = []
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
                answer.decision.exact = self.executor.exact
            outputs.append(
                self.output(
                    answer.decision,
                    again=answer.again,
                    decide_s=answer.seconds,
                    evidence_s=time.perf_counter() - start,
                    strangers=strangers,
                )
            )
        return outputs

    def listen_to_peers(self, peers: int, sight: Callable[[int], set[int]]) -> PeerEvidence:
        """Lockstep: take ``peers`` other drones' poses and detections (``sight``: their view)."""
        if peers > MAX_PEERS:
            raise InputError(f"peers: at most {MAX_PEERS} drones, got {peers}")
        self.peers = PeerEvidence(self.executor, self.layout, sight, peers)
        return self.peers

    def peer_evidence(self, peer: int, step: int, cell: int | None, *, pose: bool) -> None:
        """A peer's pose (``cell``) or detection (``cell`` or None) of ``step``."""
        assert self.peers is not None
        if cell is not None and cell in self.obstacles:
            raise MessageError(f"cell {cell} is an obstacle")
        if pose:
            assert cell is not None
            self.peers.pose(peer, step, cell)
        else:
            self.peers.detection(peer, step, cell)

    # -- outputs -------------------------------------------------------------------
    def output(
        self,
        d: Decision,
        *,
        again: bool = False,
        decide_s: float = 0.0,
        evidence_s: float = 0.0,
        strangers: Sequence[str] = (),
        timed: TimedFigures | None = None,
        refusing: str = "",
        counts: tuple[Counter[str], frozenset[str]] | None = None,
    ) -> Output:
        """What decision ``d`` publishes; asks the way-back workers when lost.

        In lockstep the waypoint goes out now, or is held while the workers compute
        (:meth:`release_held`). On time (``timed`` given) the caller sends the goal;
        ``refusing`` says which input was refused lately and ``counts`` adds its own
        counts, with the keys among them that are no input errors.
        """
        status = self.status(
            d,
            again=again,
            decide_s=decide_s,
            evidence_s=evidence_s,
            strangers=strangers,
            timed=timed,
            refusing=refusing,
            counts=counts,
        )
        waypoint: int | None = None
        released: tuple[int, int] | None = None
        cell = self.agent_cells[d.waypoint]
        if timed is None:
            released, self._held = self.release_held(), None
            wait = self.config.recovery_wait
            if self.executor.wanted is not None and wait > 0 and not again:
                # lost, in lockstep: the simulator waits for this waypoint, so it waits
                # for the way-back jobs (for the state it leads to), at most recovery_wait
                self._held = (cell, d.step, time.monotonic() + wait)
            else:
                waypoint = cell
        seen = self._seen_at.get(d.step) if timed is None else self._seen_cell(d)
        out = Output(
            d,
            status,
            waypoint,
            released,
            self.agent_cells[d.agent],
            cell,
            self.cells_of(d.exact),
            [] if d.abstract is None else self.cells_of(d.abstract),
            seen,
            "" if timed is None else timed.sizes(),
        )
        self.last = d
        self._ask_way_back()
        return out

    def status(
        self,
        d: Decision,
        *,
        again: bool,
        decide_s: float,
        evidence_s: float,
        strangers: Sequence[str],
        timed: TimedFigures | None,
        refusing: str,
        counts: tuple[Counter[str], frozenset[str]] | None,
    ) -> Status:
        """The :class:`Status` of decision ``d`` (counts a ``GF`` visit)."""
        ex, cells = self.executor, self.agent_cells
        holds: dict[str, bool] = {}
        for atom in (*ex.spec.safety, *ex.spec.buchi):
            holds[str(atom)] = ex.holds(atom, d)
            if atom in ex.spec.buchi and holds[str(atom)] and not again:
                self.buchi_visits[str(atom)] += 1
        info, refused = split_counts(self.input_counts(), INFO)
        if counts is not None:
            more_info, more_refused = split_counts(*counts)
            info, refused = {**info, **more_info}, {**refused, **more_refused}
        level, message = self._level(d, holds, refusing, strangers)
        why_not = d.no_guarantee(sighting=ex.sighting)
        return Status(
            step=d.step,
            node=d.node,
            agent=cells[d.agent],
            waypoint=cells[d.waypoint],
            exact_size=self.size(d.exact),
            exact_unknown=ex.unknown(d),
            abstract_size=None if d.abstract is None else self.size(d.abstract),
            exact_in_abstract=d.exact_in_abstract,
            threshold=ex.threshold,
            guarantee=not why_not,
            no_guarantee=why_not,
            longest_misses=ex.longest_misses,
            assumption_breaks=sum(ex.faults[f.value] for f in ASSUMPTION_BREAKS),
            resynced=d.resynced,
            resyncs=ex.resyncs,
            recovery=RecoveryKind(d.recovery),
            resolves=ex.resolves,
            recovery_jobs=self.plans.jobs + self.strategies.jobs,
            recovery_busy=self.plans.busy or self.strategies.busy,
            decide_us=round(decide_s * 1e6),
            evidence_us=round(evidence_s * 1e6),
            holds=holds,
            visits={str(a): self.buchi_visits[str(a)] for a in ex.spec.buchi},
            faults={f: ex.faults[f.value] for f in Fault},
            info=info,
            input=refused,
            foreign_sources=tuple(strangers),
            timed=timed,
            level=level,
            message=message,
        )

    def _level(
        self, d: Decision, holds: dict[str, bool], refusing: str, strangers: Sequence[str]
    ) -> tuple[Level, str]:
        """The status's level and message: faults, lost, recovered, refused input, strangers."""
        ex = self.executor
        parts = list(d.faults)
        if d.node is None:
            parts.append("lost: no strategy node covers the exact belief")
        elif d.recovery:
            parts.append(f"recovered ({d.recovery})")
        if ex.sighting:
            parts.append("finding the target: the spec is out of reach here")
        if refusing:
            parts.append(refusing)
        if strangers:
            parts.append(f"not following {' '.join(strangers)}")
        warn = d.faults or d.node is None or ex.sighting or refusing or strangers
        level = Level.WARN if warn else Level.OK
        broken = [str(a) for a in ex.spec.safety if not holds[str(a)]]
        if Fault.BELIEF_ESCAPED in d.faults or broken:
            level = Level.ERROR
            parts += [f"G {a} violated" for a in broken]
        return level, ", ".join(p for p in parts if p)

    def _seen_cell(self, d: Decision) -> int | None:
        """The grid cell a decision saw the target in (a belief of one cell in view), if any."""
        if d.exact.bit_count() == 1:
            t = d.exact.bit_length() - 1
            if self.executor.game.vis(d.agent, t):
                return self.cells[t]
        return None

    # -- the way back, in the workers ------------------------------------------------
    def _ask_way_back(self) -> None:
        """Lost (or a search found the target): ask the idle workers for the way back."""
        ex = self.executor
        wanted = ex.wanted
        if wanted is not None:
            if not self.plans.busy:
                self.plans.ask(lambda: ex.prepare(*wanted))
            if not self.strategies.busy:
                self.strategies.ask(lambda: ex.prepare(*wanted, synthesis=True))

    def take_way_back(self) -> None:
        """Before evidence is decided: hand the executor the workers' last answers.

        A job was asked for the state after the move just sent; the next decision is
        where it applies.
        """
        for worker in (self.plans, self.strategies):
            answer = worker.take()
            if answer is not None:
                self.executor.adopt(answer)

    @property
    def holding(self) -> bool:
        """Whether a lockstep waypoint is held for the way-back jobs."""
        return self._held is not None

    def release_held(self, now: float | None = None) -> tuple[int, int] | None:
        """The held waypoint (cell, step) once its jobs answered or its time is up."""
        if self._held is None:
            return None
        cell, step, deadline = self._held
        busy = self.plans.busy or self.strategies.busy
        if busy and (time.monotonic() if now is None else now) < deadline:
            return None
        self._held = None
        return cell, step

    def fault_counts(self) -> dict[str, int]:
        """Faults and refused input counted so far (kind: number, nonzero only)."""
        counts = {f"fault:{k}": n for k, n in self.executor.faults.items() if n}
        _, refused = split_counts(self.input_counts(), INFO)
        counts.update({f"input:{k}": n for k, n in refused.items() if n})
        return counts


def _world_game(world: World, layout: RegionLayout) -> SurveillanceGame:
    """The game a world makes for a strategy: its map's, or the region's of the layout."""
    if layout.outside is None:
        return world.to_game()
    name = region_named(world, set(layout.cells))
    region = world.regions[name]
    margin = margin_of(world.grid, region, set(layout.area))
    return region_games(world, {name: region}, margin)[0].game
