"""The simulator's stepping protocol (lockstep.Stepper) in process, every event order."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from surveillance_sim.lockstep import Stepper
from surveillance_sim.simulation import Simulation, make_policy
from surveillance_synth.world import load_world

WORLDS = Path(__file__).resolve().parents[2] / "surveillance_synth/surveillance_synth/worlds"
WORLD = load_world(WORLDS / "paper5x5.yaml")
GAME = WORLD.to_game()
COORDS = [divmod(c, WORLD.grid.cols) for c in GAME.grid_cells()]


def stepper(mode: str = "lockstep", max_steps: int = 0, ready: bool = True) -> Stepper:
    sim = Simulation(GAME, make_policy("random", GAME, 0, COORDS))
    return Stepper(sim, mode=mode, max_steps=max_steps, ready=lambda: ready)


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
    assert s.tick().publish_step and s.step == 1  # rate mode does not wait for step 0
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
    ),
    max_size=80,
)


@settings(max_examples=200, deadline=None)
@given(events=EVENTS, mode=st.sampled_from(["lockstep", "rate"]), max_steps=st.integers(0, 12))
def test_any_order_of_events_keeps_the_protocol(
    events: list[tuple[str, int, bool, bool]], mode: str, max_steps: int
) -> None:
    """Waypoints for the current step (offset 0) or others, legal or not, foreign or not,
    timer ticks and resets in any order: a step moves by at most one per event, only the
    followed executor's legal waypoints move the agent, and the counts add up."""
    s = stepper(mode=mode, max_steps=max_steps)
    for kind, offset, legal_move, foreign in events:
        step, at = s.step, s.sim.agent
        counts = dict(s.counters)
        if kind == "tick":
            s.tick()
        elif kind == "reset":
            s.reset()
            assert s.step == 0 and s.sim.agent == GAME.agent_initial
            continue
        else:
            moves = GAME.agent_moves[at]
            where = (
                moves[-1] if legal_move else next(a for a in range(GAME.n_agent) if a not in moves)
            )
            s.waypoint_for(max(0, step + offset), where, foreign=foreign)
            if foreign:
                assert s.step == step and s.counters["foreign"] == counts["foreign"] + 1
                continue
        assert s.step in (step, step + 1)
        if max_steps:
            assert s.step <= max_steps
        if s.sim.agent != at:
            assert s.sim.agent in GAME.agent_moves[at]  # only ever a legal move
        assert sum(s.counters.values()) >= sum(counts.values())
