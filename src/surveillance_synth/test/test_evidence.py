"""The executor's step pairing (evidence.py), in process, with every ordering of messages.

A genuine run is generated first: a target walking at random on the paper's 5x5 game,
an agent that goes where the executor sends it. Its messages are then delivered in
orders a network or an attacker can produce: each step's pose and detection either way
round, repeats, stale pairs, forged pairs from the future, gaps, restarts.
"""

from __future__ import annotations

import functools
import random
from dataclasses import dataclass

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from surveillance_synth.model.game import SurveillanceGame, load_game
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize
from surveillance_synth.runtime.evidence import EARLY, Answer, StepPairing
from surveillance_synth.runtime.execution import Executor
from surveillance_synth.solve.strategy import Strategy
from synth_testlib import PAPER5X5

GAME: SurveillanceGame = load_game(PAPER5X5)


@functools.cache
def strategy() -> Strategy:
    result = synthesize(GAME, parse_spec("G p5"))
    assert result.strategy is not None
    return result.strategy


@dataclass
class Run:
    """A genuine run: per step the pose, the detection, and the executor's decision."""

    poses: list[int]
    seen: list[int | None]
    waypoints: list[int]
    nodes: list[int | None]
    exact: list[int]


def executor() -> Executor:
    """An executor for the tests of pairing: recovery by search only (no synthesis)."""
    ex = Executor(strategy())
    ex.way_back.seconds = 0.0
    return ex


def genuine_run(steps: int, seed: int) -> Run:
    rng = random.Random(seed)
    ex = Executor(strategy())
    agent, target = GAME.agent_initial, GAME.target_initial
    run = Run([], [], [], [], [])
    for k in range(steps):
        if k > 0:
            target = rng.choice(GAME.target_moves[target])
        seen = target if GAME.vis(agent, target) else None
        d = ex.observe(k, agent, seen)
        assert d is not None
        run.poses.append(agent)
        run.seen.append(seen)
        run.waypoints.append(d.waypoint)
        run.nodes.append(d.node)
        run.exact.append(d.exact)
        agent = d.waypoint
    assert sum(ex.faults.values()) == 0
    return run


def decided(answers: list[Answer]) -> dict[int, int]:
    """The last waypoint answered per step (fresh answers only)."""
    out: dict[int, int] = {}
    for a in answers:
        if not a.again:
            out[a.decision.step] = a.decision.waypoint
    return out


def test_in_order_messages_give_the_executors_own_decisions() -> None:
    run = genuine_run(40, 1)
    pairing = StepPairing(executor())
    answers = []
    for k in range(40):
        answers += pairing.pose(k, run.poses[k])
        assert answers == [] or answers[-1].decision.step < k  # one message is not a pair
        answers += pairing.detection(k, run.seen[k])
        assert answers[-1].decision.step == k
        assert answers[-1].decision.node == run.nodes[k]
        assert answers[-1].decision.exact == run.exact[k]
    assert [a.decision.step for a in answers] == list(range(40))
    assert decided(answers) == dict(enumerate(run.waypoints))
    assert sum(pairing.counts.values()) == 0


@settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    seed=st.integers(0, 10_000),
    flips=st.lists(st.booleans(), min_size=30, max_size=30),
    repeats=st.lists(st.tuples(st.integers(0, 29), st.booleans()), max_size=20),
    stale=st.lists(st.tuples(st.integers(1, 29), st.integers(0, 21)), max_size=10),
)
def test_pair_order_repeats_and_stale_pairs_change_nothing(
    seed: int,
    flips: list[bool],
    repeats: list[tuple[int, bool]],
    stale: list[tuple[int, int]],
) -> None:
    """Each step's two messages either way round, identical repeats of earlier messages and
    stale pairs that do not continue the run: the same decisions, each step once."""
    run = genuine_run(30, seed)
    pairing = StepPairing(executor())
    answers: list[Answer] = []
    extra = sorted(repeats)
    junk = sorted(stale)
    for k in range(30):
        msgs = [("pose", run.poses[k]), ("det", run.seen[k])]
        for kind, value in msgs[::-1] if flips[k] else msgs:
            answers += pairing.pose(k, value) if kind == "pose" else pairing.detection(k, value)  # type: ignore[arg-type]
        for j, pose in [r for r in extra if r[0] <= k]:
            answers += pairing.pose(j, run.poses[j]) if pose else pairing.detection(j, run.seen[j])
        extra = [r for r in extra if r[0] > k]
        for j, where in [r for r in junk if r[0] < k]:
            if where not in (run.waypoints[j - 1], run.poses[j - 1]):
                # not where the agent was sent, nor where it was: not the run
                answers += pairing.pose(j, where)
                answers += pairing.detection(j, None)
        junk = [r for r in junk if r[0] >= k]
    fresh = [a.decision.step for a in answers if not a.again]
    assert fresh == list(range(30))
    assert decided(answers) == dict(enumerate(run.waypoints))
    assert pairing.counts["rolled_back"] == 0 and pairing.counts["jumps"] == 0


@settings(max_examples=100, deadline=None, derandomize=True, database=None)
@given(
    seed=st.integers(0, 10_000),
    at=st.integers(1, 25),
    ahead=st.integers(2, 99),
    target=st.integers(0, 21),
)
def test_a_forged_pair_from_the_future_does_not_take_the_run(
    seed: int, at: int, ahead: int, target: int
) -> None:
    """A pose and detection stamped ``ahead`` steps on, the pose where the agent was just
    sent (so the executor takes it): the next genuine pair rolls it back, and every genuine
    step after it is answered as in the run without the forgery."""
    run = genuine_run(30, seed)
    pairing = StepPairing(executor())
    answers: list[Answer] = []
    for k in range(30):
        if k == at:
            forged = pairing.pose(at - 1 + ahead, run.waypoints[at - 1])
            forged += pairing.detection(
                at - 1 + ahead, target if GAME.vis(run.waypoints[at - 1], target) else None
            )
            answers += forged
        answers += pairing.pose(k, run.poses[k])
        answers += pairing.detection(k, run.seen[k])
        latest = {a.decision.step: a.decision for a in answers}
        assert latest[k].waypoint == run.waypoints[k], (k, pairing.counts)
        assert latest[k].node == run.nodes[k]
        assert pairing.last_step == k
    assert {k: w for k, w in decided(answers).items() if k < 30} == dict(enumerate(run.waypoints))
    if ahead > EARLY:  # long before its step: never decided, so nothing to roll back
        assert pairing.counts["jumps"] == 0 and pairing.counts["rolled_back"] == 0
    else:  # taken (the agent was where it was sent), then rolled back
        assert pairing.counts["jumps"] >= 1 and pairing.counts["rolled_back"] >= 1


def test_the_finding_a_pair_90_steps_ahead_then_90_genuine_steps() -> None:
    run = genuine_run(100, 7)
    pairing = StepPairing(executor(), max_gap=100)
    for k in range(5):
        pairing.pose(k, run.poses[k])
        pairing.detection(k, run.seen[k])
    pairing.pose(95, run.waypoints[4])
    pairing.detection(95, None)
    answered = []
    for k in range(5, 100):
        answered += pairing.pose(k, run.poses[k]) + pairing.detection(k, run.seen[k])
    assert decided(answered) == {k: run.waypoints[k] for k in range(5, 100)}
    # the forged step 95 came long before its step: held, never decided, and replaced by
    # the genuine messages of step 95 when they came
    assert pairing.counts["jumps"] == 0 and pairing.counts["stale_step"] == 0


def test_a_pair_ahead_waits_for_the_next_unless_the_agent_is_where_it_was_sent() -> None:
    run = genuine_run(12, 3)
    pairing = StepPairing(executor())
    for k in range(4):
        pairing.pose(k, run.poses[k])
        pairing.detection(k, run.seen[k])
    # step 4 is lost; step 5's pose is not where the agent was sent after step 3
    elsewhere = next(a for a in range(GAME.n_agent) if a != run.waypoints[3])
    assert pairing.pose(5, elsewhere) + pairing.detection(5, None) == []
    assert pairing.waiting == 1
    got = pairing.pose(6, elsewhere) + pairing.detection(6, None)
    assert [a.decision.step for a in got] == [5, 6]
    assert pairing.counts["jumps"] == 1
    assert pairing.executor.faults["missed_steps"] == 1
    # a gap whose pose is where the agent was sent is taken at once
    sent = got[-1].decision.waypoint
    got = pairing.pose(9, sent) + pairing.detection(9, None)
    assert [a.decision.step for a in got] == [9]


def test_a_forged_pair_held_ahead_gives_way_to_the_genuine_one() -> None:
    """Forged early for step 10 (the pose not where the agent will be sent): held, then
    the genuine messages of step 10 replace it when they come."""
    run = genuine_run(14, 4)
    pairing = StepPairing(executor())
    pairing.pose(0, run.poses[0])
    pairing.detection(0, run.seen[0])
    wrong = next(a for a in range(GAME.n_agent) if a not in (run.poses[10], run.waypoints[0]))
    assert pairing.pose(10, wrong) + pairing.detection(10, None) == []
    answers = []
    for k in range(1, 14):
        answers += pairing.pose(k, run.poses[k]) + pairing.detection(k, run.seen[k])
    assert decided(answers) == {k: run.waypoints[k] for k in range(1, 14)}
    assert pairing.counts["jumps"] == 0


def test_step_0_repeats_are_answered_again_and_are_not_errors() -> None:
    run = genuine_run(3, 0)
    pairing = StepPairing(executor())
    first = pairing.pose(0, run.poses[0]) + pairing.detection(0, run.seen[0])
    assert len(first) == 1
    for _ in range(3):  # the simulator repeats step 0 until it hears the answer
        again = pairing.pose(0, run.poses[0])
        assert len(again) == 1 and again[0].again and again[0].decision is first[0].decision
        assert pairing.detection(0, run.seen[0]) == []
    assert set(pairing.counts) == {"repeated_pose", "repeated_detection"}


def test_a_complete_step_0_after_later_steps_starts_a_new_run() -> None:
    run = genuine_run(8, 2)
    pairing = StepPairing(executor())
    for k in range(8):
        pairing.pose(k, run.poses[k])
        pairing.detection(k, run.seen[k])
    assert pairing.pose(0, run.poses[0]) == []  # one message does not restart the run
    assert pairing.last_step == 7
    got = pairing.detection(0, run.seen[0])
    assert [a.decision.step for a in got] == [0] and pairing.counts["new_runs"] == 1
    assert got[0].decision.node == run.nodes[0]


def test_while_another_source_publishes_no_new_run_starts() -> None:
    """A second simulator's step 0 does not take the executor away from its run."""
    run = genuine_run(10, 2)
    pairing = StepPairing(executor())
    for k in range(8):
        pairing.pose(k, run.poses[k])
        pairing.detection(k, run.seen[k])
    pairing.guarded = True
    for _ in range(3):  # the impostor repeats its step 0
        assert pairing.pose(0, run.poses[0]) + pairing.detection(0, run.seen[0]) == []
    assert pairing.last_step == 7 and pairing.counts["refused_new_run"] == 3
    got = pairing.pose(8, run.poses[8]) + pairing.detection(8, run.seen[8])
    assert [a.decision.step for a in got] == [8] and got[0].decision.waypoint == run.waypoints[8]


def test_joining_a_run_under_way_and_conflicting_messages() -> None:
    run = genuine_run(10, 5)
    pairing = StepPairing(executor())
    got = pairing.pose(6, run.poses[6]) + pairing.detection(6, run.seen[6])
    assert [a.decision.step for a in got] == [6]  # a restarted executor joins at once
    # two different poses for step 7: the later one counts
    assert pairing.pose(7, (run.poses[7] + 1) % GAME.n_agent) == []
    assert pairing.pose(7, run.poses[7]) == []
    assert pairing.counts["conflicting_pose"] == 1
    got = pairing.detection(7, run.seen[7])
    assert [a.decision.step for a in got] == [7]
    assert got[0].decision.agent == run.poses[7]


@pytest.mark.parametrize("step", [-1, -(10**9)])
def test_negative_and_implausible_steps_are_counted(step: int) -> None:
    pairing = StepPairing(executor(), max_gap=10)
    assert pairing.pose(step, 0) == []
    pairing.pose(0, GAME.agent_initial)
    pairing.detection(0, None)
    assert pairing.pose(11, 0) == [] and pairing.counts["implausible_step"] == 1
    assert pairing.counts["negative_step"] == 1
