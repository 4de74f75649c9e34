"""A search among cuts for the best proved composed bound of a team of N drones.

``regions --count N --kstar``: for ``n = 2 .. N`` drones in turn (``n = 1`` alone when
``N = 1``), the candidate cuts of at most ``n`` regions (:mod:`surveillance_synth.model.cuts`:
METIS with several seeds and balances, plain and view-weighted, guard cuts, merges of finer
cuts, and every split of one region of the best ``n - 1`` cut) are ordered by their cheap
score, METIS's plain cut of ``n`` regions at ``--seed`` first (the cut of one proposal), and
the first ``candidates`` of them are solved: each region's least K proved
(:func:`~surveillance_synth.check.composition.solve_regions`, the regions of a candidate in
parallel), every cell set solved once whichever cuts hold it. A candidate whose regions
already solved compose to no better than the best found is not solved further.

The best proved bound with ``n - 1`` drones is kept with ``n`` (a cut of fewer regions than
drones leaves spare drones, whose sightings only shrink the team's belief:
docs/teams-and-regions.md, "More drones, never a worse bound"), so the bound found for
``n`` drones is at most the one for ``n - 1``. Deterministic for a seed when no limit stops
a region or the search (``search_time``).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from surveillance_synth.check.cluster import Cluster
from surveillance_synth.check.composition import RegionTask, composed, region_games, solve_regions
from surveillance_synth.formats.files.writing import write_atomic
from surveillance_synth.formats.world import World
from surveillance_synth.model.cuts import (
    Cut,
    Geometry,
    candidates,
    cut_score,
    make_cut,
    metis_cut,
    recut_cuts,
    split_cuts,
    split_merge_cuts,
    unique,
)
from surveillance_synth.model.region import LETTERS

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Settings:
    """How each region is solved, and how far the search goes."""

    form: str
    margin: int
    time_limit: float | None
    max_states: int | None
    max_memory: int
    jobs: int
    candidates: int = 6
    seeds: int = 3
    search_time: float | None = None
    remote: bool = False  # on a user's cluster: every region's task has all of max_memory


@dataclass
class Tried:
    """One candidate of the search and what came of it."""

    drones: int
    cut: Cut
    score: float
    status: str  # "solved", "pruned" (could not beat the best), "not tried" (search time)
    answers: list[dict[str, Any]] = field(default_factory=list)
    bound: int | None = None

    def to_json(self) -> dict[str, Any]:
        """The candidate as a JSON object (its regions by cells and K)."""
        return {
            "drones": self.drones,
            "how": self.cut.how,
            "score": round(self.score, 2),
            "status": self.status,
            "bound": self.bound,
            "regions": [
                _brief(cells, a) for cells, a in zip(self.cut.regions, self._padded(), strict=True)
            ],
        }

    def _padded(self) -> list[dict[str, Any] | None]:
        return [*self.answers, *([None] * (len(self.cut.regions) - len(self.answers)))]


def _brief(cells: frozenset[int], answer: Mapping[str, Any] | None) -> dict[str, Any]:
    """A candidate's region: its size and smallest cell, and its K when solved."""
    out: dict[str, Any] = {"cells": len(cells), "first_cell": min(cells)}
    if answer is not None:
        out.update({k: answer[k] for k in ("k_star", "k_lower", "k_upper", "proved")})
    return out


@dataclass
class Search:
    """The search's state: the cache of region answers by cell set, and the candidates."""

    world: World
    settings: Settings
    staging: Path | None
    cluster: Cluster | None = None
    solved: dict[frozenset[int], dict[str, Any]] = field(default_factory=dict)
    tried: list[Tried] = field(default_factory=list)
    best: Tried | None = None
    by_drones: dict[int, int | None] = field(default_factory=dict)
    t0: float = field(default_factory=time.perf_counter)
    #: the map's visibility (:meth:`~..model.gridworld.GridWorld.visibility`), once for all
    sight: tuple[int, ...] | None = None

    def out_of_time(self) -> bool:
        """Whether the search's own time is spent (no new candidate is started then)."""
        limit = self.settings.search_time
        return limit is not None and time.perf_counter() - self.t0 >= limit

    def solve(self, cut: Cut) -> list[dict[str, Any]]:
        """Every region of ``cut`` solved (cached ones reused), in the cut's order."""
        todo = [r for r in dict.fromkeys(cut.regions) if r not in self.solved]
        if todo:
            named = {LETTERS[i]: r for i, r in enumerate(cut.regions)}
            games = region_games(
                self.world,
                {k: v for k, v in named.items() if v in todo},
                self.settings.margin,
                self.sight,
            )
            s = self.settings
            share = s.max_memory if s.remote else s.max_memory // max(1, min(s.jobs, len(games)))
            tasks = [
                RegionTask(
                    rg, s.form, s.time_limit, s.max_states, share, self._stage(len(self.solved) + i)
                )
                for i, rg in enumerate(games)
            ]
            for rg, answer in zip(
                games, solve_regions(tasks, s.jobs, cluster=self.cluster), strict=True
            ):
                self.solved[frozenset(rg.cells)] = answer
        # each answer under its name in this cut (a cached one was solved under another's)
        return [{**self.solved[r], "region": LETTERS[i]} for i, r in enumerate(cut.regions)]

    def _stage(self, uid: int) -> Path | None:
        """A staging folder for one region's proofs (published for the chosen cut only)."""
        if self.staging is None:
            return None
        folder = self.staging / f"r{uid}"
        folder.mkdir()
        return folder

    def consider(self, drones: int, cut: Cut, score: float) -> None:
        """Solve ``cut`` unless it cannot beat the best; keep it if it is better."""
        if self.best is not None and self.out_of_time():
            self.tried.append(Tried(drones, cut, score, "not tried"))
            return
        known = [self.solved[r]["k_upper"] for r in cut.regions if r in self.solved]
        floor = sum(k for k in known if k is not None) - (len(cut.regions) - 1)
        if self.best is not None and self.best.bound is not None and floor >= self.best.bound:
            self.tried.append(Tried(drones, cut, score, "pruned"))
            return
        answers = self.solve(cut)
        bound = composed(self.settings.form, answers)["team_bound"]
        entry = Tried(drones, cut, score, "solved", answers, bound)
        self.tried.append(entry)
        if (
            bound is not None
            and (self.best is None or self.best.bound is None or bound < self.best.bound)
        ) or self.best is None:
            self.best = entry


def search_cuts(
    world: World,
    count: int,
    seed: int,
    settings: Settings,
    staging: Path | None,
    *,
    cluster: Cluster | None = None,
) -> Search:
    """The search for ``count`` drones (module docstring); ``best`` is the chosen cut.

    Every candidate's regions are tasks on ``cluster`` (one client for the whole search),
    or, when None, on a cluster of their own per candidate
    (:func:`~surveillance_synth.check.composition.solve_regions`).
    """
    geo = Geometry(world.grid)
    search = Search(world, settings, staging, cluster, sight=geo.views)
    first = 1 if count == 1 else 2
    for n in range(first, count + 1):
        pool = _pool(geo, n, seed, settings.seeds, search)
        for cut in pool[: settings.candidates]:
            search.consider(n, cut, cut_score(geo, cut))
        _improve(geo, n, seed, search)
        search.by_drones[n] = None if search.best is None else search.best.bound
        log.info("%d drones: best bound %s", n, search.by_drones[n])
    return search


def _improve(geo: Geometry, n: int, seed: int, search: Search) -> None:
    """Local search from the best cut: regions joined and cut again, or split and merged.

    Rounds of moves (:func:`~surveillance_synth.model.cuts.recut_cuts`, then
    :func:`~surveillance_synth.model.cuts.split_merge_cuts`) from the best
    cut so far, until a round's moves bring nothing better or twice ``candidates`` moves
    are spent (for these ``n`` drones).
    """
    budget = 2 * search.settings.candidates
    while budget > 0 and search.best is not None and search.best.bound is not None:
        best = search.best
        ks = [a["k_upper"] for a in best.answers]
        done = {t.cut.key() for t in search.tried}
        moves = recut_cuts(geo, best.cut, ks, seed) + split_merge_cuts(geo, best.cut, ks, n, seed)
        moves = [c for c in unique(moves) if c.key() not in done]
        for cut in moves[:budget]:
            budget -= 1
            search.consider(n, cut, cut_score(geo, cut))
            if search.best is not best:
                break
        if search.best is best:
            return


def _pool(geo: Geometry, n: int, seed: int, seeds: int, search: Search) -> list[Cut]:
    """The candidates for ``n`` drones not tried before, in the order they are solved."""
    if n == 1:
        return [make_cut("the whole map", [geo.free])]
    fresh = candidates(geo, n, seed, seeds)
    if search.best is not None:
        fresh += split_cuts(geo, search.best.cut, seed)
    done = {t.cut.key() for t in search.tried}
    pool = [c for c in unique(fresh) if c.key() not in done and len(c.regions) <= n]
    plain = metis_cut(geo, n, seed, 30, weighted=False)
    pool.sort(key=lambda c: (c.key() != plain.key(), cut_score(geo, c)))
    return pool


def publish(
    search: Search, proof_dir: Path, names: Mapping[str, frozenset[int]]
) -> list[dict[str, Any]]:
    """The chosen cut's answers, its proofs written to ``proof_dir`` under its region names.

    A region solved under another cut's name has its game's name (in the game, the
    strategy's game and the counterexample) set to its name in the chosen cut.
    """
    out = []
    for name, cells in names.items():
        answer = json.loads(json.dumps(search.solved[cells]))
        old = answer["region"]
        answer["region"] = name
        for key, what in (("game_file", None), ("strategy", "file"), ("counterexample", "file")):
            holder = answer if what is None else answer.get(key) or {}
            source = holder.get(what or key)
            if source is None:
                continue
            target = proof_dir / Path(source).name.replace(f"region-{old}.", f"region-{name}.")
            write_atomic(target, _renamed(Path(source).read_text(), search.world, old, name))
            holder[what or key] = str(target)
        out.append(answer)
    return out


def _renamed(text: str, world: World, old: str, new: str) -> str:
    """A proof file's JSON with the region game's name ``old`` replaced by ``new``."""
    data = json.loads(text)
    was, now = f"{world.grid.name}-region-{old}", f"{world.grid.name}-region-{new}"
    for holder in (data, data.get("game") if isinstance(data.get("game"), dict) else None):
        if holder is not None and holder.get("name") == was:
            holder["name"] = now
    compact = json.dumps(data, separators=(",", ":"))
    return compact + "\n" if text.endswith("\n") else compact
