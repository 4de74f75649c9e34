"""Regions of a map and each region's own game (the distributed decomposition).

Bharadwaj, Dimitrova and Topcu, "Distributed synthesis of surveillance strategies for
mobile sensors" (2019), split a team's game into regions with local specifications whose
conjunction implies the global one. Here a region ``R`` (a set of free cells) gets a
plain ``surveillance-game/1`` game of Section II-A:

- the drone moves inside its *area*: ``R`` and the cells within ``margin`` steps of it;
- the target locations are ``R``'s cells and one more, ``out``, standing for every cell
  outside ``R``. A region cell moves to the region cells the target reaches in one step
  over the *whole* map (a path may leave ``R`` and come back) and to ``out`` when it can
  reach any cell outside; ``out`` moves to itself and to every region cell the target can
  enter from outside in one step: the target may enter from any boundary cell at any time;
- the drone sees a region cell as it does on the map and never sees ``out``;
- agent labels are restricted to the area; a target label holds at ``out`` when it names
  any cell outside ``R`` (so an assumption ``GF label`` is never excused by ``out``).

Every real play of the map projects to a play of the region game (a target outside ``R``
is at ``out``; a sighting outside ``R`` is "unseen" there), so a strategy winning the
region game wins on the map for the region's specification. ``p_K`` in the region game
counts ``out`` as one unseen cell. The composition of the regions' ``G p_K_r`` is
:func:`team_bound` (docs/teams-and-regions.md, "Regions"). Proposing regions is a graph
partition of the free cells with short boundaries: METIS (``pymetis``), with connected
parts.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Iterable, Mapping, Set
from dataclasses import dataclass

import numpy as np

from surveillance_synth.formats.errors import GameError, InputError
from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame, check_label_names
from surveillance_synth.model.gridworld import GridWorld
from surveillance_synth.model.misses import with_misses
from surveillance_synth.model.team import Drone

log = logging.getLogger(__name__)

#: Area cells whose rows of sight are unpacked at once (at most this many x the map's
#: free cells bytes).
VISIBLE_BLOCK = 1024

#: The name of the target location standing for every cell outside the region.
OUTSIDE = "out"


@dataclass(frozen=True)
class RegionGame:
    """A region's game and how its locations sit on the map.

    ``area[a]`` is the map cell of agent location ``a``; ``cells[t]`` the map cell of
    target location ``t`` for the region's cells, and ``outside`` the location ``out``
    (None when the region is the whole map). A world whose detector misses
    (:mod:`.misses`) has ``m + 1`` copies of these: ``cells`` and ``outside`` are copy 0's,
    location ``j * n + i`` is location ``i`` after ``j`` misses (``n`` locations a copy).
    """

    name: str
    game: SurveillanceGame
    area: tuple[int, ...]
    cells: tuple[int, ...]
    outside: int | None


def steps_from(
    grid: GridWorld,
    sources: Iterable[int],
    within: Set[int] | None = None,
    limit: int | None = None,
) -> dict[int, int]:
    """Fewest 4-connected steps from ``sources`` to each free cell reached (breadth-first).

    Only through cells of ``within`` (when given), and at most ``limit`` steps.
    """
    dist = dict.fromkeys(sources, 0)
    queue = deque(dist)
    while queue:
        v = queue.popleft()
        if dist[v] == limit:
            continue
        for w in grid.neighbours(v):
            if w not in dist and (within is None or w in within):
                dist[w] = dist[v] + 1
                queue.append(w)
    return dist


def area_of(grid: GridWorld, region: Set[int], margin: int) -> list[int]:
    """The region's cells and the free cells within ``margin`` steps of it, in order."""
    return sorted(steps_from(grid, region, limit=margin))


def margin_of(grid: GridWorld, region: Set[int], area: Set[int]) -> int:
    """The margin of an area: the most steps any of its cells lies from the region."""
    dist = steps_from(grid, region, within=area)
    if not set(area) <= set(dist):
        raise GameError("region: an area cell is not reached from its region through the area")
    return max((dist[c] for c in area), default=0)


def central_cell(grid: GridWorld, region: Set[int]) -> int:
    """The region's cell with the least eccentricity inside it (the smallest such cell).

    Breadth-first searches from a few cells only: each bounds every cell's eccentricity
    (``max(e - d, d) <= ecc <= e + d`` for a cell ``d`` steps from one of eccentricity
    ``e``), and the next search starts at the cell whose lower bound is least, until
    no cell's lower bound can beat the best found. A region not connected inside
    itself gives every cell the same (its smallest cell).
    """
    cells = sorted(region)
    dist = steps_from(grid, cells[:1], within=region)
    if len(dist) != len(cells):
        return cells[0]
    lower = dict.fromkeys(cells, 0)
    best: tuple[int, int] | None = None
    v = cells[0]
    while True:
        e = max(dist.values())
        if best is None or (e, v) < best:
            best = (e, v)
        for w, d in dist.items():
            lower[w] = max(lower[w], e - d, d)
        lower[v] = len(grid.free) + 1  # done: never searched from again
        left = min((lower[c], c) for c in cells)
        if left >= best:
            return best[1]
        v = left[1]
        dist = steps_from(grid, [v], within=region)


def region_game(  # noqa: PLR0917 (the region, its drone and the map's sight)
    grid: GridWorld,
    name: str,
    region: Set[int],
    drone: Drone,
    margin: int = 0,
    sight: tuple[int, ...] | None = None,
) -> RegionGame:
    """The game of one region and its drone (module docstring).

    ``sight``: the map's :meth:`~.gridworld.GridWorld.visibility`, when the caller has it
    (one computation for all its regions).
    """
    free = set(grid.free)
    if not region or not set(region) <= free:
        raise GameError(f"region {name}: expected a non-empty set of free cells")
    area = area_of(grid, region, margin)
    if drone.start not in area:
        raise GameError(
            f"region {name}: drone {drone.name} starts at cell {drone.start}, outside the "
            f"region's area (its cells and {margin} cells beyond)"
        )
    cells = sorted(region)
    index = {c: i for i, c in enumerate(cells)}
    outside = len(cells) if free - set(region) else None
    target_moves = _target_moves(grid, index, outside)
    blocked = free - set(area)
    area_index = {c: i for i, c in enumerate(area)}
    agent_moves = tuple(
        tuple(area_index[c] for c in grid.reachable(a, drone.speed, drone.may_stay, blocked))
        or (area_index[a],)
        for a in area
    )
    visible = _visible(grid, area, index, sight)
    target_labels = {}
    for label, where in grid.target_labels.items():
        bits = bitset.from_iter(index[c] for c in where if c in index)
        if outside is not None and any(c not in index for c in where):
            bits |= 1 << outside
        target_labels[label] = bits
    t0 = grid.target_start
    if t0 not in index and outside is None:
        raise GameError(f"region {name}: the target starts outside the map's free cells")
    game = SurveillanceGame(
        name=f"{grid.name}-region-{name}",
        agent_initial=area_index[drone.start],
        target_initial=index[t0] if t0 in index else len(cells),
        agent_moves=agent_moves,
        target_moves=target_moves,
        visible=visible,
        agent_labels={
            k: frozenset(area_index[c] for c in v if c in area_index)
            for k, v in grid.agent_labels.items()
        },
        target_labels=target_labels,
        agent_names=tuple(str(c) for c in area),
        target_names=tuple(str(c) for c in cells) + ((OUTSIDE,) if outside is not None else ()),
    )
    check_label_names(game)
    # a detector that misses: each location (``out`` too) once per count of misses;
    # ``out`` stands for no map cell: its ``target.cells`` is the map's cell count
    if grid.sensor_misses:
        stands = [*cells, *([grid.rows * grid.cols] if outside is not None else [])]
        game = with_misses(game, grid.sensor_misses, stands)
    return RegionGame(name, game, tuple(area), tuple(cells), outside)


def _target_moves(
    grid: GridWorld, index: Mapping[int, int], outside: int | None
) -> tuple[tuple[int, ...], ...]:
    """Per region location (and ``out`` last, when there is one), where the target may move.

    A region cell's moves are its moves into the region, with ``out`` when one leaves
    it; ``out``'s are the region cells a cell outside reaches, and ``out`` itself.
    """
    target_moves: list[tuple[int, ...]] = []
    entries: set[int] = set()
    for cell in grid.free:
        reach = [
            c
            for c in grid.reachable(cell, grid.target_speed, grid.target_may_stay)
            if c not in grid.target_forbidden
        ] or [cell]
        inside = sorted(index[c] for c in reach if c in index)
        if cell not in index:
            entries.update(inside)
        elif outside is not None and any(c not in index for c in reach):
            target_moves.append((*inside, outside))
        else:
            target_moves.append(tuple(inside))
    if outside is not None:
        target_moves.append((*sorted(entries), outside))
    return tuple(target_moves)


def _visible(
    grid: GridWorld, area: list[int], index: Mapping[int, int], sight: tuple[int, ...] | None
) -> tuple[int, ...]:
    """Per area cell, the region's cells it sees, as bitsets over region locations.

    ``sight``: :meth:`~.gridworld.GridWorld.visibility` (computed here when None). The
    bits of each area cell's row are picked in the region's order, a block of rows at
    a time (NumPy's bit unpacking, not a loop over bits).
    """
    sight = grid.visibility() if sight is None else sight
    free = grid.free
    row = {c: i for i, c in enumerate(free)}
    columns = np.array([row[c] for c in sorted(index, key=index.__getitem__)], dtype=np.int64)
    nbytes = (len(free) + 7) // 8
    out: list[int] = []
    for start in range(0, len(area), VISIBLE_BLOCK):
        block = area[start : start + VISIBLE_BLOCK]
        data = b"".join(sight[row[a]].to_bytes(nbytes, "little") for a in block)
        rows = np.frombuffer(data, dtype=np.uint8).reshape(len(block), nbytes)
        bits = np.unpackbits(rows, axis=1, bitorder="little")[:, columns]
        packed = np.packbits(bits, axis=1, bitorder="little")
        out += [int.from_bytes(r.tobytes(), "little") for r in packed]
    return tuple(out)


def team_bound(bounds: Mapping[str, int]) -> int:
    """The team's bound on its uncertainty when each region ``r`` meets ``G p_K_r``.

    ``sum(K_r) - (R - 1)`` for ``R`` regions: the target is in exactly one region, and
    every other region's belief holds ``out``, which its ``p_K`` counts (the proof:
    docs/teams-and-regions.md, "What composes, and why").
    """
    if not bounds:
        raise InputError("regions: no region to compose")
    return sum(bounds.values()) - (len(bounds) - 1)


def propose_regions(grid: GridWorld, count: int, seed: int = 0) -> dict[str, frozenset[int]]:
    """``count`` connected regions of the free cells with short boundaries (METIS).

    A minimum edge-cut partition of the free cells' 4-neighbour graph into parts of
    about equal size (``pymetis``, k-way with contiguous parts, the given seed). A map whose free
    cells are not connected is split per connected piece as well, so a region is always
    connected and there may be more regions than asked. Named ``a``, ``b``, ... in the
    order of their smallest cell.
    """
    from surveillance_synth.model.cuts import Geometry, metis_parts  # noqa: PLC0415

    free = grid.free
    if not 0 <= seed < 2**31:
        raise InputError(f"--seed: expected an integer in [0, 2^31), got {seed}")
    if not 1 <= count <= min(len(free), len(LETTERS)):
        raise InputError(
            f"--count: expected 1 to {min(len(free), len(LETTERS))} regions, got {count}"
        )
    regions = metis_parts(Geometry(grid), range(len(free)), count, seed)
    if len(regions) > len(LETTERS):
        raise InputError(f"regions: {len(regions)} connected regions, at most {len(LETTERS)}")
    regions.sort(key=min)
    if len(regions) < count:
        raise InputError(
            f"--count: METIS made {len(regions)} connected regions of the {count} asked "
            f"({len(free)} free cells); ask for fewer"
        )
    if len(regions) > count:
        log.info("%d regions asked, %d connected regions made", count, len(regions))
    return {LETTERS[i]: frozenset(free[v] for v in r) for i, r in enumerate(regions)}


#: Region names a world file can hold (one character a region).
LETTERS = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789"
