"""The team's lockstep protocol (TeamWaypoints over TeamSimulation), in process, with every
order of the drones' waypoints, repeats, stale and illegal ones, and timeouts."""

from __future__ import annotations

import itertools

import pytest

from surveillance_sim.simulator.lockstep import Stepper
from surveillance_sim.simulator.team_simulation import (
    TeamSimulation,
    TeamWaypoints,
    team_simulation,
)
from surveillance_synth.formats.world_file import parse_world
from surveillance_synth.model.team import Drone, drone_moves

WORLD = parse_world(
    "format: surveillance-world/1\nmap: |\n  A......\n  .#.#.#.\n  ......T\n", "w.yaml"
)
STARTS = [0, 6, 14]


def make(ready: bool = True, max_steps: int = 0) -> tuple[TeamWaypoints, TeamSimulation]:
    grid = WORLD.grid
    moves = [drone_moves(grid, Drone(f"d{i}", c)) for i, c in enumerate(STARTS)]
    sim = team_simulation(grid, STARTS, moves, "random", seed=3)
    stepper: Stepper = Stepper(sim, max_steps=max_steps, ready=lambda: ready)
    return TeamWaypoints(stepper, sim), sim


def legal_move(sim: TeamSimulation, drone: int) -> int:
    return sim.moves[drone][sim.drones[drone]][0]


def start(team: TeamWaypoints) -> None:
    team.stepper.start()
    for i in range(3):
        team.offer(i, 0, team.sim.drones[i])
    assert team.stepper.acknowledged and team.stepper.step == 1


@pytest.mark.parametrize("order", list(itertools.permutations(range(3))))
def test_a_step_ends_when_every_drone_answered_in_any_order(order: tuple[int, ...]) -> None:
    team, sim = make()
    start(team)
    wanted = {i: legal_move(sim, i) for i in range(3)}
    for n, i in enumerate(order):
        out = team.offer(i, 1, wanted[i])
        assert out.publish_step == (n == 2)
        assert team.stepper.step == (2 if n == 2 else 1)
    assert [sim.drones[i] for i in range(3)] == [wanted[i] for i in range(3)]


def test_step_zero_needs_every_drone_and_moves_nobody() -> None:
    team, sim = make()
    team.stepper.start()
    team.offer(0, 0, sim.drones[0])
    team.offer(1, 0, sim.drones[1])
    assert not team.stepper.acknowledged
    team.offer(2, 0, sim.drones[2])
    assert team.stepper.acknowledged
    assert sim.drones == [sim.starts[i] for i in range(3)]


def test_step_zero_is_answered_again_while_the_watchers_are_not_there() -> None:
    there = {"now": False}
    grid = WORLD.grid
    moves = [drone_moves(grid, Drone(f"d{i}", c)) for i, c in enumerate(STARTS)]
    sim = team_simulation(grid, STARTS, moves)
    team = TeamWaypoints(Stepper(sim, ready=lambda: there["now"]), sim)
    team.stepper.start()
    for i in range(3):
        team.offer(i, 0, sim.drones[i])
    assert not team.stepper.acknowledged  # not ready: the answers are forgotten
    there["now"] = True
    for i in range(3):
        team.offer(i, 0, sim.drones[i])  # answers a copy shown before ready: shown again
    for i in range(3):
        team.offer(i, 0, sim.drones[i])
    assert team.stepper.acknowledged


def test_repeats_stale_and_illegal_waypoints_are_counted_per_drone() -> None:
    team, sim = make()
    start(team)
    team.offer(0, 1, legal_move(sim, 0))
    team.offer(0, 1, legal_move(sim, 0))
    assert team.repeated == [1, 0, 0]
    stale = team.stepper.counters["stale"]
    team.offer(1, 7, legal_move(sim, 1))
    team.offer(1, 0, sim.drones[1])
    assert team.stepper.counters["stale"] == stale + 2
    before = sim.drones[1]
    out = team.offer(1, 1, sim.drones[2])  # another drone's cell, far away: not a move
    assert out.report and "drone 1's waypoint refused" in out.warning
    assert team.illegal == [0, 1, 0]
    team.offer(2, 1, None)  # not a free cell
    assert team.illegal == [0, 1, 1]
    assert team.stepper.step == 2  # the legal one applied, the others stayed
    assert sim.drones[1] == before
    out = team.stranger(2, "d2")
    assert out.report and out.warning == "d2: waypoint from a stranger refused"
    faults = team.faults(["d0", "d1", "d2"])
    assert faults["stale_waypoints"] == stale + 2 and faults["malformed_waypoints"] == 0
    by_drone = {k: n for k, n in faults.items() if ":" in k and n}
    assert by_drone == {
        "repeated_waypoints:d0": 1,
        "illegal_waypoints:d1": 1,
        "illegal_waypoints:d2": 1,
        "foreign_waypoints:d2": 1,
    }


def test_a_timeout_moves_the_drones_that_answered_and_counts_the_others() -> None:
    team, sim = make()
    start(team)
    wanted = legal_move(sim, 1)
    team.offer(1, 1, wanted)
    out = team.timeout()
    assert out.publish_step and "drones [0, 2]" in out.warning
    assert team.missed == [1, 0, 1]
    assert sim.drones[1] == wanted and team.stepper.step == 2
    out = team.timeout()  # nobody answered step 2
    assert team.missed == [2, 1, 2] and team.stepper.step == 3
    late = team.offer(0, 2, legal_move(sim, 0))
    assert not late.publish_step and team.stepper.counters["stale"] >= 1


def test_the_run_ends_after_max_steps() -> None:
    team, sim = make(max_steps=2)
    start(team)
    for step in (1, 2):
        for i in range(3):
            team.offer(i, step, legal_move(sim, i))
    assert team.stepper.done
    out = team.offer(0, 3, legal_move(sim, 0))
    assert not out.publish_step


def test_the_evasive_target_hides_from_every_drone() -> None:
    grid = WORLD.grid
    moves = [drone_moves(grid, Drone(f"d{i}", c)) for i, c in enumerate(STARTS)]
    sim = team_simulation(grid, STARTS, moves, "evasive", seed=1)
    hid = 0
    for _ in range(40):
        options = sim.game.target_moves[sim.target]
        hidden = [t for t in options if not any(sim.game.vis(d, t) for d in sim.drones)]
        record = sim.advance()
        if hidden:
            assert record.target in hidden and record.team_seen is None
            hid += 1
        sim.apply(tuple(legal_move(sim, i) for i in range(3)))
    assert hid > 0
