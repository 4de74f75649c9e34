"""A team of drones as one game (model/team.py): its semantics, its world file, its answers.

The team game is a plain ``surveillance-game/1`` game, so the checks here run it through
the same ``export``, ``solve`` and ``verify`` a one-drone game goes through.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from surveillance_synth import parse_spec, synthesize
from surveillance_synth.formats.errors import GameError, InputError
from surveillance_synth.formats.world_file import dump_world, load_world, parse_world
from surveillance_synth.model import bitset
from surveillance_synth.model.team import Drone, Team, joint_cells, team_game
from synth_testlib import run_cli

WORLDS = Path(__file__).resolve().parents[1] / "surveillance_synth" / "worlds"
TEAM_WORLDS = ["team_ring.yaml", "team_pillars.yaml", "team_rooms.yaml"]


def test_the_team_game_moves_every_drone_at_once() -> None:
    world = load_world(WORLDS / "team_pillars.yaml")
    grid, team = world.grid, world.team
    assert team is not None
    game = world.to_game()
    single = grid.to_game()
    index = {c: i for i, c in enumerate(grid.free)}
    joints = joint_cells(game)
    assert joints[game.agent_initial] == tuple(d.start for d in team.drones)
    for a, joint in enumerate(joints):
        assert len(set(joint)) == len(joint)  # collisions refused
        for b in game.agent_moves[a]:
            nxt = joints[b]
            for k in range(2):
                assert index[nxt[k]] in single.agent_moves[index[joint[k]]]
    # every collision-free joint move from the start is there
    a0 = game.agent_initial
    start = joints[a0]
    expected = {
        (x, y)
        for x in single.agent_moves[index[start[0]]]
        for y in single.agent_moves[index[start[1]]]
        if x != y
    }
    got = {tuple(index[c] for c in joints[b]) for b in game.agent_moves[a0]}
    assert got == expected
    assert game.target_moves == single.target_moves


def test_collisions_allowed_lets_two_drones_share_a_cell() -> None:
    world = load_world(WORLDS / "team_ring.yaml")
    assert world.team is not None
    shared = dataclasses.replace(world.team, collisions=True)
    joints = joint_cells(team_game(world.grid, shared))
    assert any(len(set(j)) == 1 for j in joints)
    assert len(joints) > len(joint_cells(world.to_game()))


def test_a_one_drone_team_is_the_grid_game() -> None:
    world = load_world(WORLDS / "paper5x5.yaml")
    grid = world.grid
    drone = Drone("solo", grid.agent_start, grid.agent_speed, grid.agent_may_stay)
    game = team_game(grid, Team((drone,)))
    plain = grid.to_game()
    assert game.agent_names == plain.agent_names  # every cell reachable, named by its cell
    assert {k: v for k, v in game.agent_labels.items() if not k.startswith("solo_")} == (
        plain.agent_labels
    )
    assert dataclasses.replace(game, agent_labels=plain.agent_labels).same_as(plain)


def test_team_labels_name_any_drone_and_each_drone() -> None:
    text = (WORLDS / "team_ring.yaml").read_text().replace("......T", "G.....T")
    text += "legend:\n  G: {agent: [goal]}\n"
    world = parse_world(text)
    game = world.to_game()
    joints = joint_cells(game)
    goal = 6 * 7
    assert game.agent_labels["goal"] == {a for a, j in enumerate(joints) if goal in j}
    assert game.agent_labels["d1_goal"] == {a for a, j in enumerate(joints) if j[0] == goal}
    assert game.agent_labels["d2_goal"] == {a for a, j in enumerate(joints) if j[1] == goal}
    # d2 starts on the goal: the team is in goal at the start, d1 is not
    assert game.agent_initial in game.agent_labels["d2_goal"]
    assert synthesize(game, parse_spec("GF p1 & GF d1_goal")).realizable


@pytest.mark.parametrize("name", TEAM_WORLDS)
def test_two_drones_meet_what_one_provably_cannot(name: str, tmp_path: Path) -> None:
    """The exported team game and the one-drone game through solve and verify: a checked
    strategy for the team, a checked counterexample for drone d1 alone."""
    world = WORLDS / name
    spec = load_world(world).spec
    assert spec is not None
    for drones, realizable in ((None, True), ("d1", False)):
        args = ["export", world] + ([] if drones is None else ["--drones", drones])
        exported = run_cli(*args)
        assert exported.returncode == 0, exported.stderr
        game_file = tmp_path / f"game-{drones}.json"
        game_file.write_text(exported.stdout)
        game = json.loads(exported.stdout)
        assert game["format"] == "surveillance-game/1"
        width = 1 if drones else 2
        assert all(len(n.split("+")) == width for n in game["names"]["agent"])
        out = tmp_path / f"strategy-{drones}.json"
        proc = run_cli("solve", game_file, "--spec", spec, "--json", "--strategy-out", out)
        assert proc.returncode == 0, proc.stderr
        answer = json.loads(proc.stdout)
        assert answer["realizable"] is realizable, (name, drones)
        if realizable:
            checked = out
        else:
            checked = tmp_path / f"counterexample-{drones}.json"
            checked.write_text(proc.stdout)
        verdict = run_cli("verify", game_file, checked, "--spec", spec, "--json")
        assert verdict.returncode == 0, verdict.stdout + verdict.stderr
        assert json.loads(verdict.stdout)["ok"] is True


def test_solve_reads_a_team_world_as_its_team_game() -> None:
    proc = run_cli("solve", WORLDS / "team_ring.yaml", "--spec", "GF p1", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["realizable"] is True


def test_a_team_world_reads_back_as_written(tmp_path: Path) -> None:
    world = load_world(WORLDS / "team_rooms.yaml")
    regions = {"a": {c for c in world.grid.free if c % 9 < 4}}
    regions["b"] = set(world.grid.free) - regions["a"]
    assert world.team is not None
    drones = tuple(
        dataclasses.replace(d, region=r) for d, r in zip(world.team.drones, "ab", strict=True)
    )
    world = dataclasses.replace(
        world,
        team=Team(drones, collisions=True),
        regions={k: frozenset(v) for k, v in regions.items()},
    )
    again = parse_world(dump_world(world), "again.yaml")
    assert again.team == world.team
    assert again.regions == world.regions
    assert again.to_game() == world.to_game()


RING = (WORLDS / "team_ring.yaml").read_text()


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (("team:", "agent: {speed: 1}\nteam:"), "not an agent field or an 'A'"),
        (("......T", "A.....T"), "not an agent field or an 'A'"),
        (("[6, 0]}", "[0, 0]}"), "another drone starts there"),
        (("name: d2", "name: d1"), "'d1' names two drones"),
        (("name: d2", "name: p3"), "is not a NAME"),
        (("[6, 0]}", "[2, 2]}"), "is an obstacle"),
        (("[6, 0]}", "[6, 9]}"), "expected [row, col] inside"),
        (("{name: d2, start: [6, 0]}", "{name: d2}"), "start: missing field"),
        (("{name: d2, start: [6, 0]}", "{name: d2, start: [6, 0], speed: 0}"), "speed"),
        (("{name: d2, start: [6, 0]}", "{name: d2, start: [6, 0], region: x}"), "not a region"),
        (("{name: d2, start: [6, 0]}", "{name: d2, start: [6, 0], fly: 1}"), "unknown field"),
        (("drones:", "drone:"), "unknown field"),
        (("collisions: false", "collisions: 3"), "team.collisions"),
    ],
)
def test_a_broken_team_is_one_line_naming_the_field(change: tuple[str, str], expected: str) -> None:
    text = RING.replace(*change)
    assert text != RING
    with pytest.raises(InputError) as caught:
        parse_world(text, "ring.yaml")
    message = str(caught.value)
    assert expected in message and "\n" not in message
    assert message.startswith("ring.yaml:")


def test_too_many_drones_and_an_empty_team_are_refused() -> None:
    many = "\n".join(f"    - {{name: d{i}, start: [0, {i % 7}]}}" for i in range(17))
    text = RING.split("team:")[0] + f"team:\n  collisions: true\n  drones:\n{many}\ntarget: {{}}\n"
    with pytest.raises(InputError, match="1 to 16 drones"):
        parse_world(text, "many.yaml")
    with pytest.raises(InputError, match="1 to 16 drones"):
        parse_world(RING.split("team:")[0] + "team: {drones: []}\n", "none.yaml")


def test_a_team_game_beyond_the_location_bound_is_refused(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("SURVEILLANCE_MAX_LOCATIONS", "1000")
    world = load_world(WORLDS / "team_ring.yaml")
    with pytest.raises(GameError, match="team of 2 drones on team-ring: 1600 locations"):
        world.to_game()


def test_export_drones_names_an_unknown_drone_in_one_line(tmp_path: Path) -> None:
    proc = run_cli("export", WORLDS / "team_ring.yaml", "--drones", "d9")
    assert proc.returncode == 2
    assert "'d9' is not a drone" in proc.stderr and proc.stderr.count("\n") == 1
    proc = run_cli("export", WORLDS / "paper5x5.yaml", "--drones", "d1")
    assert proc.returncode == 2 and "not a team world" in proc.stderr


def test_the_visible_union_is_a_bitset_union() -> None:
    """The union of two drones' sights holds exactly the cells either drone sees."""
    world = load_world(WORLDS / "team_ring.yaml")
    game = world.to_game()
    single = world.grid.to_game()
    index = {c: i for i, c in enumerate(world.grid.free)}
    for a, joint in enumerate(joint_cells(game)):
        seen = set(bitset.members(game.visible[a]))
        either = {t for t in range(single.n_target) if any(single.vis(index[c], t) for c in joint)}
        assert seen == either


def test_drone_labels_that_would_name_two_sets_are_refused() -> None:
    text = RING.replace("......T", "G.....T").replace("name: d2", "name: d1_b")
    text += "legend:\n  G: {agent: [goal, b_goal]}\n"
    world = parse_world(text, "clash.yaml")
    with pytest.raises(GameError, match="'d1_b_goal' would name two sets"):
        world.to_game()


def test_a_region_watched_by_two_drones_and_a_non_ascii_letter_are_refused() -> None:
    rows = ["aaaaaaa", "aaaaaaa", "aa###aa", "aa###aa", "aa###aa", "aaaaaaa", "aaaaaaa"]
    block = "regions: |\n" + "".join(f"  {r}\n" for r in rows)
    text = RING.replace("[0, 0]}", "[0, 0], region: a}").replace("[6, 0]}", "[6, 0], region: a}")
    assert text.count("region: a") == 2
    with pytest.raises(InputError, match="region 'a' has a drone already"):
        parse_world(text + block, "two.yaml")
    parse_world(RING + block, "one.yaml")  # the regions themselves are fine
    with pytest.raises(InputError, match=r"expected a block letter \(a-z, A-Z, 0-9\)"):
        parse_world(RING + block.replace("a", "\u00e9", 1), "accent.yaml")


SIX = """format: surveillance-world/1
name: six
map: |
  ......
  ......
  ......
  ......
  .....T
team:
  drones:
    - {name: d1, start: [0, 0]}
    - {name: d2, start: [0, 1]}
    - {name: d3, start: [0, 2]}
    - {name: d4, start: [0, 3]}
    - {name: d5, start: [0, 4]}
    - {name: d6, start: [0, 5]}
  collisions: true
target: {speed: 1, may_stay: false}
sensor: {range: null}
"""


def test_a_check_stops_the_team_product_as_it_grows(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 30: the joint locations are built under the run's limits (model/team.py)."""
    monkeypatch.setenv("SURVEILLANCE_MAX_LOCATIONS", "1000000000")
    world = parse_world(SIX, "six.yaml")
    assert world.team is not None
    seen: list[int] = []

    class StopError(Exception):
        pass

    def check(found: int) -> None:
        seen.append(found)
        if len(seen) == 3:
            raise StopError

    with pytest.raises(StopError):
        team_game(world.grid, world.team, check)
    assert len(seen) == 3 and seen == sorted(seen) and seen[0] > 0


@pytest.mark.parametrize("verb", [["solve", "--spec", "G p3"], ["kstar"]])
def test_a_time_limit_stops_a_team_build_naming_the_limit_and_the_phase(
    verb: list[str], tmp_path: Path
) -> None:
    """Six drones with collisions on 30 cells: ~10^8 joint locations, stopped while built."""
    path = tmp_path / "six.yaml"
    path.write_text(SIX)
    proc = run_cli(
        "--max-locations", "1000000000", *verb[:1], path, *verb[1:],
        "--time-limit", "1", "--json", "--max-memory", "3000",
    )  # fmt: skip
    assert proc.returncode == 3, proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert "--time-limit" not in line  # the limit is named by its seconds
    assert "no answer within 1 s" in line and "loading the game" in line, line
    assert "phase: the team product" in line, line
    answer = json.loads(proc.stdout)
    assert answer["limit"] in line
    if verb[0] == "kstar":
        assert (answer["k_star"], answer["k_upper"], answer["checks"]) == (None, None, [])
    else:
        assert (answer["realizable"], answer["phase"]) == (None, "the team product")


def test_a_memory_bound_stops_a_team_build_in_its_phase(tmp_path: Path) -> None:
    path = tmp_path / "six.yaml"
    path.write_text(SIX)
    common = ("--max-locations", "1000000000", "solve", path, "--spec", "G p3", "--json")
    # how much a second of the product holds: the less of two runs (the first may compile
    # and cache the solver's kernels, a peak the second run does not reach)
    peaks = [run_cli(*common, "--time-limit", "1") for _ in range(2)]
    bound = round(min(json.loads(p.stdout)["peak_memory_mb"] for p in peaks)) + 8
    proc = run_cli(*common, "--max-memory", str(bound), "--time-limit", "200")
    assert proc.returncode == 3, proc.stderr
    answer = json.loads(proc.stdout)
    assert f"outgrew --max-memory {bound} MB" in answer["limit"]
    assert "loading the game (phase: the team product)" in answer["limit"]
    assert answer["peak_memory_mb"] >= bound  # rounded to 0.1 MB
