"""Regions (model/region.py, check/composition.py, the regions verb): each region's game,
and the team's composed bound checked against real plays on the whole map."""

from __future__ import annotations

import functools
import json
import operator
import random
from collections.abc import Iterable
from pathlib import Path

import pytest

from surveillance_synth import parse_spec, synthesize
from surveillance_synth.check.composition import composes, region_games
from surveillance_synth.formats.errors import GameError, InputError
from surveillance_synth.formats.world_file import World, load_world, parse_world
from surveillance_synth.model.belief import BeliefModel, observation_key
from surveillance_synth.model.region import (
    RegionGame,
    area_of,
    central_cell,
    propose_regions,
    region_game,
    team_bound,
)
from surveillance_synth.model.team import Drone
from surveillance_synth.solve.strategy import Strategy
from synth_testlib import HALL_MAP, HALL_REGIONS, run_cli

WORLDS = Path(__file__).resolve().parents[1] / "surveillance_synth" / "worlds"

TAIL = """\
target: {speed: 2, may_stay: true}
sensor: {range: 4}
"""
HALL = HALL_MAP + HALL_REGIONS + TAIL


def hall() -> World:
    return parse_world(HALL, "hall.yaml")


def test_the_target_moves_over_the_whole_map_and_out_stands_for_the_rest() -> None:
    world = hall()
    grid = world.grid
    rg = region_game(grid, "a", world.regions["a"], Drone("d", 0, 1, False))
    game, out = rg.game, rg.outside
    assert out == len(rg.cells) and game.target_names is not None
    assert game.target_names[out] == "out"
    index = {c: i for i, c in enumerate(rg.cells)}
    for cell in rg.cells:
        whole = set(grid.reachable(cell, 2, True))
        moves = set(game.target_moves[index[cell]])
        assert {rg.cells[t] for t in moves if t != out} == whole & set(rg.cells)
        assert (out in moves) == bool(whole - set(rg.cells))
    entries = {
        c for o in grid.free if o not in index for c in grid.reachable(o, 2, True) if c in index
    }
    assert {rg.cells[t] for t in game.target_moves[out] if t != out} == entries
    assert out in game.target_moves[out]
    assert all(not game.vis(a, out) for a in range(game.n_agent))
    # the target starts in region b: in a's game it is out
    assert game.target_initial == out


def test_the_drone_stays_in_its_area() -> None:
    world = hall()
    grid = world.grid
    region = world.regions["b"]
    for margin in (0, 1, 2):
        rg = region_game(grid, "b", region, Drone("d", 14, 1, False), margin)
        area = set(area_of(grid, region, margin))
        assert set(rg.area) == area
        for moves in rg.game.agent_moves:
            assert {rg.area[m] for m in moves} <= area
    with pytest.raises(GameError, match="outside the region's area"):
        region_game(grid, "b", region, Drone("d", 0, 1, False))


def test_one_region_of_the_whole_map_is_the_map_game() -> None:
    world = load_world(WORLDS / "paper5x5.yaml")
    grid = world.grid
    rg = region_game(grid, "a", set(grid.free), Drone("d", grid.agent_start))
    assert rg.outside is None
    assert rg.game.same_as(grid.to_game())


def test_metis_proposes_connected_regions_that_cover_the_map() -> None:
    world = load_world(WORLDS / "case1.yaml")
    grid = world.grid
    for count in (2, 3, 4):
        regions = propose_regions(grid, count, seed=0)
        assert regions == propose_regions(grid, count, seed=0)  # the seed decides
        assert len(regions) == count
        cells = [c for r in regions.values() for c in r]
        assert sorted(cells) == grid.free
        sizes = [len(r) for r in regions.values()]
        assert max(sizes) <= 1.2 * len(cells) / count + 1
        for region in regions.values():
            assert _connected(grid, region) == set(region)


@pytest.mark.parametrize("name", ["case1", "case2", "paper5x5"])
def test_the_central_cell_is_the_least_eccentric_of_all(name: str) -> None:
    """The bounded searches give the cell a search from every cell gives (ties: smallest)."""
    grid = load_world(WORLDS / f"{name}.yaml").grid
    rng = random.Random(name)
    pieces = [set(grid.free)] + [
        set(r) for n in (2, 3, 5) for r in propose_regions(grid, n).values()
    ]
    pieces += [set(rng.sample(grid.free, k)) for k in (1, 2, 7, len(grid.free) // 2)]  # torn too
    for region in pieces:
        best = None
        for cell in sorted(region):
            dist = _steps(grid, cell, region)
            far = max(dist.values()) if len(dist) == len(region) else len(grid.free) + 1
            best = (far, cell) if best is None or far < best[0] else best
        assert best is not None
        assert central_cell(grid, region) == best[1]


def _steps(grid: object, start: int, region: set[int]) -> dict[int, int]:
    dist, frontier = {start: 0}, [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in grid.neighbours(v):  # type: ignore[attr-defined]
                if w in region and w not in dist:
                    dist[w] = dist[v] + 1
                    nxt.append(w)
        frontier = nxt
    return dist


def _connected(grid: object, region: frozenset[int]) -> set[int]:
    start = min(region)
    seen = {start}
    stack = [start]
    while stack:
        v = stack.pop()
        for w in grid.neighbours(v):  # type: ignore[attr-defined]
            if w in region and w not in seen:
                seen.add(w)
                stack.append(w)
    return seen


def test_a_disconnected_map_gets_one_region_a_piece() -> None:
    text = "format: surveillance-world/1\nmap: |\n  A..#...\n  ...#..T\n"
    grid = parse_world(text, "cut.yaml").grid
    for count in (1, 2):
        regions = propose_regions(grid, count, seed=0)
        assert len(regions) >= 2
        assert sorted(c for r in regions.values() for c in r) == grid.free
        for region in regions.values():
            assert _connected(grid, region) == set(region)


def _solved(world: World, k: dict[str, int]) -> list[tuple[RegionGame, Strategy]]:
    out = []
    for rg in region_games(world, world.regions):
        result = synthesize(rg.game, parse_spec(f"G p{k[rg.name]}"))
        assert result.realizable and result.strategy is not None
        out.append((rg, result.strategy))
    return out


def _least(rg: RegionGame) -> int:
    k = 1
    while not synthesize(rg.game, parse_spec(f"G p{k}")).realizable:
        k += 1
    return k


@pytest.mark.parametrize("seed", range(6))
def test_the_team_bound_holds_on_real_plays_of_the_whole_map(seed: int) -> None:
    """One drone a region, each running its region's strategy on the real target (which
    roams the whole map); at every step each region's true belief stays within its K,
    holds the target's true place, and the team's exact belief (every drone's sightings
    shared) keeps at most team_bound unseen cells."""
    world = hall()
    grid = world.grid
    games = region_games(world, world.regions)
    ks = {rg.name: _least(rg) for rg in games}
    solved = _solved(world, ks)
    bound = team_bound(ks)
    whole = grid.to_game()
    team_model = BeliefModel(whole)
    row = {c: i for i, c in enumerate(grid.free)}
    rng = random.Random(seed)
    evasive = seed % 2 == 1  # odd seeds: the target hides from every drone when it can
    target = grid.target_start
    team_belief = 1 << row[target]
    nodes = [s.initial for _, s in solved]
    beliefs = [1 << rg.game.target_initial for rg, _ in solved]
    models = [BeliefModel(rg.game) for rg, _ in solved]
    worst = 0
    for _ in range(150):
        drones = [rg.area[s.agents[n]] for (rg, s), n in zip(solved, nodes, strict=True)]
        moves = list(whole.target_moves[row[target]])
        sight = _union(whole.visible[row[d]] for d in drones)
        hidden_moves = [t for t in moves if not sight >> t & 1]
        target = grid.free[rng.choice(hidden_moves if evasive and hidden_moves else moves)]
        for i, ((rg, strategy), model) in enumerate(zip(solved, models, strict=True)):
            a = strategy.agents[nodes[i]]
            index = {c: t for t, c in enumerate(rg.cells)}
            seen = index.get(target)
            if seen is not None and not rg.game.vis(a, seen):
                seen = None
            beliefs[i] = model.successor(beliefs[i], a, seen)
            where = index.get(target, rg.outside)
            assert beliefs[i] >> where & 1  # the projection is a play of the region game
            key = observation_key(-1 if seen is None else seen)
            nodes[i] = strategy.next[nodes[i]][key]
            b = strategy.agents[nodes[i]]
            assert model.unknown(b, beliefs[i]) <= ks[rg.name]
        team_seen = any(whole.vis(row[d], row[target]) for d in drones)
        post = team_model.post(team_belief)
        hidden = post & ~_union(whole.visible[row[d]] for d in drones)
        team_belief = 1 << row[target] if team_seen else hidden
        assert team_belief >> row[target] & 1
        after = [rg.area[s.agents[n]] for (rg, s), n in zip(solved, nodes, strict=True)]
        unseen = team_belief & ~_union(whole.visible[row[d]] for d in after)
        assert unseen.bit_count() <= bound
        worst = max(worst, unseen.bit_count())
    assert worst > 0  # the target was lost at times: the bound was put to the test


def _union(masks: Iterable[int]) -> int:
    return functools.reduce(operator.or_, masks, 0)


def test_the_bound_composes_only_for_g_pk() -> None:
    assert composes("G p{K}") and composes("GF den -> G p{K} & GF goal")
    assert not composes("GF p{K}") and not composes("G p{K}x")
    assert team_bound({"a": 3, "b": 5}) == 7
    with pytest.raises(InputError):
        team_bound({})


def test_the_regions_verb_writes_solves_and_proves(tmp_path: Path) -> None:
    world = tmp_path / "hall.yaml"
    world.write_text(HALL_MAP + TAIL)
    out = tmp_path / "with-regions.yaml"
    proofs = tmp_path / "proofs"
    proofs.mkdir()
    proc = run_cli(
        "regions",
        world,
        "--count",
        "2",
        "-o",
        out,
        "--kstar",
        "--jobs",
        "2",
        "--proof-dir",
        proofs,
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    answer = json.loads(proc.stdout)
    written = load_world(out)
    assert sorted(written.regions) == ["a", "b"]
    rows = answer["regions"]
    assert [r["region"] for r in rows] == ["a", "b"]
    assert all(r["proved"] and r["k_star"] == r["k_upper"] for r in rows)
    assert answer["team_bound"] == sum(r["k_star"] for r in rows) - 1
    assert answer["bound_exact"] is True
    for r in rows:
        game = r["game_file"]
        k = r["k_star"]
        ok = run_cli("verify", game, r["strategy"]["file"], "--spec", f"G p{k}")
        assert ok.returncode == 0 and ok.stdout.startswith("OK"), ok.stdout + ok.stderr
        if k > 1:
            no = run_cli("verify", game, r["counterexample"]["file"], "--spec", f"G p{k - 1}")
            assert no.returncode == 0 and no.stdout.startswith("OK"), no.stdout + no.stderr
        exported = run_cli("export", out, "--region", r["region"])
        assert json.loads(exported.stdout) == json.loads(Path(game).read_text())
    text = run_cli("regions", out, "--kstar", "--jobs", "1")
    assert text.returncode == 0, text.stderr
    assert f"at most {answer['team_bound']} unseen cells" in text.stdout


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        ((), "names no regions"),
        (("--count", "0"), "--count: expected 1 to"),
        (("--max-cells", "0"), "--max-cells: expected a positive integer"),
        (("--count", "2", "--margin", "-1"), "--margin: expected cells >= 0"),
        (("--count", "2", "--proof-dir", "/dev/null/x"), "--proof-dir: /dev/null is not a folder"),
        (("--count", "2", "--time-limit", "-1"), "--time-limit"),
    ],
)
def test_the_regions_verb_refuses_bad_input_in_one_line(
    args: tuple[str, ...], expected: str, tmp_path: Path
) -> None:
    world = tmp_path / "plain.yaml"
    world.write_text((WORLDS / "paper5x5.yaml").read_text())
    proc = run_cli("regions", world, *args)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert expected in proc.stderr and proc.stderr.count("\n") == 1


def test_a_regions_field_that_misses_a_cell_is_refused() -> None:
    text = HALL.replace("  aaa##aaabbbb##b", "  aaa##aaa.bbb##b")
    with pytest.raises(InputError, match=r"regions: free cell marked '\.'"):
        parse_world(text, "hall.yaml")


def test_fewer_regions_than_asked_or_a_seed_out_of_range_is_one_line(tmp_path: Path) -> None:
    tiny = tmp_path / "tiny.yaml"
    tiny.write_text("format: surveillance-world/1\nname: tiny\nmap: |\n  A.T\n")
    proc = run_cli("regions", tiny, "--count", "2")
    assert proc.returncode == 2 and "connected regions of the 2 asked" in proc.stderr
    assert proc.stderr.count("\n") == 1
    proc = run_cli("regions", WORLDS / "paper5x5.yaml", "--count", "2", "--seed", str(10**20))
    assert proc.returncode == 2 and "--seed" in proc.stderr and proc.stderr.count("\n") == 1


def test_a_team_world_split_anew_keeps_only_its_drones_regions_that_exist(
    tmp_path: Path,
) -> None:
    text = (WORLDS / "team_rooms.yaml").read_text().split("team:")[0]
    text += "regions: |\n  aaaa#bbbb\n  aaaa#bbbb\n  aaaabbbbb\n  aaaa#bbbb\n  aaaa#bbbb\n"
    text += (
        "team:\n  drones:\n    - {name: d1, start: [0, 0], region: a}\n"
        "    - {name: d2, start: [4, 8], region: b}\n"
        "target: {speed: 1, may_stay: false}\n"
    )
    world = tmp_path / "rooms.yaml"
    world.write_text(text)
    out = tmp_path / "one.yaml"
    proc = run_cli("regions", world, "--count", "1", "-o", out)
    assert proc.returncode == 0, proc.stderr
    again = load_world(out)
    assert again.team is not None
    assert [d.region for d in again.team.drones] == ["a", None]
