"""The simulator's continuous mode in process (no ROS): what a tick produces, setpoints
accepted and refused, the status, the end at ``duration``, and the fault counts."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from surveillance_msgs_py.exit_status import fault_line
from surveillance_msgs_py.grid import GridGeometry, MessageError
from surveillance_sim.simulator.continuous import ContinuousRun, OneDrone, RunPolicy
from surveillance_sim.simulator.continuous_mode import STATUS_RATE_HZ, ContinuousMode, Drone
from surveillance_sim.simulator.simulated_game import make_policy
from surveillance_sim.simulator.team_simulation import TeamTarget
from surveillance_synth.formats.world_file import World, load_world

WORLDS = Path(__file__).resolve().parents[2] / "surveillance_synth/surveillance_synth/worlds"
RATE_HZ = 50.0
#: The map cell of each location of the paper's 5x5 world.
CELLS = load_world(WORLDS / "paper5x5.yaml").to_game().grid_cells()


def mode(
    drones: list[Drone], *, duration: float = 0.0, team: bool = False
) -> tuple[ContinuousMode, World, GridGeometry]:
    """The continuous mode of the paper's 5x5 world, ticking ``1 / RATE_HZ`` s."""
    w = load_world(WORLDS / "paper5x5.yaml")
    game = w.to_game()
    cells = game.grid_cells()
    location = {c: i for i, c in enumerate(cells)}
    g = GridGeometry(w.grid.rows, w.grid.cols, 1.0)

    def locate(x: float, y: float) -> int | None:
        try:
            return location.get(g.cell_at(x, y))
        except MessageError:
            return None

    coords = [divmod(c, w.grid.cols) for c in cells]
    policy: RunPolicy = (
        TeamTarget(game, "random", 1, coords)
        if team
        else OneDrone(make_policy("random", game, 1, coords))
    )
    run = ContinuousRun(
        game,
        policy,
        centre=lambda loc: g.centre(cells[loc]),
        locate=locate,
        neighbours=[[location[n] for n in w.grid.neighbours(c)] for c in cells],
        cell_size=1.0,
        pose_rate_hz=RATE_HZ,
        seed=1,
        starts=[d.start for d in drones],
    )
    out = ContinuousMode(
        run, drones, cells, policy="random", duration=duration, tick_seconds=1.0 / RATE_HZ
    )
    return out, w, g


def test_a_tick_gives_every_drones_pose_the_truth_and_the_status_twice_a_second() -> None:
    m, _, g = mode([Drone("a", 0), Drone("b", 5)], team=True)
    cells = CELLS
    statuses = []
    for k in range(1, int(RATE_HZ) + 1):
        tick = m.tick()
        assert tick is not None and tick.ended is None
        assert math.isclose(tick.time, k / RATE_HZ)
        times = [0.0, tick.time] if k == 1 else [tick.time]  # the first tick's start too
        assert [(p.drone, p.time) for p in tick.poses] == [(i, t) for t in times for i in (0, 1)]
        assert {(p.x, p.y) for p in tick.poses} == {g.centre(cells[0]), g.centre(cells[5])}
        assert tick.truth.time == tick.time
        assert g.cell_at(tick.truth.x, tick.truth.y) == tick.truth.cell
        if tick.status is not None:
            statuses.append(tick.status)
    assert len(statuses) == STATUS_RATE_HZ  # at 0.02 s and 0.52 s
    values = statuses[-1].values(["/stranger"], [])
    assert values["drones"] == "a b" and values["agent:a"] == cells[0]
    assert values["foreign_publishers"] == "/stranger" and values["done"] is False
    assert statuses[-1].warns(["/stranger"], []) and not statuses[-1].warns([], [])


def test_the_run_ends_at_its_duration_with_a_last_status_and_a_reset_starts_it_again() -> None:
    m, _, _ = mode([Drone("", 0)], duration=1.0)
    ticks = []
    while (tick := m.tick()) is not None:
        ticks.append(tick)
    ended = [t for t in ticks if t.ended is not None]
    assert len(ended) == 1 and ended[0] is ticks[-1]
    last = ended[0].ended
    assert last is not None and last.why == "finished after 1.0 simulated seconds"
    assert last.status.done and all(not t.status.done for t in ticks if t.status is not None)
    assert m.done and m.tick() is None  # nothing after the end
    m.reset()
    tick = m.tick()
    assert tick is not None and math.isclose(tick.time, 1 / RATE_HZ)
    assert m.status().resets == 1


def test_setpoints_fly_the_drone_and_refusals_are_counted_reported_once_and_faults() -> None:
    cells = CELLS
    m, _, g = mode([Drone("", 0, frozenset(cells[:2]))])
    x, y = g.centre(cells[1])
    assert m.setpoint(x, y, 2.0, cells[1]) == ""
    far = g.centre(cells[-1])
    refused = m.setpoint(*far, 2.0, cells[-1])
    assert refused == f"setpoint refused: cell {cells[-1]} is outside the drone's area"
    assert m.foreign() == "setpoint refused: a publisher other than the executor"
    assert m.malformed("header.frame_id: expected 'map'").startswith("malformed setpoint:")
    status = m.status()
    assert status.message.startswith("malformed setpoint")  # the latest refusal
    assert m.status().message == ""  # said once
    values = status.values([], [])
    assert (values["goals"], values["illegal_waypoints"]) == (1, 1)
    assert (values["foreign_waypoints"], values["malformed_waypoints"]) == (1, 1)
    for _ in range(int(2 * RATE_HZ)):  # 2 s: the drone flies the 1 m to its goal
        tick = m.tick()
    assert tick is not None and (tick.poses[-1].x, tick.poses[-1].y) == (x, y)
    assert tick.poses[-1].z == 2.0
    assert m.faults() == {"malformed_waypoints": 1, "foreign_waypoints": 1, "illegal_waypoints": 1}
    assert fault_line(m.faults()) == (
        "faults: malformed_waypoints=1, foreign_waypoints=1, illegal_waypoints=1"
    )


def test_a_drone_of_a_team_is_named_in_its_refusals_and_faults() -> None:
    m, _, _ = mode([Drone("a", 0), Drone("b", 5)], team=True)
    assert m.foreign(drone=1) == "b: setpoint refused: a publisher other than the executor"
    assert m.faults() == {
        "malformed_waypoints:a": 0,
        "foreign_waypoints:a": 0,
        "malformed_waypoints:b": 0,
        "foreign_waypoints:b": 1,
    }


@pytest.mark.parametrize(
    ("counts", "line"),
    [
        ({}, "faults: none"),
        ({"illegal_waypoints": 0, "missed_waypoints": 0}, "faults: none"),
        (
            {"missed_waypoints": 3, "stale_waypoints": 0, "x:a": 1},
            "faults: missed_waypoints=3, x:a=1",
        ),
    ],
)
def test_the_fault_line_names_each_kind_that_happened_with_its_count(
    counts: dict[str, int], line: str
) -> None:
    assert fault_line(counts) == line
