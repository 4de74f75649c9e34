"""A team's simulated game: several drones and one concrete target on the whole map.

ROS-free, the team's counterpart of :class:`~surveillance_sim.simulator.simulated_game.Simulation`,
stepped by the same protocol (:class:`~surveillance_sim.simulator.lockstep.Stepper`) with
one waypoint a drone. At step ``k >= 1`` the target moves over the whole map, each
drone senses it by its own line of sight from where it is, then each drone's waypoint
is applied when it is one of that drone's moves (a drone without a legal waypoint stays,
counted). A drone moves by its own table: its moves on the whole map, or, for a drone
that watches a region, its moves inside its area (a geofence, as its region's game has
them). Policies: ``random`` (uniform), ``evasive`` (out of every drone's sight first,
then as far from the nearest drone as it can get). Locations are the map game's.
"""

from __future__ import annotations

import functools
import math
import operator
import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from surveillance_synth.formats.errors import InputError
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.gridworld import GridWorld

TEAM_POLICIES = ("random", "evasive")

#: A team's waypoint: one location (or None: stay) a drone.
Joint = tuple[int | None, ...]


@dataclass(frozen=True)
class TeamRecord:
    """One step: where each drone sensed from, the target, and what each drone saw."""

    step: int
    drones: tuple[int, ...]
    target: int
    seen: tuple[int | None, ...]

    @property
    def team_seen(self) -> int | None:
        """The target's location when some drone sees it."""
        return next((s for s in self.seen if s is not None), None)


@dataclass
class TeamSimulation:
    """A run of the team's game with a seeded target policy (module docstring)."""

    game: SurveillanceGame
    starts: tuple[int, ...]
    moves: tuple[tuple[tuple[int, ...], ...], ...]
    policy: str = "random"
    seed: int = 0
    coords: Sequence[tuple[int, int]] = ()
    step: int = 0
    drones: list[int] = field(init=False)
    target: int = field(init=False)
    illegal: list[int] = field(init=False)

    def __post_init__(self) -> None:
        if self.policy not in TEAM_POLICIES:
            known = ", ".join(TEAM_POLICIES)
            raise InputError(f"policy: expected one of {known} for a team, got {self.policy!r}")
        if len(self.moves) != len(self.starts):
            raise InputError("team: one move table a drone expected")
        self.illegal = [0] * len(self.starts)
        self.reset()

    def reset(self) -> TeamRecord:
        """Back to the initial state; step 0 (the target is known there)."""
        self.rng = random.Random(self.seed)
        self.step = 0
        self.drones = list(self.starts)
        self.target = self.game.target_initial
        return TeamRecord(0, tuple(self.drones), self.target, self._sense())

    def _sense(self) -> tuple[int | None, ...]:
        t = self.target
        return tuple(t if self.game.vis(d, t) else None for d in self.drones)

    def advance(self) -> TeamRecord:
        """Step ``k+1``: the target moves; every drone senses from where it is."""
        self.step += 1
        self.target = self._target_move()
        return TeamRecord(self.step, tuple(self.drones), self.target, self._sense())

    def _target_move(self) -> int:
        moves = self.game.target_moves[self.target]
        if self.policy == "random":
            return self.rng.choice(moves)
        sight = functools.reduce(operator.or_, (self.game.visible[d] for d in self.drones), 0)
        coords = self.coords

        def key(t: int) -> tuple[bool, float]:
            r, c = coords[t]
            near = min(math.hypot(r - coords[d][0], c - coords[d][1]) for d in self.drones)
            return (bool(sight >> t & 1), -near)

        best = min(key(t) for t in moves)
        return self.rng.choice([t for t in moves if key(t) == best])

    def legal(self, drone: int, waypoint: int) -> bool:
        """Whether drone ``drone`` may move to ``waypoint`` now."""
        return waypoint in self.moves[drone][self.drones[drone]]

    def is_legal(self, waypoint: Joint) -> bool:
        """Whether every drone's waypoint (None: it stays) is one of its moves."""
        return len(waypoint) == len(self.drones) and all(
            w is None or self.legal(i, w) for i, w in enumerate(waypoint)
        )

    def apply(self, waypoint: Joint | None) -> bool:
        """Move each drone to its waypoint if legal (else it stays); True if all moved."""
        joint = waypoint or (None,) * len(self.drones)
        moved = True
        for i, w in enumerate(joint):
            if w is not None and self.legal(i, w):
                self.drones[i] = w
            else:
                moved = False
                if w is not None:
                    self.illegal[i] += 1
        return moved


def team_simulation(
    grid: GridWorld,
    starts: Sequence[int],
    moves: Sequence[Mapping[int, Sequence[int]]],
    policy: str = "random",
    seed: int = 0,
) -> TeamSimulation:
    """The team's simulation on ``grid``: drones at the cells ``starts``, each by its moves.

    Each drone's table of cells: :func:`~surveillance_synth.model.team.drone_moves` on
    the whole map, or a region drone's moves inside its area (a geofence).
    """
    free = grid.free
    index = {c: i for i, c in enumerate(free)}
    tables = tuple(
        tuple(tuple(index[c] for c in table.get(cell, (cell,))) for cell in free) for table in moves
    )
    return TeamSimulation(
        grid.to_game(),
        tuple(index[c] for c in starts),
        tables,
        policy,
        seed,
        [divmod(c, grid.cols) for c in free],
    )
