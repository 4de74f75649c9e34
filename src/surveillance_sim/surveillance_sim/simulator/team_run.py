"""A team of drones, one region strategy each, against one target on the whole map.

ROS-free and in process: the closed loop the team's nodes run over DDS, made one
function. Each step the target moves over the whole map (its policy seeded), every
drone senses it by line of sight on the map, each drone's
:class:`~surveillance_synth.runtime.region_execution.RegionExecutor` takes its own
evidence and, with ``share``, every other drone's, and each drone flies to its waypoint.
What the run checks at every step is what the composition claims (README, "Teams and
regions"): each region's exact belief holds the target (projected to the region), keeps
its ``G p_K_r`` while its drone follows the strategy, and the team's exact belief keeps
at most the composed bound of cells out of every drone's sight.
"""

from __future__ import annotations

import functools
import math
import operator
import random
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.world_parts import World
from surveillance_synth.model import bitset
from surveillance_synth.model.belief import BeliefModel
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.gridworld import GridWorld
from surveillance_synth.model.region import team_bound
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.runtime.region_execution import RegionExecutor
from surveillance_synth.solve.strategy import Strategy

TEAM_POLICIES = ("random", "evasive")


@dataclass
class TeamRun:
    """What a team run saw: the largest unseen counts and every broken claim."""

    steps: int = 0
    bound: int = 0
    largest_team_unseen: int = 0
    largest_region_unseen: list[int] = field(default_factory=list)
    broken: list[str] = field(default_factory=list)
    narrowed: int = 0
    faults: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The run as a JSON object."""
        return dict(self.__dict__)


def region_k(strategy: Strategy) -> int:
    """The ``K`` of the ``G p_K`` a region strategy guarantees."""
    ks = [a.k for a in parse_spec(strategy.spec).safety if a.k is not None]
    if not ks:
        raise InputError(
            f"strategy of {strategy.game.name}: its spec {strategy.spec!r} has no G pK"
        )
    return min(ks)


def _union(masks: Sequence[int]) -> int:
    return functools.reduce(operator.or_, masks, 0)


def team_run(
    world: World,
    strategies: Sequence[Strategy],
    steps: int,
    *,
    policy: str = "random",
    seed: int = 0,
    share: bool = True,
) -> TeamRun:
    """Run the team's region strategies against one target policy (module docstring)."""
    if policy not in TEAM_POLICIES:
        raise InputError(f"policy: expected one of {', '.join(TEAM_POLICIES)}, got {policy!r}")
    grid = world.grid
    whole = grid.to_game()
    model = BeliefModel(whole)
    row = {c: i for i, c in enumerate(grid.free)}
    cell_of = grid.free
    executors = [RegionExecutor(s) for s in strategies]
    ks = [region_k(s) for s in strategies]
    run = TeamRun(bound=team_bound({str(i): k for i, k in enumerate(ks)}))
    run.largest_region_unseen = [0] * len(executors)
    rng = random.Random(seed)
    drones = [ex.layout.area[ex.game.agent_initial] for ex in executors]
    target = grid.target_start
    team = 1 << row[target]
    for step in range(steps + 1):
        if step > 0:
            target = _target_move(whole, grid, target, drones, policy=policy, rng=rng)
        sights = [whole.visible[row[d]] for d in drones]
        seen = target if any(s >> row[target] & 1 for s in sights) else None
        if step > 0:
            team = 1 << row[target] if seen is not None else model.post(team) & ~_union(sights)
        own = [target if s >> row[target] & 1 else None for s in sights]
        decisions = [
            ex.observe(step, d, o) for ex, d, o in zip(executors, drones, own, strict=True)
        ]
        if share:
            for i, ex in enumerate(executors):
                for j in range(len(drones)):
                    if j != i:
                        cells = {cell_of[t] for t in bitset.members(sights[j])}
                        ex.share(step, cells, own[j])
        for i, (ex, decision) in enumerate(zip(executors, decisions, strict=True)):
            _check_region(run, i, ex, step=step, target=target, decision=decision, k=ks[i])
            if decision is not None:
                drones[i] = ex.waypoint(decision)
        unseen = (team & ~_union([whole.visible[row[d]] for d in drones])).bit_count()
        run.largest_team_unseen = max(run.largest_team_unseen, unseen)
        if unseen > run.bound:
            run.broken.append(f"step {step}: the team has {unseen} unseen cells > {run.bound}")
        run.steps = step
    run.narrowed = sum(ex.shared["narrowed"] for ex in executors)
    for ex in executors:
        for key, n in (ex.executor.faults + ex.shared).items():
            run.faults[key] = run.faults.get(key, 0) + n
    return run


def _check_region(
    run: TeamRun,
    i: int,
    ex: RegionExecutor,
    *,
    step: int,
    target: int,
    decision: Any,
    k: int,
) -> None:
    """The region's exact belief holds the target, and keeps ``p_K`` while on strategy."""
    where = ex.layout.location(target)
    assert where is not None
    if not ex.executor.exact >> where & 1:
        run.broken.append(f"step {step}: region {i}'s belief lost the target")
    if decision is None:
        return
    unseen = ex.executor.model.unknown(decision.waypoint, ex.executor.exact)
    run.largest_region_unseen[i] = max(run.largest_region_unseen[i], unseen)
    if decision.node is not None and unseen > k:
        run.broken.append(f"step {step}: region {i} has {unseen} unseen > K {k}")


def _target_move(
    whole: SurveillanceGame,
    grid: GridWorld,
    target: int,
    drones: list[int],
    *,
    policy: str,
    rng: random.Random,
) -> int:
    """The target's next cell: any move (random), or out of every drone's sight and far."""
    free = grid.free
    row = {c: i for i, c in enumerate(free)}
    moves = [free[t] for t in whole.target_moves[row[target]]]
    if policy == "random":
        return rng.choice(moves)
    cols = grid.cols
    sight = _union([whole.visible[row[d]] for d in drones])

    def key(cell: int) -> tuple[bool, float]:
        r, c = divmod(cell, cols)
        near = min(math.hypot(r - dr, c - dc) for dr, dc in (divmod(d, cols) for d in drones))
        return (bool(sight >> row[cell] & 1), -near)

    best = min(key(c) for c in moves)
    return rng.choice([c for c in moves if key(c) == best])
