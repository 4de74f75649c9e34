"""One drone of a team running its region's strategy on the real map, ROS-free.

A region's strategy (:mod:`surveillance_synth.model.region`) is a strategy of the
region's game, whose locations name map cells: the agent's are the area's cells, the
target's the region's cells and ``out``. :class:`RegionExecutor` feeds the ordinary
:class:`~surveillance_synth.runtime.execution.Executor` the drone's own evidence in
those terms (a sighting outside the region is "unseen" there: the target is at
``out``), and narrows its exact belief with what the other drones of the team saw
(:meth:`RegionExecutor.share`).

Why sharing is sound: the strategy moves on its own observations only, and its node's
abstract belief over-approximates the exact belief of the region game along the drone's
own evidence (CONTRACT §4). Another drone's evidence of the same step only removes
cells from that exact belief (the target was there, or was not in the cells it saw),
so the narrowed belief stays inside the node's γ, and the guarantee of ``G p_K``,
which holds for the un-narrowed belief, holds for any subset of it.

On time (``clock:=time``) nothing is stamped with a step and a detector is silent when
it sees nothing, so a peer's silence says nothing: only its sightings are evidence
(:class:`PeerSightings`), each narrowing the belief to the target's reach from where it
was seen, in the time between.
"""

from __future__ import annotations

import functools
import logging
from collections import Counter
from collections.abc import Callable, Set
from dataclasses import dataclass
from typing import Any

from surveillance_synth.formats.errors import GameError
from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.misses import misses_of_game
from surveillance_synth.model.region import OUTSIDE
from surveillance_synth.runtime.decision import Decision
from surveillance_synth.runtime.execution import Executor
from surveillance_synth.runtime.status import Fault
from surveillance_synth.solve.strategy import Strategy

log = logging.getLogger(__name__)

#: Steps ahead of the executor's a peer's evidence is kept for.
KEEP = 8
#: Counts of peers' evidence that a healthy team run has too (the rest are input errors).
PEER_INFO = frozenset({"peer_narrowed", "peer_same", "late_peer_evidence"})
#: Most pose and detection parts of peers kept waiting for their step.
MAX_KEPT = 1024


@dataclass(frozen=True)
class RegionLayout:
    """Where a region game's locations are on the map (from the game's names)."""

    area: tuple[int, ...]
    cells: tuple[int, ...]
    outside: int | None

    @classmethod
    def of(cls, game: SurveillanceGame) -> RegionLayout:
        """The layout of a region game: agent names are cells; target names cells and out."""
        agent, target = game.agent_names, game.target_names
        if agent is None or target is None:
            raise GameError("names: a region game names its locations by their map cells")
        if game.target_cells is not None:  # a detector that misses: copy 0 is the map's
            target = target[: len(set(game.target_cells))]
        try:
            area = tuple(int(n) for n in agent)
            outside = target.index(OUTSIDE) if OUTSIDE in target else None
            cells = tuple(int(n) for i, n in enumerate(target) if i != outside)
        except ValueError:
            raise GameError(f"names: a region game's names are cells and {OUTSIDE!r}") from None
        if outside is not None and outside != len(cells):
            raise GameError(f"names: {OUTSIDE!r} must be the region game's last location")
        return cls(area, cells, outside)

    def location(self, cell: int) -> int | None:
        """The target location of a map cell: its region location, else ``out``."""
        index = self.cell_index.get(cell)
        return self.outside if index is None else index

    @functools.cached_property
    def cell_index(self) -> dict[int, int]:
        """The region location of each of the region's cells."""
        return {c: i for i, c in enumerate(self.cells)}


def map_layout(game: SurveillanceGame) -> RegionLayout:
    """Where a strategy's game sits on the map: a region game's cells, or a grid game's.

    A grid game names both sides' locations by their cells (CONTRACT §1); any other game
    raises :class:`GameError`.
    """
    target = game.target_names or ()
    if OUTSIDE in target or game.agent_names != game.target_names:
        return RegionLayout.of(game)
    cells = game.grid_cells()
    return RegionLayout(cells, cells, None)


def location_cells(game: SurveillanceGame, layout: RegionLayout) -> tuple[int | None, ...]:
    """The map cell of every target location of a strategy's game (None: a region's 'out').

    A location's cell is its ``target.cells`` entry's zero-miss location's (CONTRACT §1:
    one location per cell and count of misses; the layout names the zero-miss ones).
    """
    cells = layout.cells
    if game.target_cells is None:
        return tuple(cells) + (None,) * (game.n_target - len(cells))
    first: dict[int, int] = {}
    for t, c in enumerate(game.target_cells):
        first.setdefault(c, t)
    return tuple(cells[z] if (z := first[c]) < len(cells) else None for c in game.target_cells)


def area_moves(game: SurveillanceGame, layout: RegionLayout) -> dict[int, tuple[int, ...]]:
    """A region drone's moves inside its area as map cells (its geofence)."""
    area = layout.area
    return {area[a]: tuple(area[m] for m in ms) for a, ms in enumerate(game.agent_moves)}


def narrow(executor: Executor, layout: RegionLayout, sight: Set[int], seen: int | None) -> str:
    """Narrow ``executor``'s exact belief with another drone's evidence of its last step.

    ``sight``: the map cells the other drone saw; ``seen``: where it saw the target
    (None: nowhere). Returns ``narrowed``, ``same`` or ``contradicting`` (the evidence
    leaves nothing of the belief: not taken in). Sound (module docstring): evidence only
    removes cells.
    """
    if seen is not None:
        where = layout.location(seen)
        # the target at that cell: at any count of this drone's misses
        mask = executor.game.all_targets if where is None else executor.same_cell[where]
    else:
        mask = executor.game.all_targets
        if misses_of_game(executor.game) == 0:  # a detector that may miss: silence is no proof
            for cell in sight:
                index = layout.cell_index.get(cell)
                if index is not None:
                    mask &= ~executor.same_cell[index]
    return narrow_to(executor, mask)


def narrow_to(executor: Executor, mask: int) -> str:
    """Keep of ``executor``'s exact belief the target locations in ``mask``.

    ``narrowed``, ``same``, or ``contradicting`` (nothing would be left: not applied).
    """
    narrowed = executor.exact & mask
    if not narrowed:
        return "contradicting"
    if narrowed == executor.exact:
        return "same"
    executor.exact = narrowed
    if executor.wanted is not None:  # a lost executor's recovery is for the belief it has
        executor.wanted = (executor.wanted[0], narrowed)
    return "narrowed"


class PeerEvidence:
    """The other drones' evidence, paired by step and taken in at the executor's step.

    Each peer's pose (a map cell) and detection (a map cell, or None) of a step are
    paired; a pair of the executor's last step narrows its belief at once, a pair of a
    step to come is kept (at most :data:`KEEP` steps ahead) until the executor decides
    that step (:meth:`decided`), and a pair of a step already passed is late (counted).
    ``sight(cell)`` is the map cells a drone at ``cell`` sees. A new run (the executor's
    step 0, or a peer's) forgets what was kept of the old one.
    """

    def __init__(
        self,
        executor: Executor,
        layout: RegionLayout,
        sight: Callable[[int], Set[int]],
        peers: int,
    ) -> None:
        self.executor = executor
        self.layout = layout
        self.sight = sight
        self.peers = peers
        self.poses: dict[tuple[int, int], int] = {}
        self.seen: dict[tuple[int, int], int | None] = {}
        self.counts: Counter[str] = Counter()

    def pose(self, peer: int, step: int, cell: int) -> None:
        """Peer ``peer`` was at ``cell`` at ``step``."""
        self._take(peer, step, pose=cell)

    def detection(self, peer: int, step: int, cell: int | None) -> None:
        """Peer ``peer`` saw the target at ``cell`` (None: not) at ``step``."""
        self._take(peer, step, seen=cell)

    def reset(self) -> None:
        """Forget every peer's evidence (a new run starts: its steps are new steps)."""
        self.poses.clear()
        self.seen.clear()

    def _take(self, peer: int, step: int, **part: int | None) -> None:
        last = self.executor.last_step
        if len(self.poses) + len(self.seen) >= MAX_KEPT:
            self.counts["dropped_peer_evidence"] += 1
            return
        if not 0 <= peer < self.peers:
            self.counts["unknown_peer"] += 1
            return
        if last is not None and step < last:
            self.counts["late_peer_evidence"] += 1
            return
        if last is not None and step > last + KEEP:
            self.counts["early_peer_evidence"] += 1
            return
        key = (peer, step)
        table: dict[tuple[int, int], Any] = self.poses if "pose" in part else self.seen
        if step == 0:
            # a peer's topic restarts at step 0 (a new run): what it sent before is of the
            # old run, and a message of the old run never comes after this one (reliable,
            # in order on one topic)
            for old in [k for k in table if k[0] == peer and k[1] > 0]:
                del table[old]
        if "pose" in part:
            pose = part["pose"]
            assert pose is not None
            self.poses[key] = pose
        else:
            self.seen[key] = part["seen"]
        if key in self.poses and key in self.seen and step == last:
            self._use(key)

    def _use(self, key: tuple[int, int]) -> None:
        cell, seen = self.poses.pop(key), self.seen.pop(key)
        answer = narrow(self.executor, self.layout, self.sight(cell), seen)
        self.counts[f"peer_{answer}"] += 1
        if answer == "contradicting":
            peer_conflict(self.executor)

    def decided(self, step: int) -> None:
        """The executor decided ``step``: take in that step's pairs, drop older ones.

        Step 0 starts a run: nothing kept before it belongs to this run.
        """
        if step == 0:
            self.reset()
            return
        for key in [k for k in self.poses if k[1] == step and k in self.seen]:
            self._use(key)
        for table in (self.poses, self.seen):
            for key in [k for k in table if k[1] <= step]:
                del table[key]


class PeerSightings:
    """The other drones' sightings on time, each narrowing the belief by the target's reach.

    A peer saw the target at a map cell at instant ``stamp``. The executor's exact belief
    is of an instant in ``[since, at]`` (its last decision's window), so the target was
    then within ``target_steps(seconds)`` of its game moves of that cell, ``seconds``
    the longest time between the two instants (``target_steps``: the time assumption's,
    which must know the target's top speed): moves from the cell for an instant after
    the sighting, moves to it for one before (a game's moves need not be reversible),
    both when the window holds the sighting's instant. The region game's moves cover the
    map's moves, projected ('out' for every cell outside), so that reach holds the
    target, and keeping only it removes no possible location: sound (module docstring).
    Each peer's latest sighting narrows the belief when it comes and again at every
    later decision.
    """

    def __init__(
        self,
        executor: Executor,
        layout: RegionLayout,
        target_steps: Callable[[float], int],
        peers: int,
    ) -> None:
        self.executor = executor
        self.layout = layout
        self.target_steps = target_steps
        self.peers = peers
        #: each peer's latest sighting: (stamp, target location in the region's game)
        self.latest: dict[int, tuple[float, int]] = {}
        self.window: tuple[float, float] | None = None
        self.counts: Counter[str] = Counter()
        #: contradictions found (:func:`peer_conflict`), for the decision that takes them
        self.conflicts = 0
        #: per target location, the locations it can be reached from in one move
        self.pre_mask = [0] * executor.game.n_target
        for t, moves in enumerate(executor.game.target_moves):
            for m in moves:
                self.pre_mask[m] |= 1 << t

    def sighting(self, peer: int, stamp: float, cell: int) -> None:
        """Peer ``peer`` saw the target at map ``cell`` at ``stamp`` (seconds)."""
        where = self.layout.location(cell)
        if not 0 <= peer < self.peers:
            self.counts["unknown_peer"] += 1
            return
        if where is None:  # a whole map's game: a cell it does not have
            self.counts["peer_sighting_off_map"] += 1
            return
        if peer in self.latest and stamp < self.latest[peer][0]:
            self.counts["late_peer_evidence"] += 1
            return
        self.latest[peer] = (stamp, where)
        if self.window is not None:
            self._narrow(peer, stamp, where)

    def decided(self, since: float, at: float) -> None:
        """The executor decided a step whose observation is of an instant in ``[since, at]``."""
        self.window = (since, at)
        for peer, (stamp, where) in list(self.latest.items()):
            self._narrow(peer, stamp, where)

    def _narrow(self, peer: int, stamp: float, where: int) -> None:
        """Narrow by peer ``peer``'s sighting; one that contradicts is dropped for good."""
        assert self.window is not None
        since, at = self.window
        ex, pre = self.executor, self.pre_mask
        forward, backward = stamp < at, stamp > since  # an instant after it, before it
        reach = ex.same_cell[where]  # at any count of this drone's misses
        for _ in range(self.target_steps(max(at - stamp, stamp - since, 0.0))):
            wider = reach | (ex.model.post(reach) if forward else 0)
            for t in bitset.members(reach) if backward else ():
                wider |= pre[t]
            if wider == reach:
                break
            reach = wider
        answer = narrow_to(ex, reach)
        self.counts[f"peer_{answer}"] += 1
        if answer == "contradicting":
            peer_conflict(ex)
            self.conflicts += 1
            del self.latest[peer]  # not to narrow again later, when time has widened it


def peer_conflict(executor: Executor) -> None:
    """A peer's evidence the drone's own rules out: one of them is wrong (``peer_conflict``).

    The drone's own belief is kept (the peer's evidence is not taken in) but it may be
    the wrong one: the executor leaves its node, so no guarantee is claimed until a node
    covers the belief again (its next decision).
    """
    executor.faults[Fault.PEER_CONFLICT.value] += 1
    executor.node = None
    log.warning("faults: peer_conflict (a peer's evidence contradicts the drone's own)")


class RegionExecutor:
    """A region strategy driven by map cells, with the team's evidence shared in."""

    def __init__(self, strategy: Strategy) -> None:
        self.executor = Executor(strategy)
        self.layout = RegionLayout.of(strategy.game)
        self.area_index = {c: i for i, c in enumerate(self.layout.area)}
        self.cell_index = self.layout.cell_index
        self.game = strategy.game
        #: team evidence taken in, late (not of the executor's last step), contradicting
        self.shared: Counter[str] = Counter()

    def observe(self, step: int, drone: int, seen: int | None) -> Decision | None:
        """The drone at map cell ``drone`` saw the target at map cell ``seen`` (or not).

        None when the drone is outside its area (counted, no decision) or for a stale
        step (the executor's count).
        """
        agent = self.area_index.get(drone)
        if agent is None:
            self.shared["outside_area"] += 1
            log.warning("step %d: the drone is at cell %d, outside its area", step, drone)
            return None
        location = self.cell_index.get(seen) if seen is not None else None
        if location is not None and not self.game.vis(agent, location):
            location = None  # a cell of the region it cannot see: not its own evidence
        return self.executor.observe(step, agent, location)

    def share(self, step: int, sight: Set[int], seen: int | None) -> bool:
        """Another drone's evidence of ``step``: the map cells it sees and its sighting.

        Narrows the exact belief when the evidence is of the executor's last step and
        agrees with it; returns whether it was taken in.
        """
        if self.executor.last_step != step:
            self.shared["late"] += 1
            return False
        answer = narrow(self.executor, self.layout, sight, seen)
        if answer != "same":
            self.shared[answer] += 1
        return answer != "contradicting"

    def moves(self) -> dict[int, tuple[int, ...]]:
        """The drone's moves inside its area, as map cells (its geofence)."""
        return area_moves(self.game, self.layout)

    def waypoint(self, decision: Decision) -> int:
        """The map cell of a decision's waypoint."""
        return self.layout.area[decision.waypoint]

    def unseen(self, drone: int) -> int:
        """``|B \\ vis(a)|`` of the exact region belief with the drone at map cell ``drone``."""
        agent = self.area_index[drone]
        return self.executor.model.unknown(agent, self.executor.exact)
