"""The executor on time against the continuous simulator, in process (no ROS).

The drone flies, the target walks, the detector speaks only when it sees the target,
with latency; the executor makes its steps from arrivals and silences
(:mod:`surveillance_synth.runtime.timed_steps`). Checked at every decision: the exact
belief holds the true target at the instants the observation can be of, the
specification's ``G`` holds, and, when the drone is too slow for the game's time
assumption, the step is counted, the belief is widened and the decision claims nothing.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from surveillance_msgs_py.grid import GridGeometry, MessageError
from surveillance_sim.simulator.continuous import ContinuousRun, Flight, OneDrone, Sensor
from surveillance_sim.simulator.simulated_game import make_policy
from surveillance_synth.formats.world_file import World, load_world
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize
from surveillance_synth.runtime.execution import Executor
from surveillance_synth.runtime.timed_steps import (
    CellTracker,
    TimeAssumption,
    TimedDecision,
    TimedSteps,
    time_needs,
)
from surveillance_synth.solve.strategy import Strategy

WORLDS = Path(__file__).resolve().parents[2] / "surveillance_synth/surveillance_synth/worlds"
TICK = 0.02
#: The detector of every run here: 10 Hz, 50 ms from sample to message.
SENSOR = Sensor(rate_hz=10.0, latency=0.05)


@functools.cache
def world(name: str) -> World:
    """A packaged world, its target allowed to stay (as on time it may: :func:`time_needs`)."""
    w = load_world(WORLDS / name)
    w.grid = dataclasses.replace(w.grid, target_may_stay=True)
    assert not time_needs(w.to_game())
    return w


@functools.cache
def strategy(name: str, spec: str, partition: str | None = None) -> Strategy:
    w = world(name)
    game = w.to_game()
    result = synthesize(game, parse_spec(spec), w.partitions[partition] if partition else None)
    assert result.strategy is not None
    return result.strategy


@dataclass
class Flown:
    """A closed-loop run: the decisions, the truth at every tick, the executor."""

    decisions: list[TimedDecision] = field(default_factory=list)
    truth: dict[float, int] = field(default_factory=dict)
    executor: Executor | None = None
    visited: set[int] = field(default_factory=set)


def fly(
    name: str,
    plan: Strategy,
    policy: str,
    seed: int,
    *,
    seconds: float = 120.0,
    drone_speed: float = 2.0,
    target_speed_mps: float = 0.2,
    sensor: Sensor = SENSOR,
    timeout: float = 0.3,
    start_after: float = 0.0,
) -> Flown:
    """Run ``plan`` on the continuous simulator of world ``name`` for ``seconds``.

    ``start_after``: the executor hears nothing before then (it joins a run under way,
    not knowing where the target is).
    """
    w = world(name)
    game = w.to_game()
    cells = game.grid_cells()
    location = {c: i for i, c in enumerate(cells)}
    g = GridGeometry(w.grid.rows, w.grid.cols, 1.0)

    def locate(x: float, y: float) -> int | None:
        try:
            return location.get(g.cell_at(x, y))
        except MessageError:
            return None

    def centre(loc: int) -> tuple[float, float]:
        return g.centre(cells[loc])

    neighbours = [[location[n] for n in w.grid.neighbours(c)] for c in cells]
    coords = [divmod(c, w.grid.cols) for c in cells]
    run = ContinuousRun(
        game,
        OneDrone(make_policy(policy, game, seed, coords, goal=[0])),
        centre=centre,
        locate=locate,
        neighbours=neighbours,
        cell_size=1.0,
        target_speed_mps=target_speed_mps,
        flight=Flight(max_speed=drone_speed, max_accel=2.0),
        sensor=sensor,
        seed=seed,
    )
    ex = Executor(plan)
    ex.deferred = True
    steps = TimedSteps(
        ex,
        TimeAssumption(1.0, w.grid.target_speed, target_speed_mps),
        timeout,
        start_known=start_after == 0,
    )
    tracker = CellTracker(locate, centre, 0.25)
    out = Flown(executor=ex)
    out.truth[0.0] = run.target_at
    while run.time < seconds:
        sample = run.advance(TICK)
        out.truth[round(run.time, 6)] = run.target_at
        if run.time < start_after:
            continue
        made: list[TimedDecision] = []
        for _, t, x, y, _ in sample.poses:
            here = tracker.update(x, y)
            if here is not None:
                out.visited.add(here)
            made += steps.pose(t, here)
        for _, stamp, x, y in sample.sightings:
            seen = locate(x, y)
            assert seen is not None
            made += steps.detection(stamp, seen)
        made += steps.tick(run.time)
        for d in made:
            run.set_goal(*centre(d.decision.waypoint))
            if ex.wanted is not None:  # the node runs these in threads; here in line
                ex.adopt(ex.prepare(*ex.wanted))
                ex.adopt(ex.prepare(*ex.wanted, synthesis=True))
        out.decisions += made
    return out


def truth_in_belief(flown: Flown, sensor: Sensor = SENSOR) -> None:
    """Every decision's exact belief holds the target at the instants it can be of.

    A sighting is of its stamp; a "not seen" of every detector sample between the
    arrival and the decision whose word would have come by then (the target hid at each).
    """
    ex = flown.executor
    assert ex is not None
    for d in flown.decisions[1:]:
        dec = d.decision
        if d.since == d.at:
            assert dec.exact >> flown.truth[round(d.at, 6)] & 1, d
            continue
        period = 1.0 / sensor.rate_hz
        samples = [
            loc
            for t, loc in flown.truth.items()
            if d.since - 1e-6 <= t <= d.at - sensor.latency + 1e-6
            and abs(t / period - round(t / period)) < 1e-6
        ]
        assert samples, d
        for loc in samples:
            assert not ex.game.vis(dec.agent, loc), d  # the detector would have said so
            assert dec.exact >> loc & 1, d


@pytest.mark.parametrize("policy", ["random", "evasive", "goal"])
def test_g_p5_holds_on_time_against_every_policy(policy: str) -> None:
    p5 = strategy("paper5x5.yaml", "G p5")
    flown = fly("paper5x5.yaml", p5, policy, seed=3)
    ex = flown.executor
    assert ex is not None
    assert len(flown.decisions) > 40
    assert not +ex.faults, ex.faults
    for d in flown.decisions:
        assert d.decision.node is not None and d.decision.exact_in_abstract
        assert ex.unknown(d.decision) <= 5
        assert d.target_steps == 1 and d.margin > 0
    truth_in_belief(flown)


def test_a_game_whose_target_must_move_is_not_run_on_time() -> None:
    assert "may_stay" in time_needs(load_world(WORLDS / "paper5x5.yaml").to_game())


def test_case1_visits_its_goal_and_finds_the_target_again_and_again_on_time() -> None:
    plan = strategy("case1.yaml", "GF p1 & GF goal", "p7")
    flown = fly("case1.yaml", plan, "goal", seed=1, seconds=240.0, drone_speed=3.0)
    ex = flown.executor
    assert ex is not None
    assert not +ex.faults, ex.faults
    goal = ex.game.agent_labels["goal"]
    visits = [d for d in flown.decisions if d.decision.waypoint in goal]
    sightings = [d for d in flown.decisions if d.since == d.at]
    assert len(visits) >= 3 and len(sightings) >= 3
    assert all(
        d.decision.node is not None and d.decision.exact_in_abstract for d in flown.decisions
    )
    truth_in_belief(flown)


def test_a_drone_too_slow_for_the_game_widens_its_belief_and_claims_nothing() -> None:
    p5 = strategy("paper5x5.yaml", "G p5")
    # 1 m cells, a target of 0.5 m/s: a step may take 2 s; the drone needs about 4 s
    flown = fly("paper5x5.yaml", p5, "random", seed=2, drone_speed=0.3, target_speed_mps=0.5)
    ex = flown.executor
    assert ex is not None
    slow = [d for d in flown.decisions if "step_too_slow" in d.decision.faults]
    assert slow and ex.faults["step_too_slow"] == len(slow)
    for d in slow:
        assert d.target_steps > 1 and d.margin < 0
        assert d.allowed >= d.assumed
        assert d.decision.node is None or d.decision.resynced
    assert any(d.allowed > d.assumed for d in slow)
    truth_in_belief(flown)


@pytest.mark.parametrize("policy", ["random", "evasive"])
def test_an_executor_joining_late_searches_and_gets_back_on_its_strategy(policy: str) -> None:
    p5 = strategy("paper5x5.yaml", "G p5")
    flown = fly("paper5x5.yaml", p5, policy, seed=4, seconds=150.0, start_after=30.0)
    decisions = [d.decision for d in flown.decisions]
    assert decisions[0].node is None and decisions[0].exact.bit_count() > 1  # anywhere
    back = next(i for i, d in enumerate(decisions) if d.node is not None)
    for d in decisions[:back]:
        assert d.recovery in ("search", "safe", "unsafe")
        assert d.waypoint != d.agent  # a search never holds in place
    first_sighting = next(
        i for i, d in enumerate(flown.decisions) if d.since == d.at and d.decision.step
    )
    assert back <= first_sighting + 3
    searched = {d.agent for d in decisions[:back]}
    assert len(searched) >= min(back, 3)  # it goes to new places
    on_plan = decisions[back:]
    assert len(on_plan) > 30
    assert all(d.node is not None and d.exact_in_abstract for d in on_plan)
    truth_in_belief(flown)
