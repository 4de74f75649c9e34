"""A team's simulated game: several drones and one concrete target on the whole map.

ROS-free, the team's counterpart of :class:`~surveillance_sim.simulator.simulated_game.Simulation`,
stepped by the same protocol (:class:`~surveillance_sim.simulator.lockstep.Stepper`) with
one waypoint a drone. At step ``k >= 1`` the target moves over the whole map, each
drone senses it by its own line of sight from where it is, then each drone's waypoint
is applied when it is one of that drone's moves (a drone without a legal waypoint stays,
counted). A drone moves by its own table: its moves on the whole map, or, for a drone
that watches a region, its moves inside its area (a geofence, as its region's game has
them). Policies: :class:`TeamTarget`'s. Locations are the map game's.
"""

from __future__ import annotations

import functools
import math
import operator
import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from surveillance_sim.simulator.detector import MissingDetector, MissModel, sighted
from surveillance_sim.simulator.lockstep import Outcome, Stepper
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


class TeamTarget:
    """The target's policy against a team: ``random``, or ``evasive`` from every drone.

    Evasive: out of every drone's sight first (in a game with misses, by a miss only
    when every move without one is seen), then as far (between cell centres) from the
    nearest drone as it can get; ties at random. ``coords``: each agent location's
    ``(row, col)``; ``target_coords``: each target location's (None: ``coords``).
    Seeded; also the continuous team run's policy.
    """

    def __init__(
        self,
        game: SurveillanceGame,
        policy: str,
        seed: int,
        coords: Sequence[tuple[int, int]],
        target_coords: Sequence[tuple[int, int]] | None = None,
    ) -> None:
        if policy not in TEAM_POLICIES:
            known = ", ".join(TEAM_POLICIES)
            raise InputError(f"policy: expected one of {known} for a team, got {policy!r}")
        self.game, self.policy, self.seed, self.coords = game, policy, seed, coords
        self.target_coords = coords if target_coords is None else target_coords
        self.reset()

    def reset(self) -> None:
        """Restart the random stream."""
        self.rng = random.Random(self.seed)

    def choose(self, target: int, drones: Sequence[int]) -> int:
        """The target's next location from ``target`` with the drones at ``drones``."""
        moves = self.game.target_moves[target]
        if self.policy == "random":
            return self.rng.choice(moves)
        visible = self.game.visible
        sight = functools.reduce(operator.or_, (visible[d] for d in drones), 0)
        coords, game = self.coords, self.game

        def key(t: int) -> tuple[bool, bool, float]:
            r, c = self.target_coords[t]
            near = min(math.hypot(r - coords[d][0], c - coords[d][1]) for d in drones)
            return (bool(sight >> t & 1), game.misses_of(t) > 0, -near)

        best = min(key(t) for t in moves)
        return self.rng.choice([t for t in moves if key(t) == best])

    def agent_moved(self, drone: int, location: int) -> None:
        """The policy looks at the drones when it chooses: nothing to keep."""


@dataclass
class TeamSimulation:
    """A run of the team's game with a seeded target policy (module docstring)."""

    game: SurveillanceGame
    starts: tuple[int, ...]
    moves: tuple[tuple[tuple[int, ...], ...], ...]
    policy: str = "random"
    seed: int = 0
    coords: Sequence[tuple[int, int]] = ()
    target_coords: Sequence[tuple[int, int]] | None = None
    #: each drone's detector (empty: they report every target in ``visible``)
    detectors: Sequence[MissingDetector] = ()
    step: int = 0
    drones: list[int] = field(init=False)
    target: int = field(init=False)
    illegal: list[int] = field(init=False)

    def __post_init__(self) -> None:
        self.target_policy = TeamTarget(
            self.game, self.policy, self.seed, self.coords, self.target_coords
        )
        self.sighted = sighted(self.game.target_cells, self.game.n_target)
        if len(self.moves) != len(self.starts):
            raise InputError("team: one move table a drone expected")
        self.illegal = [0] * len(self.starts)
        self.reset()

    def reset(self) -> TeamRecord:
        """Back to the initial state; step 0 (the target is known there)."""
        self.target_policy.reset()
        for d in self.detectors:
            d.reset()
            d.start(self.game.cell_of(self.game.target_initial))
        self.step = 0
        self.drones = list(self.starts)
        self.target = self.game.target_initial
        return TeamRecord(0, tuple(self.drones), self.target, self._sense())

    def _sense(self) -> tuple[int | None, ...]:
        t, game = self.target, self.game
        seen = [game.vis(d, t) for d in self.drones]
        if self.step > 0:  # step 0: the target is known; frames from step 1
            cell, first = game.cell_of(t), self.sighted[t]
            for i, det in enumerate(self.detectors):
                d = self.drones[i]
                seen[i] = det.frame(self.step, cell, game.vis(d, first), seen[i])
        return tuple(t if s else None for s in seen)

    def advance(self) -> TeamRecord:
        """Step ``k+1``: the target moves; every drone senses from where it is."""
        self.step += 1
        self.target = self.target_policy.choose(self.target, self.drones)
        return TeamRecord(self.step, tuple(self.drones), self.target, self._sense())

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
    *,
    game: SurveillanceGame | None = None,
    misses: MissModel | None = None,
) -> TeamSimulation:
    """The team's simulation on ``grid``: drones at the cells ``starts``, each by its moves.

    Each drone's table of cells: :func:`~surveillance_synth.model.team.drone_moves` on
    the whole map, or a region drone's moves inside its area (a geofence). ``game``:
    the whole map's game (default ``grid.to_game()``; its agent locations must be the
    grid's free cells; its target's may have misses); ``misses``: each drone's
    detector's (None: no detectors).
    """
    free = grid.free
    index = {c: i for i, c in enumerate(free)}
    tables = tuple(
        tuple(tuple(index[c] for c in table.get(cell, (cell,))) for cell in free) for table in moves
    )
    whole = grid.to_game() if game is None else game
    detectors = (
        ()
        if misses is None
        else tuple(MissingDetector(misses, f"{seed}-{i}") for i in range(len(starts)))
    )
    return TeamSimulation(
        whole,
        tuple(index[c] for c in starts),
        tables,
        policy,
        seed,
        [divmod(c, grid.cols) for c in free],
        [divmod(c, grid.cols) for c in whole.target_grid_cells()],
        detectors,
    )


class TeamWaypoints:
    """The lockstep protocol for a team: one waypoint a drone, gathered into the team's.

    Step ``k`` ends when every drone's waypoint stamped ``k`` is in, or at the timeout
    (:meth:`timeout`: the drones without one stay, counted as missed for them). A
    drone's waypoint that is not one of its moves is refused for that drone alone
    (counted; it stays). A drone's second waypoint for a step is a repeat, ignored and
    counted. Step 0 is acknowledged when every drone has answered it. Everything else is
    the one-drone protocol's (:class:`~surveillance_sim.simulator.lockstep.Stepper`:
    stale steps, step 0 held until the watchers are there, ``max_steps``).
    """

    def __init__(self, stepper: Stepper[Joint, TeamRecord], sim: TeamSimulation) -> None:
        self.stepper = stepper
        self.sim = sim
        self.size = len(sim.starts)
        self.pending: dict[int, int | None] = {}
        self.at = stepper.step
        self.illegal = [0] * self.size
        self.missed = [0] * self.size
        self.repeated = [0] * self.size
        self.foreign = [0] * self.size

    def stranger(self, drone: int, name: str) -> Outcome:
        """A waypoint for drone ``drone`` (named ``name``) while a stranger publishes there.

        It is refused and counted (``foreign_waypoints:<name>``).
        """
        self.foreign[drone] += 1
        return Outcome(warning=f"{name}: waypoint from a stranger refused", report=True)

    def faults(self, names: Sequence[str]) -> dict[str, int]:
        """The waypoints refused or missed, by kind and drone (``names``), as in the status."""
        counters = self.stepper.counters
        out = {"stale_waypoints": counters["stale"], "malformed_waypoints": counters["malformed"]}
        for i, name in enumerate(names):
            out[f"illegal_waypoints:{name}"] = self.illegal[i]
            out[f"missed_waypoints:{name}"] = self.missed[i]
            out[f"repeated_waypoints:{name}"] = self.repeated[i]
            out[f"foreign_waypoints:{name}"] = self.foreign[i]
        return out

    def _current(self) -> None:
        """Forget waypoints of a step that is over."""
        if self.at != self.stepper.step:
            self.pending, self.at = {}, self.stepper.step

    def offer(self, drone: int, step: int, location: int | None) -> Outcome:
        """Drone ``drone``'s waypoint stamped ``step`` to ``location`` (None: not free)."""
        st = self.stepper
        self._current()
        if step != st.step or st.done or (step == 0 and st.acknowledged):
            return st.waypoint_for(step, None)  # stale: the protocol counts and says it
        if drone in self.pending:
            self.repeated[drone] += 1
            return Outcome()
        warning = ""
        if step > 0 and (location is None or not self.sim.legal(drone, location)):
            self.illegal[drone] += 1
            why = "an obstacle" if location is None else "not a legal move"
            warning = f"step {step}: drone {drone}'s waypoint refused ({why}); it stays"
            location = None
        self.pending[drone] = location
        out = self._send() if len(self.pending) == self.size else Outcome()
        if warning:
            out.warning, out.report = warning, True
        return out

    def _send(self) -> Outcome:
        """Every drone's waypoint is in: the team's waypoint for the step."""
        st = self.stepper
        if st.step == 0:
            joint: Joint = tuple(self.sim.drones)  # the acknowledgement; nobody moves
        else:
            joint = tuple(self.pending.get(i) for i in range(self.size))
        out = st.waypoint_for(st.step, joint)
        self.pending, self.at = {}, st.step  # step 0 not yet acknowledged: answer again
        return out

    def timeout(self) -> Outcome:
        """No full set of waypoints in time: the drones without one stay."""
        st = self.stepper
        self._current()
        if st.step == 0 or st.done or not self.pending:
            if st.step > 0 and not st.done:
                self.missed = [m + 1 for m in self.missed]
            self.pending = {}
            return st.tick()
        missing = [i for i in range(self.size) if i not in self.pending]
        for i in missing:
            self.missed[i] += 1
            self.pending[i] = None
        step = st.step
        out = self._send()
        out.warning = f"no waypoint from drones {missing} for step {step}: they stay"
        return out
