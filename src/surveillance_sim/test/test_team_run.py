"""A team of region strategies in process (simulator/team_run.py, runtime/region_execution.py):
every claim of the composition checked at every step, and the checks shown able to fail."""

from __future__ import annotations

import dataclasses
import functools
from functools import cache

import pytest

from surveillance_msgs_py.grid import GridGeometry
from surveillance_sim.simulator.continuous import ContinuousRun, Sensor
from surveillance_sim.simulator.team_run import region_k, team_run
from surveillance_sim.simulator.team_simulation import TeamTarget
from surveillance_synth import parse_spec, synthesize
from surveillance_synth.check.composition import region_games
from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.world_file import World, parse_world
from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame, load_game
from surveillance_synth.model.region import OUTSIDE
from surveillance_synth.runtime.execution import Decision, Executor
from surveillance_synth.runtime.region_execution import (
    PeerEvidence,
    PeerSightings,
    RegionExecutor,
    RegionLayout,
    narrow_to,
)
from surveillance_synth.runtime.timed_steps import (
    CellTracker,
    TimeAssumption,
    TimedDecision,
    TimedSteps,
)
from surveillance_synth.solve.strategy import Strategy
from synth_testlib import HALL_MAP, HALL_REGIONS, PAPER5X5

HALL = (
    HALL_MAP
    + HALL_REGIONS
    + """\
target: {speed: 1, may_stay: true}
sensor: {range: 4}
"""
)


@cache
def hall() -> World:
    return parse_world(HALL, "hall.yaml")


@cache
def strategies() -> tuple[Strategy, ...]:
    """Each region's strategy at its least K."""
    out = []
    for rg in region_games(hall(), hall().regions):
        k = 1
        while not (result := synthesize(rg.game, parse_spec(f"G p{k}"))).realizable:
            k += 1
        assert result.strategy is not None
        out.append(result.strategy)
    return tuple(out)


@pytest.mark.parametrize("policy", ["random", "evasive"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_claim_holds_at_every_step(policy: str, seed: int) -> None:
    shared = team_run(hall(), strategies(), 300, policy=policy, seed=seed)
    alone = team_run(hall(), strategies(), 300, policy=policy, seed=seed, share=False)
    for run in (shared, alone):
        assert run.broken == []
        assert run.illegal == 0  # every waypoint was one of the drone's moves
        assert run.steps == 300
        assert run.bound == sum(region_k(s) for s in strategies()) - 1
        assert run.largest_team_unseen <= run.bound
        assert max(run.largest_region_unseen) > 0  # the target was out of sight at times
    assert shared.narrowed > 0 and alone.narrowed == 0
    # the same target walk (random ignores the drones; the drones move on their own
    # evidence): sharing only ever shrinks a region's belief
    if policy == "random":
        for with_, without in zip(
            shared.largest_region_unseen, alone.largest_region_unseen, strict=True
        ):
            assert with_ <= without


def test_a_claim_the_strategy_does_not_make_is_caught() -> None:
    """A region strategy relabelled to claim a smaller K than it keeps: the run says so."""
    lying = []
    for s in strategies():
        k = region_k(s)
        lying.append(dataclasses.replace(s, spec="G p1") if k > 1 else s)
    assert lying != list(strategies())
    run = team_run(hall(), lying, 300, policy="random", seed=0)
    assert any("unseen > K 1" in b for b in run.broken)


def test_the_layout_comes_from_the_region_game_names() -> None:
    rg = region_games(hall(), hall().regions)[0]
    layout = RegionLayout.of(rg.game)
    assert layout.area == rg.area and layout.cells == rg.cells
    assert layout.outside == rg.outside
    assert layout.location(rg.cells[3]) == 3
    outside_cell = next(c for c in hall().grid.free if c not in rg.cells)
    assert layout.location(outside_cell) == rg.outside
    plain = hall().grid.to_game()
    assert RegionLayout.of(plain).outside is None  # a whole map is one region
    broken = dataclasses.replace(rg.game, target_names=(OUTSIDE, *rg.game.target_names[:-1]))
    with pytest.raises(InputError, match="must be the region game's last location"):
        RegionLayout.of(broken)


def test_shared_evidence_narrows_only_its_own_step_and_never_contradicts() -> None:
    strategy = strategies()[0]
    ex = RegionExecutor(strategy)
    start = ex.layout.area[strategy.game.agent_initial]
    assert ex.observe(0, start, None) is not None
    assert ex.executor.exact == 1 << ex.layout.outside  # type: ignore[operator]
    assert not ex.share(1, set(), None) and ex.shared["late"] == 1
    other_cell = next(c for c in hall().grid.free if c not in ex.layout.cells)
    assert ex.share(0, set(), other_cell)  # seen outside: out, as before
    assert not ex.share(0, set(), ex.layout.cells[0])  # seen inside: contradicts {out}
    assert ex.shared["contradicting"] == 1
    decision = ex.observe(1, start, None)
    assert decision is not None
    before = ex.executor.exact
    inside = [ex.layout.cells[t] for t in range(len(ex.layout.cells)) if before >> t & 1]
    assert inside  # the target may have entered
    assert ex.share(1, set(inside), None)
    assert ex.executor.exact == before & ~sum(1 << ex.layout.cells.index(c) for c in inside)
    assert ex.shared["narrowed"] == 1
    assert ex.observe(2, other_cell, None) is None  # a drone pushed out of its area
    assert ex.shared["outside_area"] == 1


def _peer_setup() -> tuple[RegionExecutor, PeerEvidence, int, Decision]:
    """Region a's executor at step 1, with a peer whose sight covers what it may not see."""
    strategy = strategies()[0]
    ex = RegionExecutor(strategy)
    start_cell = ex.layout.area[strategy.game.agent_initial]
    ex.observe(0, start_cell, None)
    whole = hall().grid.to_game()
    free = hall().grid.free
    row = {c: i for i, c in enumerate(free)}

    def sight(cell: int) -> set[int]:
        return {free[t] for t in range(whole.n_target) if whole.vis(row[cell], t)}

    peers = PeerEvidence(ex.executor, ex.layout, sight, 2)
    decision = ex.observe(1, start_cell, None)
    assert decision is not None
    inside = [ex.layout.cells[t] for t in range(len(ex.layout.cells)) if ex.executor.exact >> t & 1]
    assert inside
    peer_cell = next(c for c in free if set(inside) & sight(c))
    return ex, peers, peer_cell, decision


@pytest.mark.parametrize("pose_first", [True, False])
def test_peer_evidence_of_the_current_step_narrows_in_either_order(pose_first: bool) -> None:
    ex, peers, cell, _ = _peer_setup()
    before = ex.executor.exact
    parts = [lambda: peers.pose(0, 1, cell), lambda: peers.detection(0, 1, None)]
    for part in parts if pose_first else parts[::-1]:
        part()
    assert peers.counts["peer_narrowed"] == 1
    assert ex.executor.exact != before and ex.executor.exact & ~before == 0


def test_peer_evidence_ahead_waits_for_its_step_and_late_or_foreign_is_counted() -> None:
    ex, peers, cell, decision = _peer_setup()
    peers.pose(1, 2, cell)
    peers.detection(1, 2, None)
    assert sum(peers.counts.values()) == 0  # step 2 is not decided yet: kept
    assert ex.observe(2, ex.waypoint(decision), None) is not None
    peers.decided(2)
    assert (
        peers.counts["peer_narrowed"]
        + peers.counts["peer_same"]
        + peers.counts["peer_contradicting"]
        == 1
    )
    peers.pose(0, 0, cell)
    assert peers.counts["late_peer_evidence"] == 1
    peers.pose(5, 2, cell)
    assert peers.counts["unknown_peer"] == 1
    peers.pose(0, 2 + 9, cell)
    assert peers.counts["early_peer_evidence"] == 1
    assert not peers.poses and not peers.seen  # nothing kept past its step


def test_peer_evidence_of_an_old_run_never_narrows_a_new_one() -> None:
    """Kept evidence for a step to come is of the run it came in: a new run (the
    executor's step 0, or the peer's) forgets it."""
    ex, peers, cell, _ = _peer_setup()
    peers.pose(0, 5, cell)
    peers.detection(0, 5, None)  # the old run's step 5, early
    start_cell = ex.layout.area[ex.game.agent_initial]
    ex.executor.last_step = None  # a new run, as the step pairing starts one
    assert ex.observe(0, start_cell, None) is not None
    peers.decided(0)
    assert not peers.poses and not peers.seen
    peers.pose(1, 7, cell)
    peers.detection(1, 7, None)
    peers.pose(1, 0, cell)  # the peer's topics restart: its old step 7 is forgotten
    peers.detection(1, 0, None)
    assert (1, 7) not in peers.poses and (1, 7) not in peers.seen


def test_peer_evidence_kept_is_bounded() -> None:
    strategy = strategies()[0]
    ex = RegionExecutor(strategy)
    peers = PeerEvidence(ex.executor, ex.layout, lambda cell: set(), 1)
    for step in range(5000):  # before the executor's first step: every step is ahead
        peers.pose(0, step, 0)
    assert len(peers.poses) <= 1024
    assert peers.counts["dropped_peer_evidence"] == 5000 - 1024


# -- a team in continuous time, in process --------------------------------------------

#: The team's detectors: 10 Hz, 50 ms from sample to message.
TEAM_SENSOR = Sensor(rate_hz=10.0, latency=0.05)


@dataclasses.dataclass
class TeamFlight:
    """What a continuous team run made: each drone's decisions, and the truth by time."""

    executors: list[Executor]
    layouts: list[RegionLayout]
    decisions: list[list[TimedDecision]]
    truth: dict[float, int]
    outside_sightings: int = 0
    shared: list[PeerSightings] = dataclasses.field(default_factory=list)


def fly_team(policy: str, seed: int, seconds: float = 90.0, *, share: bool = False) -> TeamFlight:
    """The hall's drones fly their region strategies on time against one walking target.

    Each drone's poses are located in its area, its sightings in its region's cells (one
    outside the region is no sighting in its region's game: the target is at ``out``),
    as the executor node does on ``clock:=time``. With ``share`` every drone's sightings
    go to the others' :class:`PeerSightings`.
    """
    world = hall()
    grid, game = world.grid, world.to_game()
    free, cols = grid.free, grid.cols
    g = GridGeometry(grid.rows, cols, 1.0)
    location = {c: i for i, c in enumerate(free)}
    plans = strategies()
    layouts = [RegionLayout.of(s.game) for s in plans]
    starts = [
        location[lay.area[s.game.agent_initial]] for lay, s in zip(layouts, plans, strict=True)
    ]
    coords = [divmod(c, cols) for c in free]
    run = ContinuousRun(
        game,
        TeamTarget(game, policy, seed, coords),
        centre=lambda loc: g.centre(free[loc]),
        locate=lambda x, y: location.get(g.cell_at(x, y)),
        neighbours=[[location[n] for n in grid.neighbours(c)] for c in free],
        cell_size=1.0,
        target_speed_mps=0.2,
        sensor=TEAM_SENSOR,
        seed=seed,
        starts=starts,
    )
    executors, steps, trackers = [], [], []
    for lay, plan in zip(layouts, plans, strict=True):
        ex = Executor(plan)
        ex.deferred = True
        executors.append(ex)
        steps.append(TimedSteps(ex, TimeAssumption(1.0, grid.target_speed, 0.2), 0.3))
        area = {c: i for i, c in enumerate(lay.area)}
        trackers.append(
            CellTracker(
                functools.partial(lambda a, x, y: a.get(g.cell_at(x, y)), area),
                functools.partial(lambda a, loc: g.centre(a[loc]), lay.area),
                0.25,
            )
        )
    flight = TeamFlight(executors, layouts, [[] for _ in plans], {0.0: run.target_at})
    if share:
        assumption = TimeAssumption(1.0, grid.target_speed, 0.2)
        flight.shared = [
            PeerSightings(ex, lay, assumption.target_steps, len(plans))
            for ex, lay in zip(executors, layouts, strict=True)
        ]
    while run.time < seconds:
        sample = run.advance(0.02)
        flight.truth[round(run.time, 6)] = run.target_at
        made: list[tuple[int, TimedDecision]] = []
        for i, t, x, y, _ in sample.poses:
            made += [(i, d) for d in steps[i].pose(t, trackers[i].update(x, y))]
        for i, stamp, x, y in sample.sightings:
            for j, peers in enumerate(flight.shared):
                if j != i:
                    peers.sighting(i, stamp, g.cell_at(x, y))
            seen = layouts[i].cell_index.get(g.cell_at(x, y))
            if seen is None:
                flight.outside_sightings += 1
                continue
            made += [(i, d) for d in steps[i].detection(stamp, seen)]
        for i, st in enumerate(steps):
            made += [(i, d) for d in st.tick(run.time)]
        for i, d in made:
            if flight.shared:
                flight.shared[i].decided(d.since, d.at)
                d.decision.exact = executors[i].exact
            run.set_goal(*g.centre(layouts[i].area[d.decision.waypoint]), drone=i)
            flight.decisions[i].append(d)
    return flight


@pytest.mark.parametrize(
    ("policy", "seed", "crosses", "share"),
    [("random", 4, True, False), ("random", 4, True, True), ("evasive", 2, False, True)],
)
def test_a_team_on_time_keeps_every_region_guarantee_on_the_truth(
    policy: str, seed: int, *, crosses: bool, share: bool
) -> None:
    """Every drone's exact belief of its region's game holds the projected truth at the
    instants its observation can be of, every decision is the strategy's with its G pK,
    and the target was seen. Seeded so that the random target crosses the door: each
    drone saw it, and a drone saw it outside its region (no sighting in its game)."""
    flight = fly_team(policy, seed, 200.0, share=share)
    free = hall().grid.free
    period = 1.0 / TEAM_SENSOR.rate_hz
    sightings = []
    for ex, lay, decisions in zip(flight.executors, flight.layouts, flight.decisions, strict=True):
        assert len(decisions) > 30 and not +ex.faults, ex.faults
        k = region_k(ex.strategy)
        for d in decisions[1:]:
            dec = d.decision
            assert dec.node is not None and dec.exact_in_abstract, d
            assert ex.unknown(dec) <= k and d.target_steps == 1 and d.margin > 0, d
            if d.since == d.at:  # a sighting: of its stamp
                sightings.append(lay)
                instants = [round(d.at, 6)]
            else:  # not seen: every detector sample between the arrival and the decision
                instants = [
                    t
                    for t in flight.truth
                    if d.since - 1e-6 <= t <= d.at - TEAM_SENSOR.latency + 1e-6
                    and abs(t / period - round(t / period)) < 1e-6
                ]
            assert instants, d
            for t in instants:
                where = lay.location(free[flight.truth[t]])
                assert where is not None and dec.exact >> where & 1, (d, t, where)
    assert sightings
    if crosses:
        assert all(lay in sightings for lay in flight.layouts)
        assert flight.outside_sightings > 0


def test_peers_sightings_on_time_only_ever_shrink_a_belief() -> None:
    """The same random walk with and without the peers' sightings: the drones fly the same
    (the strategies move on their own evidence), every shared belief is inside the
    unshared one of the same decision, and smaller at some; none contradicted."""
    alone, shared = fly_team("random", 4, 200.0), fly_team("random", 4, 200.0, share=True)
    narrowed = 0
    for a, b, peers in zip(alone.decisions, shared.decisions, shared.shared, strict=True):
        assert [d.decision.waypoint for d in a] == [d.decision.waypoint for d in b]
        for x, y in zip(a, b, strict=True):
            assert y.decision.exact & ~x.decision.exact == 0
            narrowed += y.decision.exact != x.decision.exact
        assert peers.counts["peer_contradicting"] == 0
    assert narrowed > 0


def test_a_peers_sighting_after_the_beliefs_instant_keeps_whoever_could_get_there() -> None:
    """A one-way corridor 0 -> 1 -> 2 (the target may stay): the belief {0, 1, 2} is of
    instant 10, a peer saw the target at 1 at 10.9; a target at 0 at 10 could be at 1 by
    then, so 0 stays, and one at 2 could not, so 2 goes: the reach of a later sighting is
    taken backwards (a game's moves need not reverse)."""
    game = SurveillanceGame(
        name="one-way",
        agent_initial=0,
        target_initial=0,
        agent_moves=((0,), (1,), (2,)),
        target_moves=((0, 1), (1, 2), (2,)),
        visible=(0, 0, 0),
        agent_names=("0", "1", "2"),
        target_names=("0", "1", "2"),
    )
    result = synthesize(game, parse_spec("G p3"))
    assert result.strategy is not None
    ex = Executor(result.strategy)
    for step in range(3):
        assert ex.observe(step, 0, None) is not None
    assert ex.exact == 0b111
    peers = PeerSightings(ex, RegionLayout.of(game), TimeAssumption(1.0, 1, 1.0).target_steps, 1)
    peers.decided(10.0, 10.0)
    peers.sighting(0, 10.9, 1)
    assert ex.exact == 0b011 and peers.counts["peer_narrowed"] == 1
    peers.sighting(0, 11.0, 0)  # at 0 at 11: it was at 0 at 10 (it cannot move left)
    assert ex.exact == 0b001 and peers.counts["peer_narrowed"] == 2


@pytest.mark.parametrize("prepared_before", [True, False])
def test_a_lost_executor_recovers_with_a_belief_the_peers_narrowed(
    *, prepared_before: bool
) -> None:
    """Lost after missed steps, the executor asks for a strategy from its belief; the
    peers' evidence then narrows that belief. The strategy prepared (for the belief
    before, or after, the narrowing) still takes over at the next decision."""
    game = load_game(PAPER5X5)
    result = synthesize(game, parse_spec("G p5"))
    assert result.strategy is not None
    ex = Executor(result.strategy)
    ex.deferred = True
    assert ex.observe(0, game.agent_initial, None) is not None
    lost = ex.observe(6, game.agent_initial, None)  # steps 1-5 missed: lost
    assert lost is not None and lost.node is None and ex.wanted is not None
    before = ex.wanted
    assert ex.exact.bit_count() > 1
    drop = 1 << next(bitset.members(ex.exact))
    assert narrow_to(ex, ex.game.all_targets & ~drop) == "narrowed"
    assert ex.wanted == (before[0], before[1] & ~drop)
    ex.adopt(ex.prepare(*(before if prepared_before else ex.wanted), synthesis=True))
    after = ex.observe(7, lost.waypoint, None)
    assert after is not None and after.recovery == "resolved" and after.node is not None
