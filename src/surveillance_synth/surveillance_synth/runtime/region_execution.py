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
"""

from __future__ import annotations

import functools
import logging
from collections import Counter
from collections.abc import Set
from dataclasses import dataclass

from surveillance_synth.formats.errors import GameError
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.region import OUTSIDE
from surveillance_synth.runtime.execution import Decision, Executor
from surveillance_synth.solve.strategy import Strategy

log = logging.getLogger(__name__)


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
        ex = self.executor
        if ex.last_step != step:
            self.shared["late"] += 1
            return False
        if seen is not None:
            where = self.layout.location(seen)
            assert where is not None  # a cell outside the region is at out
            mask = 1 << where
        else:
            mask = self.game.all_targets
            for cell in sight:
                index = self.cell_index.get(cell)
                if index is not None:
                    mask &= ~(1 << index)
        narrowed = ex.exact & mask
        if not narrowed:
            self.shared["contradicting"] += 1
            return False
        if narrowed != ex.exact:
            self.shared["narrowed"] += 1
        ex.exact = narrowed
        return True

    def moves(self) -> dict[int, tuple[int, ...]]:
        """The drone's moves inside its area, as map cells (its geofence)."""
        area = self.layout.area
        return {area[a]: tuple(area[m] for m in ms) for a, ms in enumerate(self.game.agent_moves)}

    def waypoint(self, decision: Decision) -> int:
        """The map cell of a decision's waypoint."""
        return self.layout.area[decision.waypoint]

    def unseen(self, drone: int) -> int:
        """``|B \\ vis(a)|`` of the exact region belief with the drone at map cell ``drone``."""
        agent = self.area_index[drone]
        return self.executor.model.unknown(agent, self.executor.exact)
