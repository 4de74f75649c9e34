"""Candidate cuts of a map into regions, and a cheap score to order them.

A *cut* is a partition of the free cells into connected regions
(:mod:`surveillance_synth.model.region`); each region's drone then meets ``G p_K_r`` and
the team's bound is ``sum(K_r) - (R - 1)`` (:func:`~.region.team_bound`). Which cut is
best is decided by solving its regions (:mod:`surveillance_synth.check.cut_search`);
this module only proposes cuts and guesses, cheaply, which are worth solving:

- METIS k-way cuts with several seeds and balance factors (``ufactor``), on the free
  cells' 4-neighbour graph, and on the same graph with each edge weighted by how much the
  two cells see alike (the Jaccard overlap of their views): METIS then cuts where the view
  changes, at doors, corners and the mouths of corridors (:func:`metis_cut`);
- guard cuts: a few cells that together see most of the map (greedy cover), each growing
  a region over the cells it sees (:func:`guard_cut`);
- merges of a finer cut's neighbouring regions (:func:`merged_cuts`) and splits of one
  region of a coarser cut in two (:func:`split_cuts`);
- the moves of a local search from a solved cut: regions joined and cut again into as
  many (:func:`recut_cuts`), a bad region split and a cheap pair merged
  (:func:`split_merge_cuts`).

The score of a region (:func:`region_score`) is what its best-placed drone cannot see of
it from one cell, plus a share of its border (the target's ways in and out): a guess of
its ``K``, never a bound.
"""

from __future__ import annotations

import functools
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from surveillance_synth.formats.errors import InputError
from surveillance_synth.model import bitset
from surveillance_synth.model.gridworld import GridWorld

#: METIS balance factors tried (``ufactor``: allowed imbalance in thousandths; 30 is METIS's).
UFACTORS = (30, 150, 400)


@dataclass(frozen=True)
class Cut:
    """A candidate cut: how it was made and its regions (sorted by their smallest cell)."""

    how: str
    regions: tuple[frozenset[int], ...]

    def key(self) -> frozenset[frozenset[int]]:
        """The cut as a set of cell sets (two ways to the same cut are one candidate)."""
        return frozenset(self.regions)


def make_cut(how: str, regions: Iterable[Iterable[int]]) -> Cut:
    """A :class:`Cut` of ``regions`` (empty ones dropped), in the order of smallest cell."""
    parts = [frozenset(r) for r in regions if r]
    parts.sort(key=min)
    return Cut(how, tuple(parts))


class Geometry:
    """A map's free-cell graph and views, computed once for every candidate and score."""

    def __init__(self, grid: GridWorld) -> None:
        self.grid = grid
        self.free = grid.free
        self.index = {c: i for i, c in enumerate(self.free)}
        self.adjacency = [[self.index[n] for n in grid.neighbours(c)] for c in self.free]

    @functools.cached_property
    def views(self) -> tuple[int, ...]:
        """Per free cell, the free cells it sees, as a bitset of indices (when first asked)."""
        return self.grid.visibility()

    def cells(self, vertices: Iterable[int]) -> frozenset[int]:
        """The map cells of free-cell indices."""
        return frozenset(self.free[v] for v in vertices)

    def vertices(self, cells: Iterable[int]) -> list[int]:
        """The free-cell indices of map cells, sorted."""
        return sorted(self.index[c] for c in cells)


def components(adjacency: Sequence[Sequence[int]], members: Iterable[int]) -> list[list[int]]:
    """The connected pieces of the subgraph on ``members`` (each sorted)."""
    order = list(members)
    inside = set(order)
    seen: set[int] = set()
    out = []
    for v in order:
        if v in seen:
            continue
        piece, queue = [v], deque([v])
        seen.add(v)
        while queue:
            u = queue.popleft()
            for w in adjacency[u]:
                if w in inside and w not in seen:
                    seen.add(w)
                    piece.append(w)
                    queue.append(w)
        out.append(sorted(piece))
    return out


def metis_parts(
    geo: Geometry,
    members: Sequence[int],
    count: int,
    seed: int,
    *,
    ufactor: int = 30,
    weighted: bool = False,
) -> list[list[int]]:
    """METIS's k-way partition of the subgraph on ``members``, as connected pieces.

    Contiguous parts when the subgraph is connected; each part split into its connected
    pieces (so there may be more pieces than ``count``).
    """
    import pymetis  # noqa: PLC0415 (only a proposal needs it)

    if count <= 1 or len(members) <= 1:
        return components(geo.adjacency, members)
    local = {v: i for i, v in enumerate(members)}
    xadj, adjncy, weights = [0], [], []
    for v in members:
        for w in geo.adjacency[v]:
            if w in local:
                adjncy.append(local[w])
                weights.append(_similarity(geo, v, w) if weighted else 1)
        xadj.append(len(adjncy))
    connected = len(components(geo.adjacency, members)) == 1
    options = pymetis.Options(seed=seed, contig=1 if connected else 0, ufactor=ufactor)
    # k-way partitioning: METIS keeps parts contiguous only there, not in bisection
    answer = pymetis.part_graph(
        count,
        pymetis.CSRAdjacency(xadj, adjncy),
        eweights=weights if weighted else None,
        options=options,
        recursive=False,
    )
    groups: dict[int, list[int]] = {}
    for i, p in enumerate(answer.vertex_part):
        groups.setdefault(int(p), []).append(members[i])
    return [piece for g in groups.values() for piece in components(geo.adjacency, g)]


def _similarity(geo: Geometry, v: int, w: int) -> int:
    """An edge's weight: 1 + 100 x the Jaccard overlap of its two cells' views."""
    a, b = geo.views[v], geo.views[w]
    return 1 + (100 * (a & b).bit_count()) // max(1, (a | b).bit_count())


def metis_cut(geo: Geometry, count: int, seed: int, ufactor: int, weighted: bool) -> Cut:
    """A METIS cut of the whole map (module docstring), named by its options."""
    parts = metis_parts(geo, range(len(geo.free)), count, seed, ufactor=ufactor, weighted=weighted)
    how = f"metis{' views' if weighted else ''} seed {seed} ufactor {ufactor}"
    return make_cut(how, (geo.cells(p) for p in parts))


def guards(geo: Geometry, members: Sequence[int], count: int) -> list[int]:
    """``count`` cells of ``members`` that greedily see most of them (smallest on ties)."""
    views, left = geo.views, bitset.from_iter(members)
    chosen: list[int] = []
    for _ in range(count):
        best = max(members, key=lambda v: ((views[v] & left).bit_count(), -v))
        chosen.append(best)
        left &= ~views[best]
    return chosen


def guard_parts(geo: Geometry, members: Sequence[int], count: int) -> list[list[int]]:
    """Regions grown from greedy guards: first over the cells each guard sees, then the rest.

    Breadth-first from every guard at once (in guard order), a region claims a free
    neighbour its guard sees; then the cells no region claimed go to the first region that
    reaches them. Each region is connected by construction.
    """
    inside = set(members)
    owner: dict[int, int] = {}
    chosen = guards(geo, members, count)
    for i, g in enumerate(chosen):
        owner.setdefault(g, i)
    for only_seen in (True, False):
        queue = deque(sorted(owner, key=lambda v: (owner[v], v)))
        while queue:
            v = queue.popleft()
            o = owner[v]
            for w in geo.adjacency[v]:
                if (
                    w in inside
                    and w not in owner
                    and (not only_seen or geo.views[chosen[o]] >> w & 1)
                ):
                    owner[w] = o
                    queue.append(w)
    groups: dict[int, list[int]] = {}
    for v in sorted(owner):
        groups.setdefault(owner[v], []).append(v)
    return [sorted(g) for g in groups.values()]


def guard_cut(geo: Geometry, count: int) -> Cut:
    """A guard cut of the whole map into ``count`` regions (:func:`guard_parts`)."""
    parts = guard_parts(geo, range(len(geo.free)), count)
    return make_cut("guards", (geo.cells(p) for p in parts))


def adjacent(geo: Geometry, a: frozenset[int], b: frozenset[int]) -> bool:
    """Whether two regions share a border (4-neighbours)."""
    return any(n in b for c in a for n in geo.grid.neighbours(c))


def merged_cuts(geo: Geometry, finer: Cut, count: int) -> list[Cut]:
    """Cuts of ``count`` regions from ``finer`` by merging neighbouring regions.

    Every merge of one neighbouring pair when ``finer`` has one region more; otherwise the
    pair whose merge scores best is merged until ``count`` regions remain.
    """
    if len(finer.regions) <= count:
        return []
    out = []
    if len(finer.regions) == count + 1:
        for i, a in enumerate(finer.regions):
            for j in range(i + 1, len(finer.regions)):
                b = finer.regions[j]
                if adjacent(geo, a, b):
                    rest = [r for k, r in enumerate(finer.regions) if k not in (i, j)]
                    out.append(make_cut(f"{finer.how}, {i}+{j} merged", [*rest, a | b]))
        return out
    regions = list(finer.regions)
    while len(regions) > count:
        pairs = [
            (region_score(geo, a | b) - region_score(geo, a) - region_score(geo, b), i, j)
            for i, a in enumerate(regions)
            for j, b in enumerate(regions)
            if i < j and adjacent(geo, a, b)
        ]
        if not pairs:
            return []
        _, i, j = min(pairs)
        regions = [r for k, r in enumerate(regions) if k not in (i, j)] + [regions[i] | regions[j]]
    return [make_cut(f"{finer.how}, merged to {count}", regions)]


def ways(
    geo: Geometry, members: Sequence[int], count: int, seed: int
) -> list[list[frozenset[int]]]:
    """Ways to cut the cells ``members`` into ``count`` connected regions (repeats left out).

    METIS plain and view-weighted, each with balances 30, 400 and 800, and ``count``
    guards; a way that makes another number of connected pieces is left out.
    """
    if len(members) < count:
        return []
    made = [
        metis_parts(geo, members, count, seed, ufactor=uf, weighted=wt)
        for wt in (False, True)
        for uf in (30, 400, 800)
    ]
    made.append(guard_parts(geo, members, count))
    out: list[list[frozenset[int]]] = []
    for parts in made:
        cells = sorted((geo.cells(p) for p in parts), key=min)
        if len(cells) == count and cells not in out:
            out.append(cells)
    return out


def halves(geo: Geometry, region: frozenset[int], seed: int) -> list[list[frozenset[int]]]:
    """Ways to split ``region`` in two connected halves (:func:`ways`)."""
    return ways(geo, geo.vertices(region), 2, seed)


def recut_cuts(geo: Geometry, cut: Cut, ks: Sequence[int], seed: int) -> list[Cut]:
    """Moves of a local search that keep the count: regions joined and cut again as many.

    The groups joined: every region but the largest (with three regions or more), then
    the region of largest K with each of its neighbours; each group cut again every way
    of :func:`ways`.
    """
    n = len(cut.regions)
    groups = []
    if n >= 3:
        largest = max(range(n), key=lambda i: (len(cut.regions[i]), -i))
        groups.append([i for i in range(n) if i != largest])
    worst = max(range(n), key=lambda i: (ks[i], -i))
    groups += [
        sorted([worst, j])
        for j in range(n)
        if j != worst and adjacent(geo, cut.regions[worst], cut.regions[j])
    ]
    out = []
    for group in groups:
        union = frozenset().union(*(cut.regions[i] for i in group))
        kept = [r for i, r in enumerate(cut.regions) if i not in group]
        joined = "+".join(map(str, group))
        for h, parts in enumerate(ways(geo, geo.vertices(union), len(group), seed)):
            out.append(make_cut(f"{cut.how}; regions {joined} cut again ({h})", [*kept, *parts]))
    return unique(c for c in out if c.key() != cut.key())


def split_cuts(geo: Geometry, coarser: Cut, seed: int) -> list[Cut]:
    """Cuts with one region more: each region of ``coarser`` split in two (:func:`halves`)."""
    out = []
    for i, region in enumerate(coarser.regions):
        rest = [r for k, r in enumerate(coarser.regions) if k != i]
        for j, pair in enumerate(halves(geo, region, seed)):
            out.append(make_cut(f"{coarser.how}, region {i} split ({j})", [*rest, *pair]))
    return out


def split_merge_cuts(
    geo: Geometry, cut: Cut, ks: Sequence[int], count: int, seed: int
) -> list[Cut]:
    """Moves of a local search from a solved cut (``ks[i]``: region i's proved K).

    Split one of the three regions of largest K in two (:func:`halves`); with ``count``
    regions already, also merge a neighbouring pair of the other regions: the two pairs of
    least K sum and the pair of fewest cells, so the count stays. Ordered: the worst region
    first, then its halves, then the pairs.
    """
    order = sorted(range(len(cut.regions)), key=lambda i: (-ks[i], i))
    out = []
    for i in [i for i in order if ks[i] > 1][:3]:
        rest = [k for k in range(len(cut.regions)) if k != i]
        pairs = [
            (j, k)
            for j in rest
            for k in rest
            if j < k and adjacent(geo, cut.regions[j], cut.regions[k])
        ]
        cheap = sorted(pairs, key=lambda p: (ks[p[0]] + ks[p[1]], p))[:2]
        small = sorted(pairs, key=lambda p: (len(cut.regions[p[0]] | cut.regions[p[1]]), p))
        chosen = list(dict.fromkeys([*cheap, *small[:1]]))
        for h, pair in enumerate(halves(geo, cut.regions[i], seed)):
            if len(cut.regions) < count:
                kept = [cut.regions[k] for k in rest]
                out.append(make_cut(f"{cut.how}; region {i} split ({h})", [*kept, *pair]))
                continue
            for j, k in chosen:
                kept = [cut.regions[x] for x in rest if x not in (j, k)]
                merged = cut.regions[j] | cut.regions[k]
                how = f"{cut.how}; region {i} split ({h}), {j}+{k} merged"
                out.append(make_cut(how, [*kept, merged, *pair]))
    return unique(out)


def region_score(geo: Geometry, region: frozenset[int]) -> float:
    """A guess of a region's K: what one cell of it sees least of it, and a share of its border.

    Its cells minus the most any one of its cells sees of it, plus a quarter of its border
    length (free neighbour pairs with one cell outside). Only orders candidates.
    """
    members = set(geo.vertices(region))
    inside = bitset.from_iter(members)
    seen = max((geo.views[v] & inside).bit_count() for v in members)
    border = sum(1 for v in members for w in geo.adjacency[v] if w not in members)
    return len(members) - seen + border / 4


def cut_score(geo: Geometry, cut: Cut) -> float:
    """A guess of a cut's composed bound: its regions' scores summed, minus R - 1."""
    return sum(region_score(geo, r) for r in cut.regions) - (len(cut.regions) - 1)


def candidates(geo: Geometry, count: int, seed: int, seeds: int) -> list[Cut]:
    """The cuts of at most ``count`` regions proposed from scratch (METIS, guards, merges).

    ``seeds`` METIS seeds from ``seed`` on, each with every balance of :data:`UFACTORS`,
    plain and view-weighted; the guard cut; and merges of METIS cuts with one and two
    regions more. Deduplicated (the first way to a cut names it), cuts of more than
    ``count`` connected regions dropped.
    """
    if not 0 <= seed < 2**31 - seeds:
        raise InputError(f"--seed: expected an integer in [0, 2^31 - {seeds}), got {seed}")
    out: list[Cut] = []
    for s in range(seed, seed + seeds):
        for ufactor in UFACTORS:
            for weighted in (False, True):
                out.append(metis_cut(geo, count, s, ufactor, weighted))
    out.append(guard_cut(geo, count))
    for finer in (count + 1, count + 2):
        if finer <= len(geo.free):
            for weighted in (False, True):
                out += merged_cuts(geo, metis_cut(geo, finer, seed, 30, weighted), count)
    return unique(c for c in out if len(c.regions) <= count)


def unique(cuts: Iterable[Cut]) -> list[Cut]:
    """The cuts with repeats left out (the first of equal cuts kept)."""
    seen: set[frozenset[frozenset[int]]] = set()
    out = []
    for cut in cuts:
        if cut.key() not in seen:
            seen.add(cut.key())
            out.append(cut)
    return out
