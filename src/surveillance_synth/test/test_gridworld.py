"""Grid worlds: line of sight by hand and by property (test_world: the 5x5 world file exports
to exactly the reference game)."""

from __future__ import annotations

import json
import random

import pytest

from surveillance_synth.model import bitset
from surveillance_synth.model.gridworld import GridWorld, touched_cells

PAPER_WORLD = GridWorld(
    rows=5,
    cols=5,
    obstacles=frozenset({11, 12, 13}),
    agent_start=4,
    target_start=18,
    name="paper-5x5",
)


def test_figure_1_visibility_by_hand() -> None:
    los = PAPER_WORLD.line_of_sight
    assert los(4, 19)
    assert not los(4, 17)
    assert not los(4, 18)
    assert not los(4, 23)


def test_a_segment_through_an_obstacle_corner_is_blocked() -> None:
    """Example 6 needs vis(9, 23) false: the segment grazes obstacle 13's corner."""
    assert not PAPER_WORLD.line_of_sight(9, 23)
    world = GridWorld(rows=2, cols=2, obstacles=frozenset({1}), agent_start=0, target_start=3)
    assert not world.line_of_sight(0, 3)  # the diagonal touches cell 1's corner
    assert 1 in set(touched_cells(0, 3, 2)) and 2 in set(touched_cells(0, 3, 2))


def random_world(seed: int) -> GridWorld:
    rng = random.Random(seed)
    rows, cols = rng.randint(3, 8), rng.randint(3, 8)
    obstacles = frozenset(c for c in range(rows * cols) if rng.random() < 0.25)
    free = [c for c in range(rows * cols) if c not in obstacles] or [0]
    return GridWorld(
        rows=rows,
        cols=cols,
        obstacles=obstacles - {free[0]},
        agent_start=free[0],
        target_start=free[0],
        sensor_range=rng.choice([None, 2.0, 3.5]),
    )


@pytest.mark.parametrize("seed", range(60))
def test_line_of_sight_properties(seed: int) -> None:
    world = random_world(seed)
    free = world.free
    cols = world.cols
    for a in free:
        ra, ca = divmod(a, cols)
        for b in free:
            rb, cb = divmod(b, cols)
            los = world.line_of_sight(a, b)
            assert los == world.line_of_sight(b, a)
            if (
                world.sensor_range is not None
                and (ra - rb) ** 2 + (ca - cb) ** 2 > world.sensor_range**2
            ):
                assert not los
            if abs(ra - rb) + abs(ca - cb) <= 1:
                assert los
            touched = set(touched_cells(a, b, cols))
            assert {a, b} <= touched
            if touched & world.obstacles:
                assert not los


def test_an_obstacle_on_the_segment_always_blocks() -> None:
    rng = random.Random(5)
    for _ in range(300):
        rows, cols = rng.randint(3, 9), rng.randint(3, 9)
        a, b = rng.sample(range(rows * cols), 2)
        (ra, ca), (rb, cb) = divmod(a, cols), divmod(b, cols)
        # a cell whose centre lies on the segment is touched, so an obstacle there blocks
        for k in range(1, 8):
            num_r, num_c = ra * 8 + (rb - ra) * k, ca * 8 + (cb - ca) * k
            if num_r % 8 == 0 and num_c % 8 == 0:
                mid = (num_r // 8) * cols + num_c // 8
                if mid not in (a, b):
                    world = GridWorld(
                        rows=rows,
                        cols=cols,
                        obstacles=frozenset({mid}),
                        agent_start=a,
                        target_start=b,
                    )
                    assert not world.line_of_sight(a, b)


def test_reference_copies_match_the_shared_examples() -> None:
    from synth_testlib import COPIES, EXAMPLES

    for name in ("paper5x5.json", "case1_10x15.json"):
        assert json.loads((COPIES / name).read_text()) == json.loads((EXAMPLES / name).read_text())


@pytest.mark.parametrize("seed", range(60))
def test_visibility_of_all_pairs_is_line_of_sight(seed: int) -> None:
    """The all-pairs computation agrees with the segment test pair by pair."""
    world = random_world(seed)
    free = world.free
    visible = world.visibility()
    assert len(visible) == len(free)
    for i, a in enumerate(free):
        expected = {j for j, b in enumerate(free) if world.line_of_sight(a, b)}
        assert set(bitset.members(visible[i])) == expected
