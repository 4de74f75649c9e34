"""``import-map`` without an overlay: documented default starts, given starts, ``--free``.

The map is the lab of ``test_occupancy_map`` (two rooms and a door, 0.5 m cells, origin
(-3, 2)): its starts are worked out here by hand from the layout, not by the code.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from test_occupancy_map import LAB, paint, write_map

import surveillance_synth
from surveillance_synth.formats.world_file import load_world
from synth_testlib import run_cli

WORLDS = Path(surveillance_synth.__file__).parent / "worlds"

COLS = len(LAB[0])
#: The free cell nearest the grid's centre (row 2.5, column 4.5): cells (2, 5), (3, 4)
#: and (3, 5) are 0.71 cells from it, and (2, 5) comes first; its centre in metres.
AGENT = (2 * COLS + 5, "(-0.25, 3.75)")
#: The free cell farthest from (2, 5) in steps: (1, 1), 7 steps through the door.
TARGET = (1 * COLS + 1, "(-2.25, 4.25)")


def lab(tmp_path: Path, layout: list[str] = LAB) -> Path:
    return write_map(tmp_path, paint(layout, 2))


def test_without_an_overlay_the_default_starts_are_said_in_one_line(tmp_path: Path) -> None:
    out = tmp_path / "made" / "on the way" / "lab.yaml"  # its folders are made
    done = run_cli("import-map", lab(tmp_path), "--cell", "0.5", "-o", out)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) == 2
    assert lines[1] == (
        f"starts: agent {AGENT[1]} [the free cell nearest the map's centre], "
        f"target {TARGET[1]} [the free cell farthest from the agent]"
    )
    world = load_world(out)
    assert (world.grid.agent_start, world.grid.target_start) == (AGENT[0], TARGET[0])
    again = tmp_path / "again.yaml"
    assert run_cli("import-map", lab(tmp_path), "--cell", "0.5", "-o", again).returncode == 0
    assert again.read_bytes() == out.read_bytes()  # deterministic


def test_given_starts_are_taken_in_map_metres(tmp_path: Path) -> None:
    out = tmp_path / "world.yaml"
    done = run_cli(
        "import-map",
        lab(tmp_path),
        "--cell",
        "0.5",
        "-o",
        out,
        "--agent-start=-2.3,4.3",  # inside cell (1, 1): not its centre
        "--target-start",
        "1,2.6",  # cell (4, 8)
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[1] == (
        "starts: agent (-2.25, 4.25) [--agent-start], target (1.25, 2.75) [--target-start]"
    )
    world = load_world(out)
    assert (world.grid.agent_start, world.grid.target_start) == (1 * COLS + 1, 4 * COLS + 8)
    # only the target given: the agent at the free cell nearest the centre
    only = ("--target-start=-2.25,4.25",)
    done = run_cli("import-map", lab(tmp_path), "-o", out, "--cell", "0.5", *only)
    assert done.stdout.splitlines()[1].startswith(f"starts: agent {AGENT[1]} [the free cell")


@pytest.mark.parametrize(
    ("option", "value", "expected"),
    [
        ("--agent-start", "100,0", "--agent-start: (100, 0) is off the map"),
        ("--agent-start", "-2.75,4.75", "--agent-start: (-2.75, 4.75) is in a blocked cell"),
        ("--target-start", "0.5,3.8", "--target-start: (0.5, 3.8) is in a blocked cell"),
        ("--target-start", "1,x", "argument --target-start: expected X,Y in metres"),
        ("--agent-start", "1,2,3", "argument --agent-start: expected X,Y in metres"),
    ],
)
def test_a_bad_start_is_one_line_naming_its_option(
    tmp_path: Path, option: str, value: str, expected: str
) -> None:
    out = tmp_path / "w.yaml"
    done = run_cli("import-map", lab(tmp_path), "--cell", "0.5", "-o", out, f"{option}={value}")
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert expected in done.stderr, done.stderr
    assert not (tmp_path / "w.yaml").exists()


def test_a_target_the_agent_cannot_reach_is_refused_and_defaults_stay_in_one_room(
    tmp_path: Path,
) -> None:
    closed = [row[:4] + "#" + row[5:] if i == 3 else row for i, row in enumerate(LAB)]
    path = lab(tmp_path, closed)
    done = run_cli(
        "import-map", path, "--cell", "0.5", "-o", tmp_path / "w.yaml",
        "--agent-start=-0.25,3.75", "--target-start=-2.25,4.25",
    )  # fmt: skip
    assert done.returncode == 2 and "--target-start: (-2.25, 4.25) cannot be reached" in done.stderr
    # the right room (14 free cells) is larger than the left (12): both start there
    done = run_cli("import-map", path, "--cell", "0.5", "-o", tmp_path / "w.yaml")
    assert done.returncode == 0, done.stderr
    world = load_world(tmp_path / "w.yaml")
    right = {r * COLS + c for r in range(1, 5) for c in range(5, 9)}
    assert {world.grid.agent_start, world.grid.target_start} <= right


def test_free_lists_the_free_cells_by_row_in_metres_and_is_bounded(tmp_path: Path) -> None:
    done = run_cli("import-map", lab(tmp_path), "--cell", "0.5", "--free")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith("27 free cells of 0.5 m")
    # row 2 (y 3.75): columns 1-3, 5 and 8 (6 and 7 unknown, blocked)
    assert lines[1:] == [
        "y 4.25: x -2.25..-1.25, -0.25..1.25",
        "y 3.75: x -2.25..-1.25, -0.25, 1.25",
        "y 3.25: x -2.25..1.25",
        "y 2.75: x -2.25..-1.25, -0.25..1.25",
    ]
    tall = ["#.#"] * 130
    path = write_map(tmp_path, paint(tall, 1), name="tall")
    lines = run_cli("import-map", path, "--cell", "0.25", "--free").stdout.splitlines()
    assert len(lines) == 1 + 100 + 1
    assert lines[-1] == "... and 30 rows more (a larger --cell lists fewer)"


def test_no_output_and_no_free_is_one_line(tmp_path: Path) -> None:
    done = run_cli("import-map", lab(tmp_path), "--cell", "0.5")
    assert done.returncode == 2 and "--output: expected the world file" in done.stderr


def test_regions_makes_its_proof_folder_and_the_world_folder(tmp_path: Path) -> None:
    proofs, out = tmp_path / "a" / "proofs", tmp_path / "b" / "c" / "w.yaml"
    done = run_cli(
        "regions", WORLDS / "team_rooms.yaml", "--count", "2", "--candidates", "0",
        "--kstar", "--proof-dir", proofs, "-o", out, "--jobs", "1",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert out.is_file()
    assert {"region-a.game.json", "region-a.strategy.json"} <= {p.name for p in proofs.iterdir()}
