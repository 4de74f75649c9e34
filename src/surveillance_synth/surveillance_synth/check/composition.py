"""Each region's least K, proved in parallel, and the team's composed bound.

For every region of a world (:mod:`surveillance_synth.model.region`), the region's game
with its drone, and :func:`~surveillance_synth.check.kstar.least_k` on it: the least
``K_r`` for which the drone meets ``G p_K_r`` there, both ways proved by ``verify``'s
code (or, after a limit, the bracket settled). The regions are tasks on a Dask
cluster (:mod:`surveillance_synth.check.cluster`), each answer proved again where it
is used. If every region has a proved upper bound ``K_r``, the team of one drone per
region keeps its uncertainty within :func:`~surveillance_synth.model.region.team_bound`
of them (docs/teams-and-regions.md, "Regions").
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Mapping, Set
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from surveillance_synth.check.cluster import Cluster, connected, results
from surveillance_synth.formats.errors import GameError, InputError
from surveillance_synth.formats.files.writing import write_atomic
from surveillance_synth.formats.world import World
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.region import RegionGame, central_cell, region_game, team_bound
from surveillance_synth.model.team import Drone

if TYPE_CHECKING:
    from surveillance_synth.check.kstar import LeastK

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RegionTask:
    """One region to solve: its game, the spec form and the limits of its solve."""

    region: RegionGame
    form: str
    time_limit: float | None
    max_states: int | None
    max_memory: int | None
    proof_dir: Path | None


def region_drone(world: World, name: str, cells: Set[int]) -> Drone:
    """The drone that watches region ``name``.

    A team world's drone whose ``region`` is ``name``; otherwise a drone with the agent's
    (or the first drone's) speed and may_stay, starting at the agent's start when that
    lies in the region and at the region's most central cell when not.
    """
    grid = world.grid
    if world.team is not None:
        for drone in world.team.drones:
            if drone.region == name:
                return drone
    start = grid.agent_start if grid.agent_start in cells else central_cell(grid, cells)
    return Drone(f"drone_{name}", start, grid.agent_speed, grid.agent_may_stay, name)


def region_named(world: World, cells: Set[int]) -> str:
    """The name of the world's region made of ``cells`` (a region strategy's)."""
    for name, region in world.regions.items():
        if region == cells:
            return name
    known = ", ".join(world.regions) or "none"
    raise InputError(f"regions: no region of {world.grid.name} has these cells ({known})")


def named_region_game(world: World | None, name: str, margin: int, where: str) -> SurveillanceGame:
    """The game of region ``name`` of the world read from ``where`` (one-line errors)."""
    if world is None:
        raise InputError(f"region: {where} is a game file; regions are a world's")
    if name not in world.regions:
        known = ", ".join(world.regions) or "none"
        raise InputError(f"region: {name!r} is not a region of {where} ({known})")
    if margin < 0:
        raise InputError(f"margin: expected cells >= 0, got {margin}")
    try:
        return region_games(world, {name: world.regions[name]}, margin)[0].game
    except GameError as exc:
        raise InputError(f"{where}: {exc}") from None


def region_games(
    world: World,
    regions: Mapping[str, Set[int]],
    margin: int = 0,
    sight: tuple[int, ...] | None = None,
) -> list[RegionGame]:
    """The game of every region with its drone (:func:`region_drone`).

    ``sight``: the map's visibility when the caller has it (else computed once here).
    """
    if sight is None and regions:
        sight = world.grid.visibility()
    return [
        region_game(world.grid, name, cells, region_drone(world, name, cells), margin, sight)
        for name, cells in regions.items()
    ]


def region_answer(task: RegionTask) -> LeastK:
    """The least K of one region's game, proved where it ran (a worker's task)."""
    from surveillance_synth.check.kstar import least_k  # noqa: PLC0415 (the solver)

    return least_k(
        task.region.game,
        task.form,
        time_limit=task.time_limit,
        max_states=task.max_states,
        max_memory=task.max_memory,
    )


def region_task(task: RegionTask) -> LeastK:
    """:func:`region_answer` as a worker's task: its memory bound from the task's start."""
    from surveillance_synth.refinement.budget import reset_peak_memory  # noqa: PLC0415

    reset_peak_memory()
    return region_answer(task)


def region_result(task: RegionTask, answer: LeastK, *, prove: bool = True) -> dict[str, Any]:
    """A region's answer as a JSON object, its proofs written to the proof folder.

    With ``prove`` (an answer from a worker), the strategy and counterexample are
    checked again here by ``verify``'s code on this process's game before they are
    written or composed (:func:`~surveillance_synth.check.parallel_kstar.prove_again`).
    """
    from surveillance_synth.check.parallel_kstar import prove_again  # noqa: PLC0415

    region = task.region
    if prove:
        prove_again(region.game, answer)
    out = answer.to_json()
    out.pop("checks")
    out["region"] = region.name
    out["cells"] = len(region.cells)
    out["area"] = len(region.area)
    out["drone_start"] = region.area[region.game.agent_initial]
    if task.proof_dir is not None:
        _write_proofs(task, answer, out)
    return out


def solve_region(task: RegionTask) -> dict[str, Any]:
    """The least K of one region's game, proved, as a JSON object (in this process)."""
    return region_result(task, region_answer(task), prove=False)


def _write_proofs(task: RegionTask, answer: Any, out: dict[str, Any]) -> None:
    """The region's game, and its strategy and counterexample, into the proof folder."""
    assert task.proof_dir is not None
    stem = task.proof_dir / f"region-{task.region.name}"
    game_file = stem.with_suffix(".game.json")
    write_atomic(game_file, json.dumps(task.region.game.to_json(), separators=(",", ":")))
    out["game_file"] = str(game_file)
    if answer.at is not None and answer.at.result.strategy is not None:
        path = stem.with_suffix(".strategy.json")
        answer.at.result.strategy.write(path)
        out["strategy"]["file"] = str(path)
    if answer.below is not None:
        path = stem.with_suffix(".counterexample.json")
        data = {"spec": answer.below.spec, **answer.below.result.to_json()}
        write_atomic(path, json.dumps(data, separators=(",", ":")) + "\n")
        out["counterexample"]["file"] = str(path)


def solve_regions(
    tasks: list[RegionTask],
    jobs: int,
    *,
    scheduler: str | None = None,
    cluster: Cluster | None = None,
) -> list[dict[str, Any]]:
    """Every region's answer (:func:`region_result`), in the order of ``tasks``.

    Each region's game is a task on a Dask cluster (:mod:`surveillance_synth.check.cluster`):
    ``cluster`` if given (one client for many calls), else the one at ``scheduler``, else
    a local cluster of ``jobs`` processes. Each answer is proved again here and its proof
    files written as it arrives, so a scheduler lost mid-run
    (:class:`~surveillance_synth.check.cluster.ClusterError`) leaves the proofs already in.
    With no cluster or scheduler and one job or one region, in this process.
    """
    if cluster is not None:
        return _solved_on(cluster, tasks)
    if not scheduler and (jobs <= 1 or len(tasks) <= 1):
        return [solve_region(t) for t in tasks]
    with connected(min(jobs, len(tasks)), scheduler) as on:
        return _solved_on(on, tasks)


def _solved_on(cluster: Cluster, tasks: list[RegionTask]) -> list[dict[str, Any]]:
    """The regions' answers from tasks on ``cluster``, each proved here as it arrives."""
    futures = {cluster.submit(region_task, task): i for i, task in enumerate(tasks)}
    answers: list[dict[str, Any] | None] = [None] * len(tasks)
    for n, (future, answer) in enumerate(results(cluster, futures), 1):
        i = futures[future]
        answers[i] = region_result(tasks[i], answer)
        log.info("region %s: proved answer in (%d of %d)", tasks[i].region.name, n, len(tasks))
    return [a for a in answers if a is not None]


def composes(form: str) -> bool:
    """Whether a region spec form guarantees ``G p{K}`` (the one term that composes)."""
    return "G p{K}" in [t.strip() for t in form.rsplit("->", maxsplit=1)[-1].split("&")]


def composed(form: str, answers: list[dict[str, Any]]) -> dict[str, Any]:
    """The team's bound from the regions' proved upper bounds (None if one has none).

    Only a form guaranteeing ``G p{K}`` composes; ``bound_exact`` says whether every
    region's K is its least (otherwise the bound uses the upper ends of brackets).
    """
    uppers = {a["region"]: a["k_upper"] for a in answers}
    proved = all(a["proved"] and a["k_upper"] is not None for a in answers)
    exact = all(a["k_star"] is not None for a in answers)
    bound = team_bound(uppers) if proved and composes(form) else None
    return {"team_bound": bound, "bound_exact": exact and bound is not None}


def default_jobs() -> int:
    """Worker processes: the CPUs this process may use."""
    return len(os.sched_getaffinity(0))
