"""The report's pictures and summary, drawn from a hand-made run and from a bag of it.

Frames are checked pixel by pixel at known places (a cell's shade pixel, a marker's
middle, the legend's swatches) against the colours of the report's palette. The files
:func:`report.write_report` writes are read back by their bytes (PNG and GIF
signatures) and decoded with Pillow: the frames' pixels, the GIF's frame count, frame
times, loop and pixels, the plot's size and colours.
"""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from report_testlib import at, colours, decision, rgb

from surveillance_msgs_py import topics
from surveillance_msgs_py.grid import GridGeometry
from surveillance_sim.recording.bag import read_bag
from surveillance_sim.report import cli as report
from surveillance_sim.report import frames as report_frames
from surveillance_sim.report import palette as report_palette
from surveillance_sim.report import plot as report_plot
from surveillance_sim.report import run as report_run
from surveillance_sim.report.summary import longest_gap, summarize
from synth_testlib import files_under, one_line_refusal, run_module

PNG = b"\x89PNG\r\n\x1a\n"
PX = 12


def small_run() -> report_run.Run:
    """A 3x4 grid, two steps, by hand; cell 5 is an obstacle."""
    run = report_run.Run(GridGeometry(3, 4), frozenset({5}))
    run.agent = {0: 0, 1: 1}
    run.waypoint = {0: 1, 1: 2}
    run.seen = {0: None, 1: 6}
    run.truth = {0: 9, 1: 6}
    run.exact = {0: frozenset({3, 7, 11}), 1: frozenset({6})}
    run.abstract = {0: frozenset({2, 3, 7, 10, 11}), 1: frozenset({6, 7})}
    run.executor = {
        0: decision(0, agent=0, waypoint=1, exact=3, unknown=3, abstract=5),
        1: decision(1, agent=1, waypoint=2, exact=1, unknown=0, abstract=2, goal=1),
    }
    run.sim = {0: {"step": "0", "agent": "0"}, 1: {"step": "1", "agent": "1", "done": "True"}}
    return run


def test_a_frame_shades_exactly_the_beliefs_and_marks_agent_waypoint_and_target() -> None:
    run = small_run()
    painter = report_frames.FramePainter(run, PX)
    lay = painter.layout
    for step in (0, 1):
        img = painter.frame(step)
        assert img.mode == "P" and img.size == lay.size
        pixels = rgb(img)
        shade = {cell: at(pixels, lay.shade_pixel(cell)) for cell in range(12)}
        assert {c for c, v in shade.items() if v == report_palette.EXACT} == run.exact[step]
        only = run.abstract[step] - run.exact[step]
        assert {c for c, v in shade.items() if v == report_palette.ABSTRACT} == only
        assert {c for c, v in shade.items() if v == report_palette.OBSTACLE} == {5}
        assert {c for c, v in shade.items() if v == report_palette.WHITE} == (
            set(range(12)) - run.abstract[step] - {5}
        )
        y, x = lay.cell_box(run.agent[step])
        assert at(pixels, (y + PX // 2, x + PX // 2)) == report_palette.AGENT
        y, x = lay.cell_box(run.waypoint[step])  # an outline a pixel or so inside the cell
        inset = max(2, PX // 8)
        assert at(pixels, (y + inset, x + PX // 2)) == report_palette.AGENT
        assert at(pixels, (y + PX // 2, x + PX // 2)) != report_palette.AGENT
    y, x = lay.cell_box(6)
    assert at(rgb(painter.frame(1)), (y + PX // 2, x + PX // 2)) == report_palette.TARGET
    assert at(rgb(painter.frame(0)), (y + PX // 2, x + PX // 2)) != report_palette.TARGET
    # the unseen target's true cell (9) only with truth, as an outline over the shading
    y, x = lay.cell_box(9)
    plain = rgb(painter.frame(0))
    shown = rgb(report_frames.render_frame(run, 0, PX, truth=True))
    truth_lay = report_frames.FramePainter(run, PX, truth=True).layout
    ty, tx = truth_lay.cell_box(9)
    assert report_palette.TARGET not in colours(
        plain[:, : lay.legend_left]
    )  # the grid, not the legend
    assert at(shown, (ty + PX // 4 + 1, tx + PX // 4 + 1)) == report_palette.TARGET  # the corner
    assert at(shown, (ty + PX // 2, tx + PX // 2)) == report_palette.WHITE  # hollow
    assert at(shown, truth_lay.shade_pixel(9)) == at(plain, lay.shade_pixel(9))


def test_the_edge_of_the_abstract_belief_runs_between_free_cells_only() -> None:
    run = small_run()
    lay = report_frames.FramePainter(run, PX).layout
    pixels = rgb(report_frames.render_frame(run, 1, PX))  # γ = {6, 7}: row 1, columns 2 and 3
    y, x = lay.cell_box(6)
    # 2 | 6 and 10 | 6 (free cells out of γ above and below)
    assert at(pixels, (y, x + PX // 2)) == report_palette.EDGE
    assert at(pixels, (y + PX, x + PX // 2)) == report_palette.EDGE
    # 5 | 6: an obstacle beside γ, nothing to tell; 7 | border: nothing either
    assert at(pixels, (y + PX // 2 + 2, x)) == report_palette.GRID
    y7, x7 = lay.cell_box(7)
    assert at(pixels, (y7 + PX // 2 + 2, x7 + PX)) == report_palette.GRID
    # no γ, no edge (the legend's swatch keeps the colour)
    run.abstract[1] = frozenset()
    frame = rgb(report_frames.render_frame(run, 1, PX))
    assert report_palette.EDGE not in colours(frame[:, : lay.legend_left])
    assert report_palette.EDGE in colours(frame[:, lay.legend_left :])


def test_the_partition_blocks_come_from_the_abstract_beliefs_and_are_drawn() -> None:
    run = small_run()
    # γ {2, 3, 7, 10, 11} at step 0 and {6, 7} at step 1: cells in the same beliefs
    blocks = run.blocks()
    groups: dict[int, set[int]] = {}
    for cell, block in enumerate(blocks):
        groups.setdefault(block, set()).add(cell)
    assert sorted(map(sorted, groups.values())) == [[0, 1, 4, 8, 9], [2, 3, 10, 11], [5], [6], [7]]
    assert blocks[5] == -1
    lay = report_frames.FramePainter(run, PX).layout
    pixels = rgb(report_frames.render_frame(run, 1, PX))  # γ = {6, 7}: the block lines show
    middle = PX // 2 + 2

    def between(a: int, b: int) -> tuple[int, ...]:
        """The grid line's pixel halfway along cells a and b (b right of or below a)."""
        (ya, xa), (yb, xb) = lay.cell_box(a), lay.cell_box(b)
        return at(pixels, (yb, xa + middle) if xa == xb else (ya + middle, xb))

    assert between(1, 2) == between(9, 10) == report_palette.BLOCK  # A | B, outside γ
    assert between(6, 7) == report_palette.BLOCK  # C | D, both in γ
    assert between(0, 1) == between(2, 3) == between(0, 4) == report_palette.GRID  # one block
    assert between(1, 5) == between(4, 5) == report_palette.GRID  # an obstacle: nothing to tell
    assert between(3, 7) == report_palette.EDGE  # γ's edge goes over the block line
    assert at(pixels, lay.shade_pixel(7)) == report_palette.ABSTRACT


def test_labelled_cells_are_where_the_label_held_and_get_a_corner_in_its_colour() -> None:
    run = small_run()
    assert run.atoms() == ["p3", "goal"]
    assert run.label_cells() == {"goal": frozenset({2})}  # the waypoint when it held
    goal = report_frames.label_color(run.atoms(), "goal")
    assert goal == report_palette.PREDICATES[1]  # the goal's row in the plot has it too
    lay = report_frames.FramePainter(run, PX).layout
    for step in (0, 1):
        pixels = rgb(report_frames.render_frame(run, step, PX))
        y, x = lay.cell_box(2)
        assert at(pixels, (y + 1, x + 1)) == goal
        assert at(pixels, lay.shade_pixel(2)) != goal
        for cell in set(range(12)) - {2}:
            y, x = lay.cell_box(cell)
            assert at(pixels, (y + 1, x + 1)) != goal, cell
    run.executor[1]["holds:goal"] = "False"
    assert run.label_cells() == {"goal": frozenset()}
    run.executor[1]["holds:!goal"] = "True"
    assert "!goal" not in run.label_cells()  # a negated label says nothing of a cell


#: What the legend must say: marker, the colour the frames use for it, a word of its text.
LEGEND = [
    ("fill", report_palette.OBSTACLE, "obstacle"),
    ("fill", report_palette.EXACT, "exact"),
    ("fill", report_palette.ABSTRACT, "abstract"),
    ("edge", report_palette.EDGE, "edge"),
    ("block", report_palette.BLOCK, "block"),
    ("agent", report_palette.AGENT, "agent"),
    ("waypoint", report_palette.AGENT, "next"),
    ("target", report_palette.TARGET, "seen"),
    ("label", report_palette.PREDICATES[1], "goal"),
    ("truth", report_palette.TARGET, "unseen"),
]


def test_the_legend_shows_each_colour_and_marker_beside_its_words() -> None:
    run = small_run()
    for truth in (False, True):
        lay = report_frames.FramePainter(run, PX, truth=truth).layout
        pixels = rgb(report_frames.render_frame(run, 0, PX, truth=truth))
        expected = [e for e in LEGEND if truth or e[0] != "truth"]
        assert len(lay.legend) == len(expected)
        middle = report_palette.SWATCH // 2
        for i, ((kind, color, word), (got_kind, _, words)) in enumerate(
            zip(expected, lay.legend, strict=True)
        ):
            assert got_kind == kind and word in words, (kind, words)
            y, x = lay.grid_top + i * report_palette.LINE_PX, lay.legend_left
            if kind in ("fill", "edge", "block", "agent", "target"):
                assert at(pixels, (y + middle, x + middle)) == color, kind
            elif kind == "label":
                assert at(pixels, (y + 2, x + 2)) == color
            else:  # outlines: hollow
                assert at(pixels, (y + middle, x + middle)) == report_palette.WHITE, kind
                assert color in {
                    at(pixels, (y + middle, x + k)) for k in range(report_palette.SWATCH)
                }
            if kind == "edge":  # the edge, then a cell of the abstract belief
                assert at(pixels, (y + middle, x + middle + 2)) == report_palette.ABSTRACT
            text = pixels[y : y + report_palette.LINE_PX, x + report_palette.SWATCH : lay.width]
            assert (text == report_palette.INK).all(axis=2).sum() > 20, kind  # the words are there


def caption_ink_rows(pixels: np.ndarray, lay: report_frames.FrameLayout) -> list[int]:
    """For each caption line, the number of ink pixels in its band."""
    bands = []
    for i in range(lay.caption_lines):
        y = report_palette.MARGIN + i * report_palette.LINE_PX
        bands.append(
            int((pixels[y : y + report_palette.LINE_PX] == report_palette.INK).all(axis=2).sum())
        )
    return bands


def test_the_caption_stays_at_its_size_on_a_small_map_and_wraps_on_a_tiny_one() -> None:
    run = report_run.Run(GridGeometry(5, 5), frozenset({12}))
    run.sim = {k: {"step": str(k)} for k in range(1001)}
    run.exact = {1000: frozenset({0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10})}
    run.abstract = {1000: frozenset(range(12))}
    lay = report_frames.FramePainter(run, 16).layout
    words = report_frames.caption_words(1000, 11, 12)
    lines = report_frames.wrap(words, lay.width - 2 * report_palette.MARGIN)
    assert lay.width >= 5 * 16 + 1 and lay.caption_lines == len(lines)
    for line in lines:
        used = sum(report_frames.text_px(w) for w in line) + report_palette.WORD_GAP * (
            len(line) - 1
        )
        assert used <= lay.width - 2 * report_palette.MARGIN
    frame = report_frames.render_frame(run, 1000, 16)
    pixels = rgb(frame)
    assert all(n > 30 for n in caption_ink_rows(pixels, lay))
    # the last phrase's ink ends inside the canvas, not clipped at its edge
    assert not (pixels[:, -report_palette.MARGIN :] == report_palette.INK).all(axis=2).any()
    assert report_frames.font().size == report_palette.FONT_PX
    # a single cell at 4 px: the caption takes more lines, the frame grows, nothing shrinks
    tiny = report_run.Run(GridGeometry(1, 1), frozenset())
    tiny.sim = {0: {"step": "0"}, 10**7: {"step": str(10**7)}}
    tiny_lay = report_frames.FramePainter(tiny, 4).layout
    assert tiny_lay.caption_lines > lay.caption_lines == 1
    assert (
        tiny_lay.grid_top
        == report_palette.MARGIN * 2 + tiny_lay.caption_lines * report_palette.LINE_PX
    )
    tiny_pixels = rgb(report_frames.render_frame(tiny, 10**7, 4))
    assert all(n > 10 for n in caption_ink_rows(tiny_pixels, tiny_lay))


def test_wrapping_never_needs_more_lines_for_narrower_phrases() -> None:
    wide = report_frames.caption_words(88888, 888, 888)
    for width in range(40, 400, 7):
        most = len(report_frames.wrap(wide, width))
        for step, n in ((0, 0), (7, 3), (1234, 56), (88888, 888)):
            assert len(report_frames.wrap(report_frames.caption_words(step, n, n), width)) <= most


def test_gif_bytes_refuses_no_frames() -> None:
    with pytest.raises(ValueError, match="no frames"):
        report_frames.gif_bytes([], 10)


def test_the_plot_is_a_png_of_its_size_with_the_series_the_threshold_and_predicates() -> None:
    data = report_plot.render_plot(small_run())
    assert data.startswith(PNG)
    img = Image.open(io.BytesIO(data))
    assert img.format == "PNG" and img.size == (720, 320)
    colors = colours(rgb(img))
    wanted = {
        report_palette.THRESHOLD,
        report_palette.EXACT,
        report_palette.AGENT,
        report_palette.UNKNOWN,
    }
    assert wanted | set(report_palette.PREDICATES[:2]) <= colors
    # no threshold and no predicates: only the series
    run = small_run()
    for values in run.executor.values():
        for key in [k for k in values if k.startswith(("holds:", "visits:", "threshold"))]:
            del values[key]
    colors = colours(rgb(Image.open(io.BytesIO(report_plot.render_plot(run)))))
    assert report_palette.THRESHOLD not in colors and report_palette.PREDICATES[0] not in colors
    assert {report_palette.EXACT, report_palette.AGENT} <= colors


def write_bag(path: Path, run: report_run.Run) -> None:
    """``run``'s messages in a bag, as the simulator and the executor publish them."""
    from rclpy.serialization import serialize_message

    from surveillance_msgs_py.convert import belief_msg, detection_msg, map_msg, pose_msg
    from surveillance_msgs_py.status import to_status
    from surveillance_sim.recording.bag import BagWriter, make_qos

    g = run.geometry
    writer = BagWriter(path)
    qos = [make_qos(reliable=True, transient_local=False, depth=10)]

    def put(topic: str, msg: object, step: int) -> None:
        if not writer.has_topic("/" + topic):
            writer.add_topic("/" + topic, topics.TYPES[topic], qos)
        writer.write("/" + topic, serialize_message(msg), step * 10**9)

    put(topics.MAP, map_msg(g, run.obstacles), 0)
    for k in run.steps:
        put(topics.AGENT_POSE, pose_msg(g, run.agent[k], k), k)
        put(topics.TARGET_TRUTH, pose_msg(g, run.truth[k], k), k)
        put(topics.DETECTION, detection_msg(g, k, run.seen[k]), k)
        put(topics.SIM_STATUS, to_status("sim_node", run.sim[k]), k)
        put(topics.WAYPOINT, pose_msg(g, run.waypoint[k], k), k)
        put(topics.BELIEF_EXACT, belief_msg(g, run.obstacles, run.exact[k], k), k)
        put(topics.BELIEF_ABSTRACT, belief_msg(g, run.obstacles, run.abstract[k], k), k)
        put(topics.EXECUTOR_STATUS, to_status("executor_node", run.executor[k]), k)
    writer.close()


@pytest.mark.parametrize(
    ("step", "key", "value"),
    [(1, "exact_size", "many"), (0, "waypoint", "x"), (1, "threshold", "k")],
)
def test_a_status_that_is_not_the_executors_record_is_said_before_any_file(
    tmp_path: Path, step: int, key: str, value: str
) -> None:
    run = small_run()
    run.executor[step][key] = value
    write_bag(tmp_path / "bag", run)
    done = run_report(tmp_path / "bag", "--out", tmp_path / "out")
    assert done.returncode == 2, done.stderr
    [line] = done.stderr.splitlines()
    assert f"executor's status of step {step}: status: " in line and repr(value) in line, line
    assert not (tmp_path / "out").exists()


def test_an_older_executors_status_is_named_by_the_key_it_lacks(tmp_path: Path) -> None:
    run = small_run()
    del run.executor[1]["evidence_us"]  # added 2026-12-17
    write_bag(tmp_path / "bag", run)
    done = run_report(tmp_path / "bag", "--out", tmp_path / "out")
    assert done.returncode == 2, done.stderr
    [line] = done.stderr.splitlines()
    assert "executor's status of step 1: status: no 'evidence_us'" in line, line


def test_write_report_writes_frames_gif_and_plot_that_decode_to_the_run(tmp_path: Path) -> None:
    run = small_run()
    write_bag(tmp_path / "bag", run)
    files = report.write_report(tmp_path / "bag", tmp_path / "out", cell_px=PX, delay_cs=7)
    loaded = report_run.load_run(read_bag(tmp_path / "bag"))
    assert loaded.waypoint == run.waypoint and loaded.exact == run.exact
    lay = report_frames.FramePainter(run, PX, truth=True).layout  # the bag has the truth
    assert [f.name for f in files.frames] == ["step_00000.png", "step_00001.png"]
    frames = []
    for step, path in zip(run.steps, files.frames, strict=True):
        assert path.read_bytes().startswith(PNG)
        img = Image.open(path)
        assert img.format == "PNG" and img.size == lay.size
        pixels = rgb(img)
        exact = {c for c in range(12) if at(pixels, lay.shade_pixel(c)) == report_palette.EXACT}
        assert exact == run.exact[step]
        frames.append(pixels)
    data = files.gif.read_bytes()
    assert data.startswith(b"GIF89a")
    gif = Image.open(files.gif)
    assert gif.format == "GIF" and gif.size == lay.size and gif.n_frames == 2
    assert gif.info["loop"] == 0
    for k, pixels in enumerate(frames):
        gif.seek(k)
        assert gif.info["duration"] == 70, k
        assert np.array_equal(rgb(gif), pixels), k  # the palette kept every colour exactly
    plot = files.plot.read_bytes()
    assert plot.startswith(PNG) and Image.open(files.plot).size == (720, 320)
    assert files.summary["spec_held"] is True
    # every other step: frames 0 only, one GIF frame
    files = report.write_report(tmp_path / "bag", tmp_path / "out", cell_px=PX, every=2)
    assert [f.name for f in files.frames] == ["step_00000.png"]
    assert sorted(p.name for p in (tmp_path / "out" / "frames").iterdir()) == ["step_00000.png"]
    assert Image.open(files.gif).n_frames == 1


def test_the_report_leaves_the_home_folder_alone(tmp_path: Path) -> None:
    write_bag(tmp_path / "bag", small_run())
    home = tmp_path / "home"
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MPL", "XDG_"))}
    env["HOME"] = str(home)
    code = "import sys; from surveillance_sim.report.cli import main; sys.exit(main(sys.argv[1:]))"
    done = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "bag"), "--out", str(tmp_path / "out")],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    assert list(home.iterdir()) == []
    assert (tmp_path / "out" / "belief.png").read_bytes().startswith(PNG)


def test_matplotlib_gets_a_private_folder_it_keeps_or_a_fresh_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    named = tmp_path / f"surveillance-report-matplotlib-{os.getuid()}"
    folder = report_plot.matplotlib_folder()
    assert folder == str(named) and named.stat().st_mode & 0o777 == 0o700
    assert report_plot.matplotlib_folder() == folder  # kept: the font list is made once
    named.chmod(0o777)  # anyone may write a matplotlibrc there: not used
    other = report_plot.matplotlib_folder()
    assert other != folder and Path(other).is_dir() and Path(other).parent == tmp_path
    named.chmod(0o700)
    named.rename(tmp_path / "elsewhere")
    named.symlink_to(tmp_path / "elsewhere")  # a link, wherever it points: not used
    assert report_plot.matplotlib_folder() not in (str(named), str(tmp_path / "elsewhere"))


def test_the_summary_says_whether_the_spec_held() -> None:
    run = small_run()
    del run.executor[1]["holds:goal"], run.executor[1]["visits:goal"]
    out = summarize(run.sim, run.executor)
    assert out["steps"] == 1 and out["decisions"] == 1 and out["spec_held"] is True
    assert out["G p3"] is True and out["largest_exact"] == 1
    run.executor[1]["holds:p3"] = "False"
    assert summarize(run.sim, run.executor)["spec_held"] is False
    run.executor[1] = {**run.executor[1], "holds:goal": "False", "visits:goal": "0"}
    run.executor[1]["holds:p3"] = "True"
    out = summarize(run.sim, run.executor)
    assert out["GF goal visits"] == 0 and out["spec_held"] is False
    assert summarize({}, {})["spec_held"] is False  # no decision: nothing held
    assert longest_gap([], 9) is None and longest_gap([3, 4, 9], 10) == 5


def run_report(*args: str | Path) -> subprocess.CompletedProcess[str]:
    """``report ARGS`` as a subprocess; a hang fails the test instead of hanging CI."""
    return run_module("surveillance_sim.report.cli", *args, timeout=120)


def test_the_report_refuses_a_bag_it_would_wait_on_or_read_forever(tmp_path: Path) -> None:
    """Red team: a metadata.yaml naming a FIFO blocked the report; a 300 MB one was still
    being read after 30 s. A FIFO, or metadata beyond its bound: one line, exit 2."""
    write_bag(tmp_path / "bag", small_run())
    meta = (tmp_path / "bag" / "metadata.yaml").read_text()
    cases = {}
    shutil.copytree(tmp_path / "bag", tmp_path / "fifo")
    (tmp_path / "fifo" / "bag.mcap").unlink()
    os.mkfifo(tmp_path / "fifo" / "bag.mcap")
    cases["fifo"] = "fifo/bag.mcap: expected a storage file (a regular file), this is a FIFO"
    shutil.copytree(tmp_path / "bag", tmp_path / "meta-fifo")
    (tmp_path / "meta-fifo" / "metadata.yaml").unlink()
    os.mkfifo(tmp_path / "meta-fifo" / "metadata.yaml")
    cases["meta-fifo"] = "metadata.yaml: expected bag metadata (a regular file), this is a FIFO"
    shutil.copytree(tmp_path / "bag", tmp_path / "big")
    (tmp_path / "big" / "metadata.yaml").write_text(meta + "#" * (3 * 2**20) + "\n")
    cases["big"] = "metadata.yaml: bag metadata of 3"
    for name, words in cases.items():
        done = run_report(tmp_path / name, "--out", tmp_path / f"{name}-out")
        assert done.returncode == 2, (name, done.stderr)
        assert done.stderr.count("\n") == 1 and words in done.stderr, (name, done.stderr)
        assert done.stderr.startswith(f"report: error: {tmp_path / name}"), done.stderr
        assert not (tmp_path / f"{name}-out").exists()


def test_the_gif_frame_time_is_bounded_by_what_a_gif_can_hold(tmp_path: Path) -> None:
    """Red team: ``--delay 99999999999`` ended in Pillow's OverflowError; a GIF keeps a
    frame's time in 16 bits of 1/100 s."""
    write_bag(tmp_path / "bag", small_run())
    for delay in ("99999999999", "65536", "0"):
        done = run_report(tmp_path / "bag", "--out", tmp_path / "out", "--delay", delay)
        assert done.returncode == 2, done.stderr
        assert "report: error: --delay: expected 1 to 65535" in done.stderr, done.stderr
        assert "Traceback" not in done.stderr and not (tmp_path / "out").exists()
    done = run_report(tmp_path / "bag", "--out", tmp_path / "out", "--delay", "65535")
    assert done.returncode == 0, done.stderr
    assert Image.open(tmp_path / "out" / "run.gif").info["duration"] == 655350


def test_report_keeps_a_users_summary_and_replaces_its_own(tmp_path: Path) -> None:
    """Red team: ``report --out DIR`` replaced a user's ``summary.txt``. A file under a
    report's name that no report wrote there (or one changed since) is refused."""
    write_bag(tmp_path / "bag", small_run())
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.txt").write_text("my notes\n")
    (out / "notes.md").write_text("beside the report\n")
    done = run_report(tmp_path / "bag", "--out", out)
    one_line_refusal(done, "report", "--out", str(out / "summary.txt"), "did not write it")
    assert files_under(out) == {"summary.txt": b"my notes\n", "notes.md": b"beside the report\n"}
    (out / "summary.txt").unlink()
    assert run_report(tmp_path / "bag", "--out", out).returncode == 0
    first = files_under(out)
    assert "summary.txt" in first and "frames/step_00001.png" in first
    again = run_report(tmp_path / "bag", "--out", out, "--cell-px", "8")
    assert again.returncode == 0, again.stderr  # its own report: replaced
    assert files_under(out)["run.gif"] != first["run.gif"]
    assert files_under(out)["notes.md"] == b"beside the report\n"
    (out / "frames" / "step_00000.png").write_bytes(b"edited")
    one_line_refusal(run_report(tmp_path / "bag", "--out", out), "report", "step_00000.png")
    assert (out / "frames" / "step_00000.png").read_bytes() == b"edited"


def test_report_refuses_an_output_folder_that_links_into_the_bag(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    write_bag(bag, small_run())
    before = files_under(bag)
    link = tmp_path / "link"
    link.symlink_to(bag)
    one_line_refusal(run_report(bag, "--out", link), "report", "--out", str(link), "input folder")
    one_line_refusal(run_report(bag, "--out", link / "r"), "report", "inside the input folder")
    assert files_under(bag) == before


def test_a_report_of_a_bags_metadata_goes_beside_the_bag(tmp_path: Path) -> None:
    """``report BAG/metadata.yaml`` once wrote ``BAG/metadata.yaml-report``, inside the bag."""
    bag = tmp_path / "bag"
    write_bag(bag, small_run())
    before = files_under(bag)
    done = run_report(bag / "metadata.yaml")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "bag-report" / "summary.json").is_file() and files_under(bag) == before
