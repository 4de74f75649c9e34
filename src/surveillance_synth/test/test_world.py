"""Grid-world files: the reference export, the case studies, and located errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from surveillance_synth.check.verify import verify_strategy
from surveillance_synth.formats.world_file import load_world, parse_world
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize
from synth_testlib import PAPER5X5, run_cli

WORLDS = Path(__file__).resolve().parents[1] / "surveillance_synth" / "worlds"


def test_the_paper_world_exports_to_exactly_the_reference_game() -> None:
    proc = run_cli("export", WORLDS / "paper5x5.yaml")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == PAPER5X5.read_text()


def test_the_paper_world_partitions_are_examples_5_and_7() -> None:
    world = load_world(WORLDS / "paper5x5.yaml")
    assert len(world.partitions["rows"]) == 5
    assert len(world.partitions["columns"]) == 2


@pytest.mark.parametrize(
    ("world", "partition"), [("case1", "p7"), ("case1", "p12"), ("case2", "p6")]
)
def test_case_studies_solve_and_their_strategies_verify(
    world: str, partition: str, tmp_path: Path
) -> None:
    path = WORLDS / f"{world}.yaml"
    spec = load_world(path).spec
    assert spec is not None
    out = tmp_path / "strategy.json"
    proc = run_cli(
        "solve", path, "--spec", spec, "--partition", partition, "--json", "--strategy-out", out
    )
    assert proc.returncode == 0, proc.stderr
    answer = json.loads(proc.stdout)
    assert answer["realizable"] is True
    assert answer["rounds"][0]["blocks"] == int(partition[1:])
    check = run_cli("verify", path, out, "--spec", spec)
    assert check.returncode == 0, check.stdout


def test_case1_partitions_have_the_papers_sizes() -> None:
    world = load_world(WORLDS / "case1.yaml")
    assert {k: len(v) for k, v in world.partitions.items()} == {"p7": 7, "p12": 12}
    game = world.to_game()
    assert game.n_agent == game.n_target == 122
    assert set(game.agent_labels) == {"goal"}


def test_a_world_strategy_is_winning_in_process() -> None:
    world = load_world(WORLDS / "paper5x5.yaml")
    game = world.to_game()
    spec = parse_spec("G p5")
    result = synthesize(game, spec, world.partitions["columns"])
    assert result.strategy is not None
    assert verify_strategy(game, result.strategy, spec).ok


GOOD = """format: surveillance-world/1
name: tiny
map: |
  A..
  .#.
  ..T
legend:
  G: {agent: [goal]}
agent: {speed: 1, may_stay: true}
target: {speed: 1}
sensor: {range: 3}
partitions:
  two: |
    aab
    a#b
    abb
"""


def test_the_good_world_parses() -> None:
    world = parse_world(GOOD, "good.yaml")
    assert world.grid.rows == 3 and world.grid.cols == 3
    assert len(world.partitions["two"]) == 2


BAD = {
    # name: (replace this, with that, expected message, line, column)
    "unknown_char": ("  .#.\n", "  .#x\n", "unknown character 'x'", 5, 5),
    "ragged": ("  .#.\n", "  .#\n", "row 1 has 2 cells, expected 3 (ragged rows)", 5, 5),
    "no_start": ("  A..\n", "  ...\n", "no agent start 'A'", 3, 6),
    "two_starts": ("  .#.\n", "  T#.\n", "a second target start 'T'", 6, 5),
    "start_obstacle": ("  A..\n", "  ...\n", "agent.start: cell [1, 1] is an obstacle", 9, 26),
    "bad_letter": ("    a#b\n", "    ?#b\n", "free cell marked '?'", 15, 5),
    "not_covering": ("    abb\n", "    ab.\n", "free cell marked '.'", 16, 7),
    "letter_on_obstacle": ("    a#b\n", "    aab\n", "'a' on an obstacle", 15, 6),
    "partition_rows": ("    abb\n", "", "2 rows, expected 3", 13, 3),
    "speed_zero": (
        "target: {speed: 1}",
        "target: {speed: 0}",
        "target.speed: expected an integer >= 1",
        10,
        17,
    ),
    "speed_text": ("target: {speed: 1}", "target: {speed: fast}", "got 'fast'", 10, 17),
    "range_negative": (
        "sensor: {range: 3}",
        "sensor: {range: -2}",
        "sensor.range: expected a number of cells > 0",
        11,
        17,
    ),
    "range_text": ("sensor: {range: 3}", "sensor: {range: far}", "got 'far'", 11, 17),
    "legend_reserved": (
        "  G: {agent: [goal]}",
        "  A: {agent: [goal]}",
        "legend: 'A' must be one character",
        8,
        3,
    ),
    "label_name": ("  G: {agent: [goal]}", "  G: {agent: [p3]}", "is not a label name", 8, 14),
    "unknown_field": (
        "sensor: {range: 3}",
        "sensor: {reach: 3}",
        "sensor: unknown field 'reach'",
        11,
        10,
    ),
    "format": (
        "format: surveillance-world/1",
        "format: surveillance-world/2",
        "format: expected",
        1,
        9,
    ),
    "yaml": ("legend:\n", "legend: [\n", "malformed YAML", 9, 1),
}


@pytest.mark.parametrize("case", list(BAD))
def test_malformed_world_files_name_file_line_and_column(case: str, tmp_path: Path) -> None:
    old, new, message, line, col = BAD[case]
    assert old in GOOD
    text = GOOD.replace(old, new, 1)
    if case == "start_obstacle":
        text = text.replace("agent: {speed: 1, may_stay: true}", "agent: {speed: 1, start: [1, 1]}")
    path = tmp_path / "world.yaml"
    path.write_text(text)
    proc = run_cli("export", path)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"{path}:{line}:{col}:" in lines[0], lines[0]
    assert message in lines[0]


def test_solve_accepts_a_world_and_names_a_missing_partition(tmp_path: Path) -> None:
    path = tmp_path / "world.yaml"
    path.write_text(GOOD)
    ok = run_cli("solve", path, "--spec", "G p3", "--partition", "two", "--json")
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["rounds"][0]["blocks"] == 2
    bad = run_cli("solve", path, "--spec", "G p3", "--partition", "three")
    assert bad.returncode == 2
    assert "neither a file nor a partition of the world (two)" in bad.stderr
