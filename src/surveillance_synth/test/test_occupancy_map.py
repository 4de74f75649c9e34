"""Nav2 / map_server maps made grid worlds: pixel classes, down-sampling, overlay, errors.

Every map here is drawn from a layout of cells (one character a cell), each cell painted
as ``n x n`` pixels of its class, so the expected world is the layout itself: the test
checks the imported world cell by cell against it.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.nav2_map import import_map, load_map
from surveillance_synth.formats.world_file import dump_world, load_world, parse_world
from synth_testlib import run_cli

#: Grey levels map_saver writes: free 254, occupied 0, unknown 205.
SHADE = {".": 254, "#": 0, "?": 205}

# a lab: two rooms joined by a door in row 3, an unknown patch (?) in the right room
LAB = [
    "##########",
    "#...#....#",
    "#...#.??.#",
    "#........#",
    "#...#....#",
    "##########",
]


def paint(layout: list[str], n: int, shade: dict[str, int] = SHADE) -> np.ndarray:
    """The image of a cell layout, ``n`` pixels a cell, row 0 at the top."""
    cells = np.array([[shade[ch] for ch in row] for row in layout], dtype=np.uint8)
    return np.kron(cells, np.ones((n, n), dtype=np.uint8))


def write_map(
    folder: Path,
    pixels: np.ndarray,
    *,
    name: str = "lab",
    fmt: str = "pgm",
    resolution: float = 0.25,
    origin: tuple[float, float] = (-3.0, 2.0),
    extra: str = "",
    mode: str = "L",
) -> Path:
    """A map_server pair: ``name.yaml`` and its image."""
    image = folder / f"{name}.{fmt}"
    Image.fromarray(pixels, mode=mode).save(image)
    yaml_path = folder / f"{name}.yaml"
    yaml_path.write_text(
        f"image: {image.name}\nresolution: {resolution}\n"
        f"origin: [{origin[0]}, {origin[1]}, 0.0]\n"
        f"negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n{extra}"
    )
    return yaml_path


def centre(
    row: int, col: int, rows: int, *, cell: float, origin: tuple[float, float]
) -> list[float]:
    """The map-frame centre of layout cell (row, col)."""
    return [origin[0] + (col + 0.5) * cell, origin[1] + (rows - 1 - row + 0.5) * cell]


def write_overlay(folder: Path, body: dict[str, Any]) -> Path:
    path = folder / "overlay.yaml"
    path.write_text(json.dumps({"format": "surveillance-overlay/1", **body}))
    return path


def lab_overlay(
    folder: Path, *, cell: float = 0.5, origin: tuple[float, float] = (-3.0, 2.0), **more: Any
) -> Path:
    rows = len(LAB)
    return write_overlay(
        folder,
        {
            "agent": {"start": centre(1, 1, rows, cell=cell, origin=origin), "may_stay": True},
            "target": {"start": centre(4, 8, rows, cell=cell, origin=origin), "may_stay": True},
            "labels": {"goal": [centre(4, 1, rows, cell=cell, origin=origin)]},
            **more,
        },
    )


def layout_of(world: Any) -> list[str]:
    grid = world.grid
    return [
        "".join("#" if r * grid.cols + c in grid.obstacles else "." for c in range(grid.cols))
        for r in range(grid.rows)
    ]


def blocked_layout(layout: list[str], unknown_free: bool = False) -> list[str]:
    bad = "#" if unknown_free else "#?"
    return ["".join("#" if ch in bad else "." for ch in row) for row in layout]


@pytest.mark.parametrize("fmt", ["pgm", "png"])
def test_a_map_becomes_the_world_it_shows_cell_by_cell(tmp_path: Path, fmt: str) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2), fmt=fmt)
    world, counts = import_map(map_yaml, lab_overlay(tmp_path), 0.5)
    assert layout_of(world) == blocked_layout(LAB)
    assert (world.cell_size, world.origin) == (0.5, (-3.0, 2.0))
    assert counts == {
        "pixels": 20 * 12,
        "blocked": sum(r.count("#") + r.count("?") for r in LAB),
        "unreachable": 0,
        "starts": counts["starts"],
    }
    assert counts["starts"].endswith("[overlay]") and "[overlay], target" in counts["starts"]
    cols = len(LAB[0])
    assert world.grid.agent_start == 1 * cols + 1
    assert world.grid.target_start == 4 * cols + 8
    assert world.grid.agent_labels["goal"] == {4 * cols + 1}


def test_negate_reads_white_as_occupied(tmp_path: Path) -> None:
    inverted = {ch: 255 - v for ch, v in SHADE.items()}
    map_yaml = write_map(tmp_path, paint(LAB, 2, inverted), fmt="png")
    text = map_yaml.read_text().replace("negate: 0", "negate: 1")
    map_yaml.write_text(text)
    world, _ = import_map(map_yaml, lab_overlay(tmp_path), 0.5)
    assert layout_of(world) == blocked_layout(LAB)
    # the same image read without negate is nearly all wall: the agent's start is blocked
    map_yaml.write_text(text.replace("negate: 1", "negate: 0"))
    with pytest.raises(InputError, match=r"agent\.start: .* is in a blocked cell"):
        import_map(map_yaml, lab_overlay(tmp_path), 0.5)


def test_unknown_space_is_blocked_unless_the_user_says_it_is_free(tmp_path: Path) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    world, _ = import_map(map_yaml, lab_overlay(tmp_path), 0.5, unknown_free=True)
    assert layout_of(world) == blocked_layout(LAB, unknown_free=True)
    assert layout_of(world) != blocked_layout(LAB)


def test_the_pixel_classes_follow_map_server_thresholds(tmp_path: Path) -> None:
    # p = (255 - x) / 255: x=89 gives p=0.651 > 0.65, occupied; x=90 gives 0.647 and
    # x=205 0.1961 > 0.196, unknown; x=206 gives 0.192 < 0.196, free
    values = np.array([[0, 89, 90, 205, 206, 255]], dtype=np.uint8)
    occupancy = load_map(write_map(tmp_path, values))
    assert occupancy.pixels.tolist() == [[100, 100, -1, -1, 0, 0]]


def test_raw_mode_reads_percent_values(tmp_path: Path) -> None:
    values = np.array([[0, 10, 19, 66, 100, 101, 255]], dtype=np.uint8)
    occupancy = load_map(write_map(tmp_path, values, extra="mode: raw\n"))
    assert occupancy.pixels.tolist() == [[0, 0, 0, 100, 100, -1, -1]]


def test_alpha_counts_in_trinary_and_makes_scale_unknown(tmp_path: Path) -> None:
    rgba = np.zeros((1, 3, 4), dtype=np.uint8)
    rgba[0, 0] = (255, 255, 255, 255)  # opaque white: free
    rgba[0, 1] = (255, 255, 255, 0)  # transparent white: trinary mean 0.75 -> p 0.25, unknown
    rgba[0, 2] = (0, 0, 0, 255)  # opaque black: occupied
    path = write_map(tmp_path, rgba, fmt="png", mode="RGBA")
    assert load_map(path).pixels.tolist() == [[0, -1, 100]]
    path.write_text(path.read_text() + "mode: scale\n")
    assert load_map(path).pixels.tolist() == [[0, -1, 100]]
    rgba[0, 1] = (255, 255, 255, 254)  # nearly opaque white
    path = write_map(tmp_path, rgba, fmt="png", mode="RGBA", extra="mode: scale\n")
    assert load_map(path).pixels.tolist() == [[0, -1, 100]]
    path.write_text(path.read_text().replace("mode: scale\n", ""))
    assert load_map(path).pixels.tolist() == [[0, 0, 100]]


def test_block_fraction_decides_a_partly_occupied_cell(tmp_path: Path) -> None:
    pixels = paint(LAB, 2)
    pixels[2 * 3, 2 * 2] = 0  # one of the four pixels of cell (3, 2) occupied
    map_yaml = write_map(tmp_path, pixels)
    overlay = lab_overlay(tmp_path)
    cell = 3 * len(LAB[0]) + 2
    for fraction, blocked in ((0.0, True), (0.2, True), (0.25, False), (0.5, False)):
        world, _ = import_map(map_yaml, overlay, 0.5, block_fraction=fraction)
        assert (cell in world.grid.obstacles) is blocked, fraction


def test_coarser_cells_close_a_corridor_and_drop_what_lies_beyond(tmp_path: Path) -> None:
    # at 0.25 m a one-pixel door in the wall of column 4 joins the rooms; at 0.5 m the
    # door's cell also holds wall pixels and closes
    pixels = paint(LAB, 2)
    pixels[2 * 3 : 2 * 3 + 2, 2 * 4 : 2 * 4 + 2] = 0
    pixels[2 * 3, 2 * 4 : 2 * 4 + 2] = 254  # the door: the top pixel row of cell (3, 4)
    map_yaml = write_map(tmp_path, pixels)
    fine = write_overlay(
        tmp_path,
        {
            "agent": {"start": centre(1, 1, 6, cell=0.5, origin=(-3.0, 2.0))},
            "target": {"start": centre(1, 2, 6, cell=0.5, origin=(-3.0, 2.0))},
        },
    )
    world_fine, counts_fine = import_map(map_yaml, fine, 0.25)
    world_coarse, counts_coarse = import_map(map_yaml, fine, 0.5)
    assert counts_fine["unreachable"] == 0
    right_room = sum(row[5:].count(".") for row in LAB)  # its two '?' cells are blocked
    assert counts_coarse["unreachable"] == right_room
    assert all(r * 10 + c in world_coarse.grid.obstacles for r in range(6) for c in range(5, 10))
    assert len(world_fine.grid.free) > 4 * len(world_coarse.grid.free)
    far = write_overlay(
        tmp_path,
        {
            "agent": {"start": centre(1, 1, 6, cell=0.5, origin=(-3.0, 2.0))},
            "target": {"start": centre(4, 8, 6, cell=0.5, origin=(-3.0, 2.0))},
        },
    )
    with pytest.raises(InputError, match="agent cannot reach the target"):
        import_map(map_yaml, far, 0.5)


def test_a_map_whose_size_is_not_a_whole_number_of_cells_pads_with_blocked_cells(
    tmp_path: Path,
) -> None:
    pixels = paint(LAB, 2)[:, :19]  # the last column of pixels cut
    world, _ = import_map(write_map(tmp_path, pixels), lab_overlay(tmp_path), 0.5)
    assert layout_of(world) == blocked_layout(LAB)  # that column was wall anyway
    pixels = paint(["...", "..."], 2)[1:, :]  # 3 pixel rows: the top cell row is half outside
    map_yaml = write_map(tmp_path, pixels, name="small", origin=(0.0, 0.0))
    overlay = write_overlay(
        tmp_path, {"agent": {"start": [0.25, 0.25]}, "target": {"start": [1.25, 0.25]}}
    )
    world, _ = import_map(map_yaml, overlay, 0.5)
    assert layout_of(world) == ["###", "..."]


def test_overlay_regions_labels_partitions_and_sensor_in_metres(tmp_path: Path) -> None:
    origin = (10.0, -5.0)
    map_yaml = write_map(tmp_path, paint(LAB, 4), origin=origin, resolution=0.25)
    rows, cols = len(LAB), len(LAB[0])
    left = {"box": [[origin[0], origin[1]], [origin[0] + 4.0, origin[1] + 6.0]]}
    overlay = lab_overlay(
        tmp_path,
        cell=1.0,
        origin=origin,
        sensor={"range": 3.0},
        target_labels={"den": [left]},
        target_may_not_enter=[centre(3, 4, rows, cell=1.0, origin=origin)],
        partitions={"rooms": [[left]]},
        spec="G p20 & GF goal",
        name="lab-1m",
    )
    world, _ = import_map(map_yaml, overlay, 1.0)
    grid = world.grid
    left_cells = {r * cols + c for r in range(rows) for c in range(4) if LAB[r][c] == "."}
    assert grid.target_labels["den"] == left_cells
    assert grid.target_forbidden == {3 * cols + 4}
    assert grid.sensor_range == 3.0
    assert (world.spec, grid.name, world.origin) == ("G p20 & GF goal", "lab-1m", origin)
    blocks = sorted(len(b) for b in world.partitions["rooms"].to_lists())
    assert blocks == sorted([len(left_cells), len(grid.free) - len(left_cells)])
    # the written world reads back as the same world, geometry included
    again = parse_world(dump_world(world), "again.yaml")
    assert again.grid == grid
    assert (again.cell_size, again.origin, again.spec) == (1.0, origin, world.spec)
    assert again.partitions["rooms"].blocks == world.partitions["rooms"].blocks


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda m, o: m.write_text(m.read_text().replace("0.0]", "0.5]")), "rotated map"),
        (
            lambda m, o: m.write_text(m.read_text().replace("image: lab.pgm", "image: gone.pgm")),
            "cannot read map image",
        ),
        (
            lambda m, o: (m.parent / "lab.pgm").write_bytes(b"P5\n4 4\n255\n\x00"),
            "cannot be decoded",
        ),
        (
            lambda m, o: (m.parent / "lab.pgm").write_bytes(b"GIF89a" + bytes(40)),
            "expected PGM/PPM, PNG, BMP|cannot be decoded",
        ),
        (
            lambda m, o: m.write_text(m.read_text().replace("resolution: 0.25", "resolution: -1")),
            "resolution: expected a number",
        ),
        (
            lambda m, o: m.write_text(
                m.read_text().replace("free_thresh: 0.196", "free_thresh: 0.9")
            ),
            "must be below occupied_thresh",
        ),
        (lambda m, o: m.write_text(m.read_text() + "mode: fancy\n"), "mode: expected one of"),
        (
            lambda m, o: m.write_text(m.read_text().replace("negate: 0", "negate: 2")),
            "negate: expected",
        ),
        (
            lambda m, o: o.write_text(o.read_text().replace("surveillance-overlay/1", "x")),
            "format: expected",
        ),
        (
            lambda m, o: o.write_text(o.read_text().replace('"labels"', '"lables"')),
            "unknown field 'lables'",
        ),
        (lambda m, o: o.write_text(o.read_text().replace("[-2.25", "[99.0")), "off the map"),
        (lambda m, o: o.write_text(o.read_text().replace('"goal"', '"p3"')), "not a label name"),
    ],
    ids=[
        "yaw",
        "missing-image",
        "truncated-image",
        "gif",
        "resolution",
        "thresholds",
        "mode",
        "negate",
        "overlay-format",
        "overlay-key",
        "off-map",
        "label-name",
    ],
)
def test_bad_maps_and_overlays_are_one_line_naming_the_field(
    tmp_path: Path, change: Any, message: str
) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    overlay = lab_overlay(tmp_path)
    change(map_yaml, overlay)
    with pytest.raises(InputError, match=message) as caught:
        import_map(map_yaml, overlay, 0.5)
    assert "\n" not in str(caught.value)


def test_huge_and_deep_images_are_refused_before_decoding(tmp_path: Path) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    Image.new("L", (9000, 9000), 254).save(tmp_path / "lab.png")
    map_yaml.write_text(map_yaml.read_text().replace("lab.pgm", "lab.png"))
    with pytest.raises(InputError, match="9000x9000 pixels, at most"):
        load_map(map_yaml)
    Image.fromarray(np.full((4, 4), 0.5, dtype=np.float32)).save(tmp_path / "lab.tiff")
    map_yaml.write_text(map_yaml.read_text().replace("lab.png", "lab.tiff"))
    with pytest.raises(InputError, match="is TIFF, expected PGM/PPM, PNG, BMP"):
        load_map(map_yaml)


def pgm16(path: Path, values: np.ndarray, maxval: int) -> None:
    """A binary PGM of 16-bit samples (big-endian, as the format says), written by hand
    so that any maxval can be tried."""
    head = f"P5\n{values.shape[1]} {values.shape[0]}\n{maxval}\n".encode()
    path.write_bytes(head + values.astype(">u2").tobytes())


def test_16_bit_grey_maps_are_read_on_their_own_scale(tmp_path: Path) -> None:
    """A 16-bit PGM (any maxval) or PNG is classed by its value over its maxval, as
    map_server's reader does, not clipped to 8 bits."""
    # shade v/maxval; p = 1 - shade is above 0.65 for v <= 22937 (0.35 * 65535 = 22937.25)
    # and below 0.196 for v >= 52691 (0.804 * 65535 = 52690.1)
    full = np.array([[0, 22937, 22938, 52690, 52691, 65535]])
    want = [[100, 100, -1, -1, 0, 0]]
    pgm16(tmp_path / "lab.pgm", full, 65535)
    map_yaml = write_map(tmp_path, np.zeros((1, 1), dtype=np.uint8), fmt="bmp")
    map_yaml.write_text(map_yaml.read_text().replace("lab.bmp", "lab.pgm"))
    assert load_map(map_yaml).pixels.tolist() == want
    # maxval 1023: 0.35 * 1023 = 358.05 and 0.804 * 1023 = 822.5
    pgm16(tmp_path / "lab.pgm", np.array([[0, 358, 359, 822, 823, 1023]]), 1023)
    assert load_map(map_yaml).pixels.tolist() == want
    Image.fromarray(full.astype(np.uint16)).save(tmp_path / "lab.png")
    map_yaml.write_text(map_yaml.read_text().replace("lab.pgm", "lab.png"))
    assert load_map(map_yaml).pixels.tolist() == want
    raw = map_yaml.read_text() + "mode: raw\n"
    map_yaml.write_text(raw)  # percent round(255 v / 65535): 19 free, 20-65 unknown, 66 occupied
    percents = np.array([[0, 4883, 5140, 16705, 16962, 25700, 25957]], dtype=np.uint16)
    Image.fromarray(percents).save(tmp_path / "lab.png")
    assert load_map(map_yaml).pixels.tolist() == [[0, 0, -1, -1, 100, 100, -1]]


def test_a_16_bit_map_becomes_the_same_world_as_its_8_bit_twin(tmp_path: Path) -> None:
    eight = tmp_path / "eight"
    sixteen = tmp_path / "sixteen"
    eight.mkdir()
    sixteen.mkdir()
    pixels = paint(LAB, 2)
    world8, counts8 = import_map(write_map(eight, pixels), lab_overlay(eight), 0.5)
    map_yaml = write_map(sixteen, pixels)
    pgm16(sixteen / "lab.pgm", pixels.astype(np.uint32) * 257, 65535)
    world16, counts16 = import_map(map_yaml, lab_overlay(sixteen), 0.5)
    assert layout_of(world16) == layout_of(world8) == blocked_layout(LAB)
    assert counts16 == counts8


def test_a_cell_that_is_not_a_whole_number_of_pixels_is_refused(tmp_path: Path) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    with pytest.raises(InputError, match=r"whole multiple of the map's resolution 0\.25"):
        import_map(map_yaml, lab_overlay(tmp_path), 0.3)


def test_import_map_writes_a_world_that_solves_as_the_map_does(tmp_path: Path) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    overlay = lab_overlay(tmp_path, spec="G p30 & GF goal")
    out = tmp_path / "world.yaml"
    proc = run_cli(
        "import-map", map_yaml, "--overlay", overlay, "--cell", "0.5", "-o", out, "--json"
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    world = load_world(out)
    assert layout_of(world) == blocked_layout(LAB)
    assert summary["free_cells"] == len(world.grid.free)
    assert (summary["origin"], summary["cell_size"]) == ([-3.0, 2.0], 0.5)
    direct = run_cli("solve", map_yaml, "--overlay", overlay, "--cell", "0.5", "--json")
    via_world = run_cli("solve", out, "--json")
    assert direct.returncode == via_world.returncode == 0, direct.stderr + via_world.stderr
    a, b = json.loads(direct.stdout), json.loads(via_world.stdout)
    assert a["realizable"] is b["realizable"] is True
    assert (a["iterations"], a["partition_size"]) == (b["iterations"], b["partition_size"])
    exported = run_cli("export", map_yaml, "--overlay", overlay, "--cell", "0.5")
    assert exported.stdout == run_cli("export", out).stdout


def test_a_map_given_without_its_overlay_says_so(tmp_path: Path) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    proc = run_cli("solve", map_yaml, "--spec", "G p5")
    assert proc.returncode == 2
    assert "a map_server map, not a world: give its overlay" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


# -- red team (a helper's pass over the import; each is one of its findings) ---------------

BIG = "9" * 400  # an integer no float holds


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda m, o: m.write_text(
                m.read_text().replace("resolution: 0.25", f"resolution: {BIG}")
            ),
            "resolution: expected a number",
        ),
        (
            lambda m, o: m.write_text(
                m.read_text().replace("[-3.0, 2.0, 0.0]", f"[{BIG}, 2.0, 0.0]")
            ),
            "origin: expected",
        ),
        (
            lambda m, o: m.write_text(m.read_text().replace("0.65", BIG)),
            "occupied_thresh: expected",
        ),
        (
            lambda m, o: o.write_text(o.read_text().replace("[-2.25", f"[{BIG}")),
            "expected \\[x, y\\] in metres",
        ),
        (
            lambda m, o: m.write_text(
                m.read_text().replace("image: lab.pgm", 'image: "lab\\0.pgm"')
            ),
            "NUL character",
        ),
        (lambda m, o: (m.parent / "lab.pgm").write_bytes(b""), "is not an image"),
    ],
    ids=[
        "big-resolution",
        "big-origin",
        "big-threshold",
        "big-point",
        "nul-name",
        "empty-image",
    ],
)
def test_red_team_inputs_are_one_line(tmp_path: Path, change: Any, message: str) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    overlay = lab_overlay(tmp_path)
    change(map_yaml, overlay)
    proc = run_cli(
        "import-map", map_yaml, "--overlay", overlay, "--cell", "0.5", "-o", tmp_path / "w.yaml"
    )
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert re.search(message, proc.stderr), proc.stderr
    assert not (tmp_path / "w.yaml").exists()


@pytest.mark.parametrize("cell", ["1e5", "1e300", "0.0005"])
def test_a_cell_far_larger_or_smaller_than_the_map_is_refused_without_allocating(
    tmp_path: Path, cell: str
) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    if cell == "0.0005":
        map_yaml.write_text(map_yaml.read_text().replace("resolution: 0.25", "resolution: 0.0005"))
    proc = run_cli(
        "import-map",
        map_yaml,
        "--overlay",
        lab_overlay(tmp_path),
        "--cell",
        cell,
        "-o",
        tmp_path / "w.yaml",
    )
    assert proc.returncode == 2 and "--cell" in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_a_world_with_a_huge_geometry_number_is_one_line(tmp_path: Path) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    world, _ = import_map(map_yaml, lab_overlay(tmp_path), 0.5)
    path = tmp_path / "w.yaml"
    path.write_text(dump_world(world).replace("cell_size: 0.5", f"cell_size: {BIG}"))
    proc = run_cli("export", path)
    assert proc.returncode == 2 and "geometry.cell_size" in proc.stderr, proc.stderr


def test_yaml_1_2_and_json_exponent_numbers_are_numbers(tmp_path: Path) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    map_yaml.write_text(
        map_yaml.read_text()
        .replace("resolution: 0.25", "resolution: 25e-2")
        .replace("[-3.0, 2.0, 0.0]", "[-3e+00, 2e0, 0.0]")
    )
    world, _ = import_map(map_yaml, lab_overlay(tmp_path), 0.5)
    assert (world.cell_size, world.origin) == (0.5, (-3.0, 2.0))
    assert layout_of(world) == blocked_layout(LAB)


def test_overlapping_partition_blocks_and_non_name_keys_are_refused(tmp_path: Path) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    box = {"box": [[-3.0, 2.0], [-1.0, 5.0]]}
    overlay = lab_overlay(tmp_path, partitions={"rooms": [[box], [box]]})
    with pytest.raises(InputError, match="in an earlier block too"):
        import_map(map_yaml, overlay, 0.5)
    overlay.write_text(overlay.read_text().replace('"rooms"', '"x"') + "\n")
    text = overlay.read_text().replace('"format"', '[1, 2]: 3, "format"', 1)
    overlay.write_text(text)
    with pytest.raises(InputError, match="expected names as keys"):
        import_map(map_yaml, overlay, 0.5)


def test_a_region_error_points_at_the_region_not_the_list(tmp_path: Path) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    overlay = tmp_path / "overlay.yaml"
    overlay.write_text(
        "format: surveillance-overlay/1\n"
        "agent: {start: [-2.25, 4.25]}\n"
        "target: {start: [1.25, 2.75]}\n"
        "labels:\n"
        "  goal:\n"
        "    - [-2.25, 4.25]\n"
        "    - [99.0, 99.0]\n"
    )
    with pytest.raises(InputError, match=r"overlay\.yaml:7:7: labels\.goal\[1\]: .* off the map"):
        import_map(map_yaml, overlay, 0.5)


def test_unknown_map_keys_give_one_warning_and_none_when_the_map_is_refused(tmp_path: Path) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    junk = "".join(f"junk{i}: 1\n" for i in range(50))
    map_yaml.write_text(map_yaml.read_text() + junk)
    overlay = lab_overlay(tmp_path)
    ok = run_cli(
        "import-map", map_yaml, "--overlay", overlay, "--cell", "0.5", "-o", tmp_path / "w.yaml"
    )
    assert ok.returncode == 0, ok.stderr
    assert len(ok.stderr.strip().splitlines()) == 1 and "and 47 more" in ok.stderr
    map_yaml.write_text(map_yaml.read_text().replace("resolution: 0.25\n", ""))
    bad = run_cli(
        "import-map", map_yaml, "--overlay", overlay, "--cell", "0.5", "-o", tmp_path / "w.yaml"
    )
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr


def test_many_boxes_pick_exactly_the_cells_whose_centres_they_hold(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    free = set(import_map(map_yaml, lab_overlay(tmp_path), 0.5)[0].grid.free)
    rows, cols = len(LAB), len(LAB[0])

    def held(box: list[list[float]]) -> set[int]:
        (x0, y0), (x1, y1) = box
        out = set()
        for cell in free:
            x, y = centre(*divmod(cell, cols), rows, cell=0.5, origin=(-3.0, 2.0))
            if min(x0, x1) <= x <= max(x0, x1) and min(y0, y1) <= y <= max(y0, y1):
                out.add(cell)
        return out

    corners = rng.uniform([-3.5, 1.5, -3.5, 1.5], [2.5, 5.5, 2.5, 5.5], (300, 4))
    boxes = [[[float(a), float(b)], [float(c), float(d)]] for a, b, c, d in corners]
    boxes = [b for b in boxes if held(b)]  # a box holding no free centre is refused
    assert len(boxes) > 100
    overlay = lab_overlay(tmp_path, target_labels={"zone": [{"box": b} for b in boxes]})
    world, _ = import_map(map_yaml, overlay, 0.5)
    assert world.grid.target_labels["zone"] == set().union(*(held(b) for b in boxes))


def test_a_sensor_range_that_rounds_to_no_cells_is_refused(tmp_path: Path) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 8))  # 2 m cells of 8 pixels
    overlay = lab_overlay(tmp_path, cell=2.0, sensor={"range": 4.9e-324})
    with pytest.raises(InputError, match=r"sensor\.range: .* too small"):
        import_map(map_yaml, overlay, 2.0)
    overlay = lab_overlay(tmp_path, cell=2.0, sensor={"range": 1e-300})
    world, _ = import_map(map_yaml, overlay, 2.0)  # tiny but a number of cells
    assert world.grid.sensor_range == 5e-301


@pytest.mark.parametrize("victim", ["map", "image", "overlay", "link to the map"])
def test_import_map_refuses_to_write_over_its_own_inputs(tmp_path: Path, victim: str) -> None:
    """``-o`` naming the map YAML, its image or the overlay (by inode) is one line, exit 2."""
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    overlay = lab_overlay(tmp_path)
    image = tmp_path / "lab.pgm"
    target = {"map": map_yaml, "image": image, "overlay": overlay}.get(victim)
    if target is None:
        target = tmp_path / "alias.yaml"
        target.symlink_to(map_yaml)
    before = {p: p.read_bytes() for p in (map_yaml, image, overlay)}
    proc = run_cli("import-map", map_yaml, "--overlay", overlay, "--cell", "0.5", "-o", target)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "--output" in lines[0] and "one of this command's inputs" in lines[0]
    assert {p: p.read_bytes() for p in before} == before
    assert sorted(q.name for q in tmp_path.iterdir()) == sorted(
        [p.name for p in before] + (["alias.yaml"] if victim == "link to the map" else [])
    )


def test_import_map_escapes_control_characters_of_the_output_path(tmp_path: Path) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    out = tmp_path / "w\x1b[31m\x07.yaml"
    proc = run_cli(
        "import-map", map_yaml, "--overlay", lab_overlay(tmp_path), "--cell", "0.5", "-o", out
    )
    assert proc.returncode == 0, proc.stderr
    assert out.is_file()
    assert "\x1b" not in proc.stdout and "\x07" not in proc.stdout
    assert "\\x1b[31m\\x07.yaml" in proc.stdout


def test_an_overlay_names_regions_in_metres_and_the_rest_joins_the_nearest(
    tmp_path: Path,
) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    overlay = lab_overlay(
        tmp_path,
        regions={
            "a": [{"box": [[-2.6, 2.0], [-1.1, 5.0]]}],
            "b": [{"box": [[-0.6, 2.0], [2.0, 5.0]]}],
        },
    )
    world, _ = import_map(map_yaml, overlay, 0.5)
    cols = world.grid.cols
    assert sorted(world.regions) == ["a", "b"]
    assert sorted(c for r in world.regions.values() for c in r) == world.grid.free
    door = 3 * cols + 4  # in no box: its first neighbour reached is region a's
    assert door in world.regions["a"]
    assert all(c % cols <= 4 for c in world.regions["a"])
    assert all(c % cols >= 5 for c in world.regions["b"])
    again = parse_world(dump_world(world), "again.yaml")
    assert again.regions == world.regions


@pytest.mark.parametrize(
    ("regions", "expected"),
    [
        ({"ab": [[-2.25, 4.25]]}, "is not one letter or digit"),
        ({"a": [{"box": [[-3, 2], [2, 5]]}], "b": [[-2.25, 4.25]]}, "in an earlier region too"),
        ({"a": [{"box": [[50, 50], [60, 60]]}]}, "regions.a"),
    ],
)
def test_bad_overlay_regions_are_one_line(
    tmp_path: Path, regions: dict[str, Any], expected: str
) -> None:
    map_yaml = write_map(tmp_path, paint(LAB, 2))
    with pytest.raises(InputError) as caught:
        import_map(map_yaml, lab_overlay(tmp_path, regions=regions), 0.5)
    assert expected in str(caught.value) and "\n" not in str(caught.value)
