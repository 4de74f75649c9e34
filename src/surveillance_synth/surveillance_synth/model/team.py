"""A team of drones against one target: the centralized team game (a plain game).

Section II-A's game has one agent; a team of ``k`` drones is still one agent whose
location is the drones' joint location ``(c_1, ..., c_k)``: it moves by every drone
moving at once (each by its own speed and may_stay), it sees what any drone sees
(``visible`` is the union), and two drones may share a cell only when the team allows
collisions. The result is an ordinary ``surveillance-game/1`` game, so the whole
one-agent method (belief sets of Section II-B, abstraction, refinement) and every tool
that reads a game (``solve``, ``verify``, ``kstar``, any outside checker) applies to it
unchanged. Only the joint locations reachable from the team's start are listed; an agent
location is named by its drones' cells joined with ``+`` (``"12+30"``).

Agent labels: a world's agent label ``L`` becomes ``L`` (some drone is in ``L``) and
``<drone>_L`` (that drone is in ``L``), so ``GF goal`` asks that some drone visits a goal
cell infinitely often and ``GF d2_goal`` that drone ``d2`` does. The joint game grows as
the product of the drones' cells: this is the reference for small maps; large maps are
split into regions (:mod:`surveillance_synth.model.region`).
"""

from __future__ import annotations

import functools
import itertools
import operator
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

from surveillance_synth.formats.errors import GameError
from surveillance_synth.formats.files.limits import check_locations
from surveillance_synth.model.game import SurveillanceGame, check_label_names
from surveillance_synth.model.gridworld import GridWorld

#: A run's limits, checked as the product grows: called with the joint locations so far.
Check = Callable[[int], None]
#: Joint moves looked at between two calls of a :data:`Check`.
CHECK_EVERY = 16384


@dataclass(frozen=True)
class Drone:
    """One member of a team: its name, start cell, speed (cells a step) and may_stay.

    ``region`` names the region the drone watches in a decomposed team (or None).
    """

    name: str
    start: int
    speed: int = 1
    may_stay: bool = False
    region: str | None = None


@dataclass(frozen=True)
class Team:
    """The drones of a team world and whether two of them may share a cell."""

    drones: tuple[Drone, ...]
    collisions: bool = False

    def names(self) -> list[str]:
        """The drones' names, in order."""
        return [d.name for d in self.drones]


def drone_moves(grid: GridWorld, drone: Drone) -> dict[int, tuple[int, ...]]:
    """Per free cell, the cells ``drone`` may move to in one step (its cell if none)."""
    return {
        cell: tuple(grid.reachable(cell, drone.speed, drone.may_stay)) or (cell,)
        for cell in grid.free
    }


def _joint_successors(
    joint: tuple[int, ...], moves: Sequence[dict[int, tuple[int, ...]]], collisions: bool
) -> list[tuple[int, ...]]:
    """The joint moves from ``joint``: every drone moves; shared cells only if allowed."""
    out = [
        nxt
        for nxt in itertools.product(*(m[c] for m, c in zip(moves, joint, strict=True)))
        if collisions or len(set(nxt)) == len(nxt)
    ]
    return out or [joint]


def joint_locations(
    grid: GridWorld, team: Team, check: Check | None = None
) -> list[tuple[int, ...]]:
    """The team's joint locations reachable from its start, in increasing order.

    ``check(found)`` is called every :data:`CHECK_EVERY` joint moves looked at (a
    run's time and memory limits, :class:`~surveillance_synth.refinement.budget.Budget`)
    and stops the product by raising.
    """
    moves = [drone_moves(grid, d) for d in team.drones]
    start = tuple(d.start for d in team.drones)
    check_locations(
        _reach_bound(grid, team), f"team of {len(team.drones)} drones on {grid.name}", GameError
    )
    seen = {start}
    queue = deque([start])
    work = 0  # joint moves looked at since the last check
    while queue:
        joint = queue.popleft()
        successors = _joint_successors(joint, moves, team.collisions)
        work += len(successors)
        if check is not None and work >= CHECK_EVERY:
            check(len(seen))
            work = 0
        for nxt in successors:
            if nxt not in seen:
                seen.add(nxt)
                queue.append(nxt)
    return sorted(seen)


def _reach_bound(grid: GridWorld, team: Team) -> int:
    """An upper bound on the joint locations: the product of each drone's reachable cells."""
    bound = 1
    for drone in team.drones:
        bound *= len(grid.reachable(drone.start, len(grid.free), True))
    return bound


def team_game(grid: GridWorld, team: Team, check: Check | None = None) -> SurveillanceGame:
    """The centralized team game of ``team`` on ``grid`` (module docstring), a plain game.

    ``check`` bounds the work as in :func:`joint_locations` (its joint locations, then
    their moves and sight).
    """
    if not team.drones:
        raise GameError("team: expected at least one drone")
    starts = [d.start for d in team.drones]
    if not team.collisions and len(set(starts)) < len(starts):
        raise GameError("team: two drones start on one cell and collisions are refused")
    names = team.names()
    if len(set(names)) < len(names):
        raise GameError("team: two drones share a name")
    single = grid.to_game()
    cell_index = {c: i for i, c in enumerate(grid.free)}
    joints = joint_locations(grid, team, check)
    index = {j: i for i, j in enumerate(joints)}
    moves = [drone_moves(grid, d) for d in team.drones]
    agent_moves = tuple(
        tuple(sorted(index[n] for n in _joint_successors(j, moves, team.collisions)))
        for j in _checked(joints, check)
    )
    visible = tuple(
        functools.reduce(operator.or_, (single.visible[cell_index[c]] for c in joint))
        for joint in joints
    )
    labels: dict[str, frozenset[int]] = {}
    for label, cells in grid.agent_labels.items():
        labels[label] = frozenset(i for i, j in enumerate(joints) if any(c in cells for c in j))
        for k, name in enumerate(names):
            own = f"{name}_{label}"
            if own in grid.agent_labels or own in labels:
                raise GameError(
                    f"team: label {own!r} would name two sets (a map label, or another "
                    f"drone's label): rename drone {name!r} or a label"
                )
            labels[own] = frozenset(i for i, j in enumerate(joints) if j[k] in cells)
    game = SurveillanceGame(
        name=grid.name,
        agent_initial=index[tuple(starts)],
        target_initial=single.target_initial,
        agent_moves=agent_moves,
        target_moves=single.target_moves,
        visible=visible,
        agent_labels=labels,
        target_labels=single.target_labels,
        agent_names=tuple("+".join(str(c) for c in j) for j in joints),
        target_names=single.target_names,
        target_cells=single.target_cells,
    )
    check_label_names(game)
    return game


def _checked(joints: list[tuple[int, ...]], check: Check | None) -> Iterator[tuple[int, ...]]:
    """``joints`` in order, ``check`` called every 64 of them (each many joint moves)."""
    for n, joint in enumerate(joints):
        if check is not None and n % 64 == 63:
            check(len(joints))
        yield joint


def joint_cells(game: SurveillanceGame) -> list[tuple[int, ...]]:
    """Every agent location of a team game as its drones' cells (from its names)."""
    if game.agent_names is None:
        raise GameError("names: a team game names each agent location by its drones' cells")
    try:
        return [tuple(int(c) for c in n.split("+")) for n in game.agent_names]
    except ValueError:
        raise GameError("names: a team game's agent location is cells joined with '+'") from None


__all__ = ["Drone", "Team", "joint_cells", "joint_locations", "team_game"]
