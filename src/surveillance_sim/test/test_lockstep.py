"""The simulator's stepping protocol (lockstep.Stepper) in process, every event order."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from surveillance_sim.simulator.lockstep import Outcome, Stepper, subscribers_waiting
from surveillance_sim.simulator.simulated_game import Simulation, make_policy
from surveillance_synth.formats.world_file import load_world

WORLDS = Path(__file__).resolve().parents[2] / "surveillance_synth/surveillance_synth/worlds"
WORLD = load_world(WORLDS / "paper5x5.yaml")
GAME = WORLD.to_game()
COORDS = [divmod(c, WORLD.grid.cols) for c in GAME.grid_cells()]


def stepper(mode: str = "lockstep", max_steps: int = 0, ready: bool = True) -> Stepper:
    """A stepper that has published step 0, as the node's start does."""
    sim = Simulation(GAME, make_policy("random", GAME, 0, COORDS))
    s = Stepper(sim, mode=mode, max_steps=max_steps, ready=lambda: ready)
    assert s.start().publish_step and s.step == 0
    return s


def legal(s: Stepper) -> int:
    return GAME.agent_moves[s.sim.agent][0]


def test_lockstep_steps_on_each_waypoint_and_step_0_waits_for_its_answer() -> None:
    s = stepper()
    assert s.tick().publish_step and s.step == 0  # step 0 repeated until acknowledged
    assert s.waypoint_for(0, None).publish_step and s.step == 1 and s.acknowledged
    for k in range(1, 6):
        target = legal(s)
        out = s.waypoint_for(k, target)
        assert out.publish_step and s.step == k + 1 and s.sim.agent == target
    assert s.counters == dict.fromkeys(s.counters, 0)


def test_step_0_is_held_until_the_run_is_ready() -> None:
    s = stepper(ready=False)
    assert not s.waypoint_for(0, None).publish_step and s.step == 0
    assert not s.acknowledged


def test_an_answer_to_a_step_0_published_before_the_run_was_ready_gets_step_0_again() -> None:
    """A recorder matched between two copies of step 0 would miss step 0 if the answer to
    the earlier copy started the run: the simulator shows step 0 once more first."""
    there = {"now": False}
    sim = Simulation(GAME, make_policy("random", GAME, 0, COORDS))
    s = Stepper(sim, ready=lambda: there["now"])
    assert s.start().publish_step and not s.shown_ready
    assert s.waypoint_for(0, None) == Outcome()  # not ready: held, nothing published
    there["now"] = True  # everyone is there, but the copy they answered was published before
    out = s.waypoint_for(0, None)
    assert out.publish_step and s.step == 0 and not s.acknowledged and s.shown_ready
    out = s.waypoint_for(0, None)  # the answer to the copy everyone heard
    assert out.publish_step and s.step == 1 and s.acknowledged
    assert s.counters == dict.fromkeys(s.counters, 0)


def test_a_timeout_copy_of_step_0_published_while_ready_may_start_the_run() -> None:
    there = {"now": False}
    sim = Simulation(GAME, make_policy("random", GAME, 0, COORDS))
    s = Stepper(sim, ready=lambda: there["now"])
    s.start()
    there["now"] = True
    assert s.tick().publish_step and s.shown_ready and s.step == 0
    assert s.waypoint_for(0, None).publish_step and s.step == 1
    there["now"] = False  # readiness matters for step 0 only
    assert s.waypoint_for(1, legal(s)).publish_step and s.step == 2


def test_a_reset_shows_step_0_again_and_waits_for_readiness() -> None:
    there = {"now": True}
    sim = Simulation(GAME, make_policy("random", GAME, 0, COORDS))
    s = Stepper(sim, ready=lambda: there["now"])
    s.start()
    s.waypoint_for(0, None)
    there["now"] = False
    assert s.reset().publish_step and not s.shown_ready and s.step == 0
    there["now"] = True
    assert s.waypoint_for(0, None).publish_step and s.step == 0  # step 0 shown again
    assert s.waypoint_for(0, None).publish_step and s.step == 1


@pytest.mark.parametrize(
    ("wanted", "listed", "matched", "waiting"),
    [
        ({"rec"}, [], 0, "no subscription from rec"),  # not in the graph yet
        ({"rec"}, [("rec", True)], 0, "0 of 1 subscriptions matched"),  # not matched yet
        ({"rec"}, [("rec", True)], 1, ""),
        ({"rec"}, [("rec", True), ("probe", True)], 1, "1 of 2 subscriptions matched"),
        ({"rec"}, [("rec", True), ("probe", True)], 2, ""),
        ({"rec"}, [("rec", True), ("rviz", False)], 1, ""),  # never matches: not waited for
        ({"rec"}, [("rec", False)], 1, "no subscription from rec"),  # its QoS cannot match
        ({"rec", "probe"}, [("rec", True)], 3, "no subscription from probe"),
        ({"rec", "probe"}, [("rec", True), ("probe", True), ("probe", True)], 2, "2 of 3"),
        ({"rec", "probe"}, [("rec", True), ("probe", True), ("probe", True)], 3, ""),
        ({"b", "a"}, [("_NODE_NAME_UNKNOWN_", True)], 1, "no subscription from a, b"),
    ],
)
def test_subscribers_are_waited_for_until_the_wanted_nodes_are_listed_and_all_matched(
    wanted: set[str], listed: list[tuple[str, bool]], matched: int, waiting: str
) -> None:
    said = subscribers_waiting(wanted, listed, matched)
    assert said.startswith(waiting) and bool(said) == bool(waiting)


def test_stale_illegal_foreign_and_timeouts_are_counted() -> None:
    s = stepper()
    s.waypoint_for(0, None)
    assert s.waypoint_for(0, None).warning and s.counters["stale"] == 1  # step 0 again
    assert s.waypoint_for(7, legal(s)).warning and s.counters["stale"] == 2  # another step
    out = s.waypoint_for(1, legal(s), foreign=True)
    assert out.report and s.counters["foreign"] == 1 and s.step == 1  # refused, no step
    far = next(a for a in range(GAME.n_agent) if a not in GAME.agent_moves[s.sim.agent])
    at = s.sim.agent
    out = s.waypoint_for(1, far)
    assert out.report and s.counters["illegal"] == 1 and s.step == 2 and s.sim.agent == at
    out = s.waypoint_for(2, None)  # an obstacle cell
    assert s.counters["illegal"] == 2 and s.sim.agent == at
    out = s.tick()  # no waypoint for step 3: the agent stays
    assert "no waypoint for step 3" in out.warning and s.step == 4
    assert s.sim.agent == at
    s.tick()
    assert s.counters["missed"] == 2
    s.malformed("header.frame_id: expected 'map'")
    assert s.faults() == {
        "illegal_waypoints": 2,
        "missed_waypoints": 2,
        "stale_waypoints": 2,
        "malformed_waypoints": 1,
        "foreign_waypoints": 1,
    }


def test_the_run_ends_after_max_steps_and_a_reset_starts_it_again() -> None:
    s = stepper(max_steps=3)
    s.waypoint_for(0, None)
    s.waypoint_for(1, legal(s))
    s.waypoint_for(2, legal(s))
    out = s.waypoint_for(3, legal(s))
    assert out.finished and s.done and s.step == 3
    assert not s.tick().publish_step and s.waypoint_for(3, legal(s)).warning
    out = s.reset()
    assert out.publish_step and s.step == 0 and not s.done and s.counters["resets"] == 1


def test_rate_mode_steps_on_the_timer_with_the_waypoint_heard() -> None:
    s = stepper(mode="rate")
    assert s.tick().publish_step and s.step == 0  # step 0 again: nobody has answered it
    assert not s.waypoint_for(0, legal(s)).publish_step and s.step == 0
    assert s.tick().publish_step and s.step == 1  # acknowledged: the run goes at its rate
    target = legal(s)
    assert not s.waypoint_for(1, target).publish_step and s.step == 1
    s.tick()
    assert s.step == 2 and s.sim.agent == target
    s.tick()
    assert s.counters["missed"] == 1


def test_a_bad_mode_is_refused() -> None:
    with pytest.raises(ValueError, match="mode"):
        stepper(mode="teleport")


EVENTS = st.lists(
    st.one_of(
        st.tuples(st.just("waypoint"), st.integers(-1, 3), st.booleans(), st.booleans()),
        st.tuples(st.just("tick"), st.just(0), st.just(False), st.just(False)),
        st.tuples(st.just("reset"), st.just(0), st.just(False), st.just(False)),
        st.tuples(st.just("ready"), st.just(0), st.booleans(), st.just(False)),
    ),
    max_size=80,
)


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(events=EVENTS, mode=st.sampled_from(["lockstep", "rate"]), max_steps=st.integers(0, 12))
def test_any_order_of_events_keeps_the_protocol(
    events: list[tuple[str, int, bool, bool]], mode: str, max_steps: int
) -> None:
    """Waypoints for the current step (offset 0) or others, legal or not, foreign or not,
    timer ticks and resets in any order: a step moves by at most one per event, only the
    followed executor's legal waypoints move the agent, and the counts add up: each
    counter counts the events of its kind (an event at most one), and every decision
    on a step (lockstep: its waypoint or a timeout at step k >= 1; rate: a tick) ends
    that step once, with a step taken or the run finished; the missed steps are the
    timeouts that took a step (lockstep), the steps taken without an answer (rate).
    Readiness comes and goes: in lockstep a run starts only on an answer while ready,
    to a step 0 published while ready."""
    there = {"now": False}
    sim = Simulation(GAME, make_policy("random", GAME, 0, COORDS))
    s = Stepper(sim, mode=mode, max_steps=max_steps, ready=lambda: there["now"])
    shown_ready = there["now"] if s.start().publish_step else False  # the model's own record
    tally = dict.fromkeys(s.counters, 0)  # what the counters should say
    decisions = taken = finished = 0
    answered = False  # whether the current step (rate mode) has had a waypoint for it
    for kind, offset, legal_move, foreign in events:
        step, at, done = s.step, s.sim.agent, s.done
        counts = dict(s.counters)
        if kind == "ready":
            there["now"] = legal_move
            continue
        if kind == "tick":
            acknowledged = s.acknowledged
            out = s.tick()
            decisions += not done and (step > 0 or (mode == "rate" and acknowledged))
        elif kind == "reset":
            out = s.reset()
            tally["resets"] += 1
            assert s.step == 0 and s.sim.agent == GAME.agent_initial
            shown_ready = there["now"]
            answered = False
            continue
        else:
            moves = GAME.agent_moves[at]
            where = (
                moves[-1] if legal_move else next(a for a in range(GAME.n_agent) if a not in moves)
            )
            wanted = max(0, step + offset)
            stale = wanted != step or done or (step == 0 and s.acknowledged)
            out = s.waypoint_for(wanted, where, foreign=foreign)
            if foreign:
                tally["foreign"] += 1
                assert s.step == step and s.counters == {**counts, "foreign": counts["foreign"] + 1}
                continue
            tally["stale"] += stale
            if not stale and step > 0:
                tally["illegal"] += not legal_move
                decisions += mode == "lockstep"
                answered = True
        if mode == "lockstep" and step == 0 and s.step == 1:
            assert kind == "waypoint" and there["now"] and shown_ready
        if mode == "rate" and step == 0 and s.step == 1:
            assert kind == "tick" and s.acknowledged  # a rate run starts once answered
        if out.publish_step and s.step == 0:
            shown_ready = there["now"]
        assert s.step in (step, step + 1)
        if max_steps:
            assert s.step <= max_steps
        if s.sim.agent != at:
            assert s.sim.agent in GAME.agent_moves[at]  # only ever a legal move
        assert all(s.counters[k] >= counts[k] for k in counts)
        assert sum(s.counters.values()) - sum(counts.values()) <= 1
        if s.step == step + 1 and (step > 0 or mode == "rate"):
            taken += 1
            if mode == "lockstep":
                tally["missed"] += kind == "tick"
            else:
                tally["missed"] += step > 0 and not answered
        if s.step != step:
            answered = False
        finished += out.finished
    assert s.counters == tally
    assert decisions == taken + finished
