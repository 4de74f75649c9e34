"""The simulator's continuous mode in process (no ROS): what a tick produces, setpoints
accepted and refused, the status, the end at ``duration``, and the fault counts."""

from __future__ import annotations

import itertools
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
    drones: list[Drone], *, duration: float = 0.0, team: bool = False, target_speed: float = 0.25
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
        target_speed_mps=target_speed,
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
    m, _, g = mode([Drone("", 0)], duration=1.0)
    assert m.setpoint(*g.centre(CELLS[0]), 2.0, CELLS[0]) == ""  # the executor is there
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


#: What may come before the executor's first setpoint; none of it starts the run.
BEFORE = ("tick", "foreign", "malformed", "illegal", "other drone")


def event(m: ContinuousMode, g: GridGeometry, what: str, drone: int = 0) -> None:
    """One event of an ordering: a tick, or a setpoint of some kind for ``drone``."""
    if what == "tick":
        assert m.tick() is not None
    elif what == "foreign":
        assert m.foreign(drone, ["/forger"]).endswith("(/forger)")
    elif what == "malformed":
        assert m.malformed("header.frame_id: expected 'map'", drone)
    elif what == "illegal":
        assert m.setpoint(*g.centre(CELLS[-1]), 2.0, CELLS[-1], drone)
    elif what == "other drone":
        assert m.setpoint(*g.centre(CELLS[1]), 2.0, CELLS[1], 1) == ""
    else:
        assert what == "own"
        assert m.setpoint(*g.centre(CELLS[1]), 2.0, CELLS[1], drone) == ""


@pytest.mark.parametrize("order", list(itertools.permutations(BEFORE)))
def test_the_target_waits_for_every_executor_whatever_comes_first(order: tuple[str, ...]) -> None:
    """Until each drone's executor has had a setpoint taken the clock and the poses go on,
    the target stays at its initial cell, the status says so and ``duration`` has not
    begun; a stranger's, a malformed or a fenced-off setpoint starts nothing."""
    fence = frozenset(CELLS[:3])
    m, _, g = mode(
        [Drone("a", 0, fence), Drone("b", 0, fence)], duration=1.0, team=True, target_speed=50.0
    )
    initial = CELLS[m.run.game.target_initial]
    for what in order:
        event(m, g, what)
        assert m.waiting and m.status().waiting
    for _ in range(int(RATE_HZ)):  # a second more: still nobody
        tick = m.tick()
        assert tick is not None and tick.ended is None and tick.poses
        assert tick.truth.cell == initial
        assert tick.status is None or tick.status.values([], [])["waiting_for_executor"]
    began = m.run.time
    event(m, g, "own")  # drone a's executor, drone b's came in the order
    assert not m.waiting and m.started_at == began
    cells = set()
    while (tick := m.tick()) is not None:
        cells.add(tick.truth.cell)
        last = tick
    assert len(cells) > 1  # it moves now (50 m/s)
    assert last.ended is not None and math.isclose(last.time - began, 1.0, abs_tol=0.03)
    assert not last.ended.status.waiting


def test_a_setpoint_before_the_first_tick_starts_the_run_at_time_zero() -> None:
    m, _, g = mode([Drone("", 0)], duration=0.5, target_speed=50.0)
    event(m, g, "own")
    assert m.started_at == 0.0
    ticks = []
    while (tick := m.tick()) is not None:
        ticks.append(tick)
    assert len(ticks) == int(0.5 * RATE_HZ)
    assert ticks[-1].ended is not None and ticks[-1].ended.why == (
        "finished after 0.5 simulated seconds"
    )


def test_a_reset_waits_for_the_executor_again() -> None:
    m, _, g = mode([Drone("", 0)], target_speed=50.0)
    event(m, g, "own")
    for _ in range(10):
        m.tick()
    m.reset()
    assert m.waiting
    initial = CELLS[m.run.game.target_initial]
    for _ in range(10):
        tick = m.tick()
        assert tick is not None and tick.truth.cell == initial


def test_every_detector_frame_is_a_frame_and_the_seen_ones_are_the_sightings() -> None:
    m, _, _ = mode([Drone("a", 0), Drone("b", 5)], team=True)
    frames, sightings = [], []
    for _ in range(int(RATE_HZ)):
        tick = m.tick()
        assert tick is not None
        frames.extend(tick.frames)
        sightings.extend(tick.sightings)
    # 10 Hz, 0.05 s latency: the frames of 0.0 .. 0.9 s are out within the second
    assert [(f.drone, round(f.stamp, 3)) for f in frames] == [
        (i, k / 10) for k in range(10) for i in (0, 1)
    ]
    assert [(s.drone, s.stamp, (s.x, s.y)) for s in sightings] == [
        (f.drone, f.stamp, f.seen) for f in frames if f.seen is not None
    ]
