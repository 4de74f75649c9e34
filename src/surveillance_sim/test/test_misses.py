"""A detector that misses, in process (no ROS): the game's misses and the detector's own.

A game with misses is built here by hand, as ``sensor: {misses: m}`` makes it: for n
free cells, target location ``j*n+i`` is free cell i after j consecutive misses; only
the j=0 locations are in ``visible``; from (i, j) the target moves to (i', 0), or to
(i', j+1) while j < m.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from surveillance_msgs_py.grid import GridGeometry, MessageError
from surveillance_sim.simulator.continuous import ContinuousRun, OneDrone
from surveillance_sim.simulator.continuous_mode import ContinuousMode, Drone
from surveillance_sim.simulator.detector import (
    MissingDetector,
    MissModel,
    episode_frames,
)
from surveillance_sim.simulator.simulated_game import (
    Simulation,
    make_policy,
    target_coords,
)
from surveillance_sim.simulator.team_simulation import team_simulation
from surveillance_synth.formats.world_file import load_world
from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame

WORLDS = Path(__file__).resolve().parents[2] / "surveillance_synth/surveillance_synth/worlds"
WORLD = load_world(WORLDS / "paper5x5.yaml")
BASE = WORLD.to_game()
COLS = WORLD.grid.cols


def with_misses(game: SurveillanceGame, m: int) -> SurveillanceGame:
    """``game`` whose detector may miss the target ``m`` times in a row (module docstring)."""
    n = game.n_target
    cells = game.grid_cells()
    moves = tuple(
        tuple(t for t in game.target_moves[i])
        + (tuple(n * (j + 1) + t for t in game.target_moves[i]) if j < m else ())
        for j in range(m + 1)
        for i in range(n)
    )
    labels = {
        k: bitset.from_iter(j * n + i for j in range(m + 1) for i in bitset.members(v))
        for k, v in game.target_labels.items()
    }
    return SurveillanceGame(
        name=f"{game.name}+misses{m}",
        agent_initial=game.agent_initial,
        target_initial=game.target_initial,
        agent_moves=game.agent_moves,
        target_moves=moves,
        visible=game.visible,  # the j=0 locations are 0..n-1: the same bits
        agent_labels=game.agent_labels,
        target_labels=labels,
        agent_names=game.agent_names,
        target_names=tuple(str(cells[i]) for _ in range(m + 1) for i in range(n)),
        target_cells=tuple(cells[i] for _ in range(m + 1) for i in range(n)),
    )


def chase(game: SurveillanceGame, agent: int, target_cell: int) -> int:
    """The agent's move nearest the target's cell (a pursuer that keeps looking)."""
    cells = game.grid_cells()
    tr, tc = divmod(target_cell, COLS)

    def far(a: int) -> tuple[float, int]:
        r, c = divmod(cells[a], COLS)
        return (math.hypot(r - tr, c - tc), a)

    return min(game.agent_moves[agent], key=far)


def pursued(game: SurveillanceGame, seed: int, steps: int) -> tuple[Simulation, int]:
    """The evasive target of ``game`` chased for ``steps``; the steps missed in sight."""
    cells = game.grid_cells()
    coords = [divmod(c, COLS) for c in cells]
    policy = make_policy("evasive", game, seed, coords, target_coords=target_coords(game, COLS))
    sim = Simulation(game, policy, MissingDetector(MissModel(), seed))
    sim.reset()
    in_sight_missed = 0
    for _ in range(steps):
        r = sim.advance()
        t = r.target
        assert 0 <= game.misses_of(t) <= max(0, game.n_target // BASE.n_target - 1)
        if game.vis(r.agent, sim.sighted[t]) and r.seen is None:
            in_sight_missed += 1
            assert game.misses_of(t) > 0  # only a location with misses hides in sight
        sim.apply(chase(game, r.agent, game.cell_of(t)))
    return sim, in_sight_missed


@pytest.mark.parametrize("m", [1, 2])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_evasive_target_is_missed_in_sight_sometimes_never_m_plus_one_in_a_row(
    m: int, seed: int
) -> None:
    game = with_misses(BASE, m)
    sim, missed = pursued(game, seed, 400)
    det = sim.detector
    assert det is not None
    assert missed > 0 and det.missed_frames == missed
    assert 1 <= det.longest_miss_run <= m


def test_without_misses_the_evasive_target_in_sight_is_always_seen() -> None:
    sim, missed = pursued(BASE, 0, 400)
    assert missed == 0 and sim.detector is not None and sim.detector.longest_miss_run == 0


def test_the_evasive_target_spends_a_miss_only_when_every_other_move_is_seen() -> None:
    game = with_misses(BASE, 1)
    cells = game.grid_cells()
    coords = [divmod(c, COLS) for c in cells]
    policy = make_policy("evasive", game, 3, coords, target_coords=target_coords(game, COLS))
    for agent in range(game.n_agent):
        for target in range(BASE.n_target):
            nxt = policy.choose(target, agent)
            plain = [u for u in game.target_moves[target] if game.misses_of(u) == 0]
            if any(not game.vis(agent, u) for u in plain):
                assert game.misses_of(nxt) == 0 and not game.vis(agent, nxt)
            else:
                assert game.misses_of(nxt) == 1


def test_a_default_detector_changes_nothing() -> None:
    coords = [divmod(c, COLS) for c in BASE.grid_cells()]
    runs = []
    for detector in (None, MissingDetector(MissModel(), 7)):
        sim = Simulation(BASE, make_policy("random", BASE, 4, coords), detector)
        records = [sim.reset()]
        for _ in range(200):
            records.append(sim.advance())
            sim.apply(BASE.agent_moves[sim.agent][0])
        runs.append(records)
    assert runs[0] == runs[1]


def test_a_detector_misses_by_frame_and_in_episodes_and_counts_its_runs() -> None:
    always = MissingDetector(MissModel(probability=1.0), 0)
    assert not any(always.frame(k, 3, True, True) for k in range(5))
    assert always.counts() == {"missed_frames": 5, "longest_miss_run": 5, "miss_episodes": 0}
    # out of sight: no miss, and the run ends
    assert not always.frame(5, 3, False, False) and always.run == 0
    blind = MissingDetector(MissModel(episode_probability=1.0, episode_length=3), 0)
    seen = [blind.frame(k, 4 if k < 2 else 5, True, True) for k in range(7)]
    assert seen == [True, True, False, False, False, True, True]  # blind from the change
    assert blind.counts() == {"missed_frames": 3, "longest_miss_run": 3, "miss_episodes": 1}
    half = [MissingDetector(MissModel(probability=0.5), s) for s in (1, 1, 2)]
    draws = [[d.frame(k, 0, True, True) for k in range(64)] for d in half]
    assert draws[0] == draws[1] != draws[2]  # seeded
    assert episode_frames(2.0) == 2 and episode_frames(2.1) == 3 and episode_frames(0.25, 10) == 3


def test_a_blind_episode_in_lockstep_lasts_ceil_seconds_steps() -> None:
    coords = [divmod(c, COLS) for c in BASE.grid_cells()]
    model = MissModel(episode_probability=1.0, episode_length=episode_frames(1.5))
    sim = Simulation(BASE, make_policy("random", BASE, 4, coords), MissingDetector(model, 0))
    sim.reset()
    for _ in range(50):
        r = sim.advance()
        assert r.seen is None  # the target changes cell every step: always blind
        sim.apply(BASE.agent_moves[r.agent][0])
    assert sim.detector is not None and sim.detector.episodes == 50
    two = MissingDetector(model, 0)
    two.start(1)
    assert [two.frame(k, 2 if k < 4 else 3, True, True) for k in range(1, 8)] == [
        False,  # the change from cell 1: blind for ceil(1.5) = 2 steps
        False,
        True,
        False,  # the change to cell 3
        False,
        True,
        True,
    ]


def test_a_team_against_a_target_with_misses_speaks_of_cells() -> None:
    grid = WORLD.grid
    game = with_misses(BASE, 1)
    free = grid.free
    starts = [free[0], free[-1]]
    moves = [
        {c: [free[m] for m in BASE.agent_moves[i]] for i, c in enumerate(free)} for _ in starts
    ]
    sim = team_simulation(grid, starts, moves, "evasive", 1, game=game, misses=MissModel())
    sim.reset()
    runs = []
    for _ in range(300):
        r = sim.advance()
        assert game.cell_of(r.target) in free
        sim.apply(tuple(chase(BASE, d, game.cell_of(r.target)) for d in r.drones))
    runs = [d.longest_miss_run for d in sim.detectors]
    assert max(runs) <= 1


def continuous(game: SurveillanceGame, policy: str = "evasive") -> ContinuousMode:
    """The continuous mode of ``game`` on the paper's 5x5 world, a fast target."""
    cells = game.grid_cells()
    location = {c: i for i, c in enumerate(cells)}
    g = GridGeometry(WORLD.grid.rows, COLS, 1.0)

    def locate(x: float, y: float) -> int | None:
        try:
            return location.get(g.cell_at(x, y))
        except MessageError:
            return None

    coords = [divmod(c, COLS) for c in cells]
    target = make_policy(policy, game, 1, coords, target_coords=target_coords(game, COLS))
    run = ContinuousRun(
        game,
        OneDrone(target),
        centre=lambda loc: g.centre(cells[loc]),
        locate=locate,
        neighbours=[[location[n] for n in WORLD.grid.neighbours(c)] for c in cells],
        cell_size=1.0,
        target_speed_mps=2.0,
        pose_rate_hz=50.0,
        seed=1,
        target_place=[location[c] for c in game.target_grid_cells()],
    )
    return ContinuousMode(
        run, [Drone("", 0)], cells, policy=policy, duration=0.0, tick_seconds=0.02
    )


def test_a_continuous_target_with_misses_is_missed_in_sight_and_its_truth_is_a_cell() -> None:
    game = with_misses(BASE, 1)
    m = continuous(game)
    g = GridGeometry(WORLD.grid.rows, COLS, 1.0)
    x, y = g.centre(game.grid_cells()[12])  # the middle: much in sight
    assert m.setpoint(x, y, 2.0, game.grid_cells()[12]) == ""
    frames = 0
    for _ in range(50 * 60):
        tick = m.tick()
        assert tick is not None
        assert tick.truth.cell == g.cell_at(tick.truth.x, tick.truth.y)
        frames += len(tick.frames)
    status = m.status()
    values = status.values([], [])
    assert frames > 500 and values["missed_frames"] > 0
    assert values["target"] == game.cell_of(m.run.target_at)
    assert values["waiting_for_executor"] is False
