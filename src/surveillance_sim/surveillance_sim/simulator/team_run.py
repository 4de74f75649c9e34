"""A team of drones, one region strategy each, against one target on the whole map.

ROS-free and in process: the closed loop the team's nodes run over DDS, made one
function. Each step the target moves over the whole map (its policy seeded), every
drone senses it by line of sight on the map, each drone's
:class:`~surveillance_synth.runtime.region_execution.RegionExecutor` takes its own
evidence and, with ``share``, every other drone's, and each drone flies to its waypoint.
What the run checks at every step is what the composition claims
(docs/teams-and-regions.md, "What composes, and why"): each region's exact belief holds
the target (projected to the region), keeps its ``G p_K_r`` while its drone follows the
strategy, and the team's exact belief keeps at most the composed bound of cells out of
every drone's sight.
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from surveillance_sim.simulator.team_simulation import Joint, TeamRecord, team_simulation
from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.world import World
from surveillance_synth.model import bitset
from surveillance_synth.model.belief import BeliefModel
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.region import team_bound
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.runtime.decision import Decision
from surveillance_synth.runtime.region_execution import RegionExecutor
from surveillance_synth.solve.strategy import Strategy


@dataclass
class TeamRun:
    """What a team run saw: the largest unseen counts and every broken claim."""

    steps: int = 0
    bound: int = 0
    largest_team_unseen: int = 0
    largest_region_unseen: list[int] = field(default_factory=list)
    broken: list[str] = field(default_factory=list)
    narrowed: int = 0
    illegal: int = 0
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
    grid = world.grid
    executors = [RegionExecutor(s) for s in strategies]
    starts = [ex.layout.area[ex.game.agent_initial] for ex in executors]
    sim = team_simulation(grid, starts, [ex.moves() for ex in executors], policy, seed)
    whole = sim.game
    model = BeliefModel(whole)
    ks = [region_k(s) for s in strategies]
    run = TeamRun(bound=team_bound({str(i): k for i, k in enumerate(ks)}))
    run.largest_region_unseen = [0] * len(executors)
    record = sim.reset()
    team = 1 << record.target
    for step in range(steps + 1):
        if step > 0:
            record = sim.advance()
            sights = [whole.visible[d] for d in record.drones]
            team = (
                1 << record.target
                if record.team_seen is not None
                else model.post(team) & ~_union(sights)
            )
        joint = _decide(run, executors, record, whole=whole, share=share, ks=ks)
        if step > 0:  # step 0's decision is the start itself (as the lockstep protocol has it)
            sim.apply(joint)
        unseen = (team & ~_union([whole.visible[d] for d in sim.drones])).bit_count()
        run.largest_team_unseen = max(run.largest_team_unseen, unseen)
        if unseen > run.bound:
            run.broken.append(f"step {step}: the team has {unseen} unseen cells > {run.bound}")
        run.steps = step
    run.narrowed = sum(ex.shared["narrowed"] for ex in executors)
    for ex in executors:
        for key, n in (ex.executor.faults + ex.shared).items():
            run.faults[key] = run.faults.get(key, 0) + n
    run.illegal = sum(sim.illegal)
    return run


def _decide(
    run: TeamRun,
    executors: list[RegionExecutor],
    record: TeamRecord,
    *,
    whole: SurveillanceGame,
    share: bool,
    ks: list[int],
) -> Joint:
    """Every drone's evidence, shared when asked, its decision checked; the waypoints."""
    free = [int(n) for n in whole.agent_names or ()]
    index = {c: i for i, c in enumerate(free)}
    cells = [free[d] for d in record.drones]
    own = [None if s is None else free[s] for s in record.seen]
    decisions = [
        ex.observe(record.step, c, o) for ex, c, o in zip(executors, cells, own, strict=True)
    ]
    if share:
        sights = [{free[t] for t in bitset.members(whole.visible[d])} for d in record.drones]
        for i, ex in enumerate(executors):
            for j in range(len(executors)):
                if j != i:
                    ex.share(record.step, sights[j], own[j])
    joint: list[int | None] = []
    target = free[record.target]
    for i, (ex, decision) in enumerate(zip(executors, decisions, strict=True)):
        _check_region(run, i, ex, step=record.step, target=target, decision=decision, k=ks[i])
        joint.append(None if decision is None else index[ex.waypoint(decision)])
    return tuple(joint)


def _union(masks: Sequence[int]) -> int:
    return functools.reduce(operator.or_, masks, 0)


def _check_region(
    run: TeamRun,
    i: int,
    ex: RegionExecutor,
    *,
    step: int,
    target: int,
    decision: Decision | None,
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
