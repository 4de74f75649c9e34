"""Helpers of the synthesis tests: the paper's 5x5 game (Figure 1) and its partitions."""

from __future__ import annotations

import os
import random
import subprocess
import sys
from pathlib import Path

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.gridworld import GridWorld

_REPO = Path(__file__).resolve().parents[3]
# The reference games live in ../shared/examples beside the clone; test/data holds
# copies for clones without it (test_reference_copies checks they agree).
SHARED = Path(os.environ.get("SURVEILLANCE_SHARED", _REPO.parent / "shared"))
EXAMPLES = SHARED / "examples" if (SHARED / "examples").is_dir() else _REPO / "test" / "data"
PAPER5X5 = EXAMPLES / "paper5x5.json"
CASE1 = EXAMPLES / "case1_10x15.json"
COPIES = _REPO / "test" / "data"


# A hall of two rooms split by a wall with a door, and its two regions (issue 20): the
# region tests of both packages run on it (each with its own target and sensor lines).
HALL_MAP = """\
format: surveillance-world/1
name: hall
map: |
  A.......#......
  ........#......
  ...##.......##.
  ........#......
  ........#.....T
"""
HALL_REGIONS = """\
regions: |
  aaaaaaaa#bbbbbb
  aaaaaaaa#bbbbbb
  aaa##aaabbbb##b
  aaaaaaaa#bbbbbb
  aaaaaaaa#bbbbbb
"""


class Cells:
    """Translate the paper's cell numbers to location indices and back."""

    def __init__(self, game: SurveillanceGame) -> None:
        assert game.target_names is not None
        self.index = {int(n): i for i, n in enumerate(game.target_names)}
        self.cell = {i: c for c, i in self.index.items()}

    def __call__(self, *cells: int) -> list[int]:
        return [self.index[c] for c in cells]

    def mask(self, *cells: int) -> int:
        out = 0
        for i in self(*cells):
            out |= 1 << i
        return out

    def cells(self, mask: int) -> set[int]:
        return {self.cell[i] for i in range(mask.bit_length()) if mask >> i & 1}


def rows_partition(game: SurveillanceGame, cells: Cells) -> Partition:
    """Example 5: Q_i is the i-th row of the grid."""
    rows: dict[int, list[int]] = {}
    for c, i in cells.index.items():
        rows.setdefault(c // 5, []).append(i)
    return Partition.from_lists([rows[r] for r in sorted(rows)], game.n_target)


def columns_partition(game: SurveillanceGame, cells: Cells) -> Partition:
    """Example 7: Q_1 the first two columns, Q_2 the other three."""
    left = [i for c, i in cells.index.items() if c % 5 < 2]
    right = [i for c, i in cells.index.items() if c % 5 >= 2]
    return Partition.from_lists([left, right], game.n_target)


# Seeded random games and specs for the property tests.


def random_grid_game(
    rng: random.Random, sides: tuple[int, int] = (2, 4), speeds: tuple[int, ...] = (1, 1, 2)
) -> SurveillanceGame:
    """A grid world: random obstacles, speeds, staying, range and labels."""
    while True:
        rows, cols = rng.randint(*sides), rng.randint(*sides)
        cells = list(range(rows * cols))
        obstacles = frozenset(c for c in cells if rng.random() < 0.2)
        free = [c for c in cells if c not in obstacles]
        if len(free) >= 3:
            break
    agent, target = rng.sample(free, 2)
    world = GridWorld(
        rows=rows,
        cols=cols,
        obstacles=obstacles,
        agent_start=agent,
        target_start=target,
        agent_speed=rng.choice(speeds),
        target_speed=1,
        agent_may_stay=rng.random() < 0.5,
        target_may_stay=rng.random() < 0.5,
        sensor_range=rng.choice([None, None, 1.5, 2.5]),
        agent_labels={"goal": frozenset(rng.sample(free, rng.randint(1, 2)))},
        target_labels={"den": frozenset(rng.sample(free, rng.randint(1, 3)))},
    )
    return world.to_game()


def random_graph_game(rng: random.Random) -> SurveillanceGame:
    """A general surveillance game: random move relations and areas of sight."""
    na, nt = rng.randint(2, 6), rng.randint(2, 7)
    agent_moves = tuple(
        tuple(sorted(rng.sample(range(na), rng.randint(1, min(3, na))))) for _ in range(na)
    )
    target_moves = tuple(
        tuple(sorted(rng.sample(range(nt), rng.randint(1, min(3, nt))))) for _ in range(nt)
    )
    visible = tuple(bitset.from_iter(t for t in range(nt) if rng.random() < 0.4) for _ in range(na))
    return SurveillanceGame(
        name="random",
        agent_initial=rng.randrange(na),
        target_initial=rng.randrange(nt),
        agent_moves=agent_moves,
        target_moves=target_moves,
        visible=visible,
        agent_labels={"goal": frozenset(rng.sample(range(na), rng.randint(1, 2)))},
        target_labels={"den": bitset.from_iter(rng.sample(range(nt), rng.randint(1, 2)))},
    )


SPEC_TEMPLATES = [
    "G p{k}",
    "GF p{k}",
    "G p{k} & GF goal",
    "GF p{k} & GF goal",
    "G p{j} & GF p{k}",
    "GF den -> GF p{k}",
    "GF den -> G p{k} & GF goal",
    "GF den -> GF p{k} & GF !goal",
    "G !goal & GF p{k}",
]


def random_spec(rng: random.Random) -> str:
    """A spec over p_K, the agent label ``goal`` and the target label ``den``."""
    j, k = sorted((rng.randint(1, 4), rng.randint(1, 3)), reverse=True)
    return rng.choice(SPEC_TEMPLATES).format(j=j, k=k)


def random_partition(rng: random.Random, n: int) -> Partition:
    """A random partition of ``n`` locations into at most 3 blocks."""
    groups = [rng.randrange(min(3, n)) for _ in range(n)]
    return Partition(
        [bitset.from_iter(t for t in range(n) if groups[t] == g) for g in set(groups)], n
    )


# The same games, specs and partitions as Hypothesis strategies: a failing case shrinks
# to a small one. Tests that use them run with HYPOTHESIS_SETTINGS (deterministic).

#: Settings of the property tests: the same examples on every run and machine (derandomized,
#: no example database), bounded, and no deadline (a solve may take a while on a loaded CI).
HYPOTHESIS_SETTINGS = settings(
    derandomize=True,
    database=None,
    deadline=None,
    max_examples=150,
    suppress_health_check=[HealthCheck.too_slow],
)


def _move_lists(n: int) -> st.SearchStrategy[tuple[tuple[int, ...], ...]]:
    """``n`` non-empty move lists over ``0 .. n-1``, at most 3 successors each."""
    one = st.sets(st.integers(0, n - 1), min_size=1, max_size=min(3, n)).map(
        lambda s: tuple(sorted(s))
    )
    return st.tuples(*[one] * n)


@st.composite
def graph_games(draw: st.DrawFn) -> SurveillanceGame:
    """A general surveillance game (as :func:`random_graph_game`)."""
    na, nt = draw(st.integers(2, 6)), draw(st.integers(2, 7))
    target_set = st.sets(st.integers(0, nt - 1))
    return SurveillanceGame(
        name="random",
        agent_initial=draw(st.integers(0, na - 1)),
        target_initial=draw(st.integers(0, nt - 1)),
        agent_moves=draw(_move_lists(na)),
        target_moves=draw(_move_lists(nt)),
        visible=tuple(bitset.from_iter(v) for v in draw(st.tuples(*[target_set] * na))),
        agent_labels={
            "goal": frozenset(draw(st.sets(st.integers(0, na - 1), min_size=1, max_size=2)))
        },
        target_labels={
            "den": bitset.from_iter(draw(st.sets(st.integers(0, nt - 1), min_size=1, max_size=2)))
        },
    )


@st.composite
def grid_games(draw: st.DrawFn) -> SurveillanceGame:
    """A grid world's game (as :func:`random_grid_game`): obstacles, speeds, range, labels."""
    rows, cols = draw(st.integers(2, 4)), draw(st.integers(2, 4))
    cells = range(rows * cols)
    obstacles = frozenset(draw(st.sets(st.sampled_from(cells), max_size=rows * cols - 3)))
    free = [c for c in cells if c not in obstacles]
    agent, target = draw(st.lists(st.sampled_from(free), min_size=2, max_size=2, unique=True))
    some = st.sampled_from(free)
    world = GridWorld(
        rows=rows,
        cols=cols,
        obstacles=obstacles,
        agent_start=agent,
        target_start=target,
        agent_speed=draw(st.sampled_from([1, 2])),
        target_speed=1,
        agent_may_stay=draw(st.booleans()),
        target_may_stay=draw(st.booleans()),
        sensor_range=draw(st.sampled_from([None, 1.5, 2.5])),
        agent_labels={"goal": frozenset(draw(st.sets(some, min_size=1, max_size=2)))},
        target_labels={"den": frozenset(draw(st.sets(some, min_size=1, max_size=3)))},
    )
    return world.to_game()


def games() -> st.SearchStrategy[SurveillanceGame]:
    """Small random games: general ones and grid worlds."""
    return st.one_of(graph_games(), grid_games())


def partitions(n: int) -> st.SearchStrategy[Partition]:
    """A partition of ``n`` locations into at most 3 blocks (as :func:`random_partition`)."""
    groups = st.lists(st.integers(0, min(3, n) - 1), min_size=n, max_size=n)
    return groups.map(
        lambda g: Partition(
            [bitset.from_iter(t for t in range(n) if g[t] == k) for k in sorted(set(g))], n
        )
    )


@st.composite
def specs(draw: st.DrawFn) -> str:
    """A spec over p_K, ``goal`` and ``den`` (as :func:`random_spec`)."""
    k = draw(st.integers(1, 3))
    j = draw(st.integers(k, 4))
    return draw(st.sampled_from(SPEC_TEMPLATES)).format(j=j, k=k)


def run_module(
    module: str, *args: str | Path, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    """Run ``python -m MODULE ARGS`` and capture its output; a hang fails the test."""
    return subprocess.run(
        [sys.executable, "-m", module, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def run_cli(*args: str | Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """Run ``python -m surveillance_synth ARGS`` and capture its output."""
    return run_module("surveillance_synth", *args, timeout=timeout)


def one_line_refusal(done: subprocess.CompletedProcess[str], prog: str, *words: str) -> str:
    """The one line ``PROG: error: ...`` of a refusal with exit 2, holding each of ``words``."""
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), done.stderr
    assert "Traceback" not in done.stderr and all(w in lines[0] for w in words), lines[0]
    return lines[0]


def files_under(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (relative name) and its bytes: what "untouched" compares."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}
