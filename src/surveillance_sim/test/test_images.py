"""PNG and GIF files of :mod:`surveillance_sim.images`, decoded by Pillow; frames and plots
of :mod:`surveillance_sim.report` drawn from a hand-made run; the run summary."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from surveillance_msgs_py.grid import GridGeometry
from surveillance_sim import images, report
from surveillance_sim.summary import longest_gap, summarize

PALETTE = [(255, 255, 255), (0, 0, 0), (200, 30, 30), (30, 30, 200), (250, 180, 60)]


def random_image(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    return np.array(PALETTE, dtype=np.uint8)[rng.integers(0, len(PALETTE), (h, w))]


@pytest.mark.parametrize("shape", [(1, 1), (3, 7), (64, 48), (161, 241)])
def test_png_files_decode_to_the_same_pixels(shape: tuple[int, int]) -> None:
    img = random_image(np.random.default_rng(shape[0]), *shape)
    decoded = Image.open(io.BytesIO(images.png_bytes(img)))
    assert decoded.format == "PNG" and decoded.size == (shape[1], shape[0])
    assert np.array_equal(np.asarray(decoded.convert("RGB")), img)


def test_gif_frames_decode_to_the_same_pixels_and_loop() -> None:
    rng = np.random.default_rng(7)
    # random frames overflow LZW's 4096 codes many times; flat ones compress to little
    flat = [np.full((120, 90, 3), PALETTE[k % 5], np.uint8) for k in range(6)]
    frames = [random_image(rng, 120, 90) if k % 2 else flat[k] for k in range(6)]
    data = images.gif_bytes([images.palette_indices(f, PALETTE) for f in frames], PALETTE, 7)
    gif = Image.open(io.BytesIO(data))
    assert gif.format == "GIF" and gif.size == (90, 120) and gif.n_frames == 6
    assert gif.info["loop"] == 0 and gif.info["duration"] == 70
    for k, frame in enumerate(frames):
        gif.seek(k)
        assert np.array_equal(np.asarray(gif.convert("RGB")), frame), k


def test_image_writers_refuse_what_they_cannot_encode() -> None:
    with pytest.raises(ValueError, match="uint8"):
        images.png_bytes(np.zeros((2, 2, 3), dtype=np.int32))
    with pytest.raises(ValueError, match="outside the palette"):
        images.palette_indices(np.full((2, 2, 3), 9, np.uint8), PALETTE)
    with pytest.raises(ValueError, match="differ in size"):
        images.gif_bytes([np.zeros((2, 2), np.uint8), np.zeros((3, 2), np.uint8)], PALETTE)
    with pytest.raises(ValueError, match="no frames"):
        images.gif_bytes([], PALETTE)


def test_text_is_drawn_inside_its_width() -> None:
    img = images.canvas(20, 100)
    images.text(img, (2, 3), "STEP 12", (0, 0, 0))
    ink = np.argwhere((img == 0).all(axis=2))
    assert ink[:, 1].min() >= 3 and ink[:, 1].max() < 3 + images.text_width("STEP 12")
    assert ink[:, 0].min() >= 2 and ink[:, 0].max() < 2 + 10


def small_run() -> report.Run:
    """A 3x4 grid, two steps, by hand."""
    run = report.Run(GridGeometry(3, 4), frozenset({5}))
    run.agent = {0: 0, 1: 1}
    run.seen = {0: None, 1: 6}
    run.truth = {0: 9, 1: 6}
    run.exact = {0: frozenset({3, 7, 11}), 1: frozenset({6})}
    run.abstract = {0: frozenset({2, 3, 7, 10, 11}), 1: frozenset({6, 7})}
    base = {"exact_in_abstract": "True", "threshold": "3", "holds:p3": "True"}
    run.executor = {
        0: {"step": "0", "exact_size": "3", "exact_unknown": "3", "abstract_size": "5", **base},
        1: {"step": "1", "exact_size": "1", "exact_unknown": "0", "abstract_size": "2", **base},
    }
    run.sim = {0: {"step": "0", "agent": "0"}, 1: {"step": "1", "agent": "1", "done": "True"}}
    return run


def test_a_frame_shades_exactly_the_beliefs_and_marks_agent_and_target() -> None:
    run = small_run()
    for step in (0, 1):
        img = report.render_frame(run, step, cell_px=12)
        assert img.shape == (report.CAPTION + 3 * 12 + 1, 4 * 12 + 1, 3)
        shade = {}
        for cell in range(12):
            y, x = report.shade_pixel(run.geometry, cell, 12)
            shade[cell] = tuple(int(v) for v in img[y, x])
        assert {c for c, v in shade.items() if v == report.EXACT} == run.exact[step]
        only = run.abstract[step] - run.exact[step]
        assert {c for c, v in shade.items() if v == report.ABSTRACT} == only
        assert {c for c, v in shade.items() if v == report.OBSTACLE} == {5}
        y, x = report.cell_box(run.geometry, run.agent[step], 12)
        assert tuple(img[y + 6, x + 6]) == report.AGENT
    y, x = report.cell_box(run.geometry, 6, 12)
    assert tuple(report.render_frame(run, 1, 12)[y + 6, x + 6]) == report.TARGET
    assert tuple(report.render_frame(run, 0, 12)[y + 6, x + 6]) == report.WHITE
    # the unseen target's true cell (9) only with truth, as an outline over the shading
    y, x = report.cell_box(run.geometry, 9, 12)
    plain, shown = report.render_frame(run, 0, 12), report.render_frame(run, 0, 12, truth=True)
    assert report.TARGET not in {tuple(int(v) for v in p) for p in plain.reshape(-1, 3)}
    assert tuple(shown[y + 4, x + 4]) == report.TARGET  # the outline's corner
    assert tuple(shown[y + 6, x + 6]) == report.WHITE  # hollow
    sy, sx = report.shade_pixel(run.geometry, 9, 12)
    assert tuple(shown[sy, sx]) == tuple(plain[sy, sx])


def test_the_plot_draws_the_threshold_and_the_series() -> None:
    img = report.render_plot(small_run())
    assert img.shape == (320, 720, 3)
    colors = {tuple(int(v) for v in px) for px in img.reshape(-1, 3)}
    assert {report.THRESHOLD, report.EXACT, report.AGENT, report.UNKNOWN} <= colors


def test_the_summary_says_whether_the_spec_held() -> None:
    run = small_run()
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
