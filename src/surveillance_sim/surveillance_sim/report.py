"""``report``: a recorded run turned into pictures and a summary.

A bag of a run (:mod:`surveillance_sim.recorder_node`) in; files out, in ``--out``:

- ``frames/step_NNNNN.png``: the grid at each step, as in the paper's Figures 8-10:
  obstacles dark, the exact belief of the executor at that step shaded orange, the rest
  of the abstract belief's concretization γ light blue, the agent a blue square, the
  target a red square where the agent saw it (with ``--truth`` a red outline where it
  was when unseen);
- ``run.gif``: the same frames, animated;
- ``belief.png``: exact belief size, its part outside the agent's sight (what ``G pK``
  bounds) and abstract belief size over the steps, the threshold K as a red line and
  the steps where each ``GF`` predicate held as green ticks;
- ``summary.txt`` and ``summary.json``: steps, largest beliefs, visits and longest gaps,
  faults, whether the spec held (:func:`surveillance_sim.summary.summarize`), and what
  the bag holds.

Frame t shows the messages stamped with step t: the simulator's agent pose and
detection, and the executor's beliefs after its decision at t. A bag that is not a
complete recording of a run is refused with one line and exit status 2.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from surveillance_msgs_py import exit_status, topics
from surveillance_msgs_py.convert import belief_cells, detection_cell, map_from_msg, pose_cell
from surveillance_msgs_py.grid import GridGeometry, MessageError
from surveillance_sim import images
from surveillance_sim.bag import Bag, BagError, BagMessage, read_bag
from surveillance_sim.summary import summarize
from surveillance_synth.files import write_atomic

EXIT_BAD_INPUT = exit_status.BAD_INPUT

WHITE = (255, 255, 255)
GRID = (205, 205, 205)
OBSTACLE = (70, 70, 70)
ABSTRACT = (170, 205, 240)
EXACT = (245, 160, 60)
AGENT = (30, 70, 200)
TARGET = (210, 30, 30)
INK = (0, 0, 0)
THRESHOLD = (220, 40, 40)
VISIT = (40, 160, 60)
UNKNOWN = (150, 80, 20)

#: The frames' palette (the GIF's): every colour a frame uses.
PALETTE = (WHITE, GRID, OBSTACLE, ABSTRACT, EXACT, AGENT, TARGET, INK)

#: Height in pixels of the caption above a frame's grid.
CAPTION = 16


@dataclass
class Run:
    """What a bag says about a run, by step."""

    geometry: GridGeometry
    obstacles: frozenset[int]
    agent: dict[int, int] = field(default_factory=dict)
    seen: dict[int, int | None] = field(default_factory=dict)
    truth: dict[int, int] = field(default_factory=dict)
    exact: dict[int, frozenset[int]] = field(default_factory=dict)
    abstract: dict[int, frozenset[int]] = field(default_factory=dict)
    sim: dict[int, dict[str, str]] = field(default_factory=dict)
    executor: dict[int, dict[str, str]] = field(default_factory=dict)
    synthesis: dict[str, str] | None = None

    @property
    def steps(self) -> list[int]:
        """Every step the simulator reported, in order."""
        return sorted(self.sim)

    def threshold(self) -> int | None:
        """The K of the spec's ``G pK`` the executor reports, if any."""
        for values in self.executor.values():
            if values.get("threshold"):
                return int(values["threshold"])
        return None


def _topic(bag: Bag, name: str) -> str | None:
    """The bag's topic for the suite's ``name`` (in the root or in one namespace)."""
    exact = "/" + name
    if exact in bag.topics:
        return exact
    found = sorted(t for t in bag.topics if t.endswith(exact))
    return found[0] if found else None


def _messages(bag: Bag, name: str) -> list[BagMessage]:
    topic = _topic(bag, name)
    return [] if topic is None else bag.on(topic)


def _decode(bag: Bag, msg: BagMessage) -> Any:
    try:
        return msg.decode()
    except Exception as exc:  # the CDR reader raises struct/index errors on damage
        why = " ".join(str(exc).split())
        raise BagError(
            f"{bag.path}: {msg.topic}: damaged message, it does not decode: {why}"
        ) from exc


def load_run(bag: Bag) -> Run:
    """The run a bag recorded; :class:`BagError` when it is not a recording of a run."""
    if not bag.messages:
        raise BagError(f"{bag.path}: the bag has no messages")
    maps = _messages(bag, topics.MAP)
    if not maps:
        raise BagError(
            f"{bag.path}: no message on {topics.MAP}: record the simulator's topics "
            f"(the bag has {', '.join(sorted(bag.topics)) or 'no topics'})"
        )
    statuses = _messages(bag, topics.SIM_STATUS)
    if not statuses:
        raise BagError(f"{bag.path}: no message on {topics.SIM_STATUS}: the run has no steps")
    current = topics.MAP
    try:
        geometry, obstacles = map_from_msg(_decode(bag, maps[-1]), frame=None)
        run = Run(geometry, obstacles)

        def status(msg: Any) -> tuple[int, dict[str, str]]:
            values = _key_values(msg)
            return int(values["step"]), values

        readers: list[tuple[str, dict[int, Any], Callable[[Any], tuple[int, Any]]]] = [
            (topics.SIM_STATUS, run.sim, status),
            (topics.EXECUTOR_STATUS, run.executor, status),
            (topics.AGENT_POSE, run.agent, lambda m: pose_cell(geometry, m)),
            (topics.TARGET_TRUTH, run.truth, lambda m: pose_cell(geometry, m)),
            (topics.DETECTION, run.seen, lambda m: detection_cell(geometry, m)),
            (topics.BELIEF_EXACT, run.exact, lambda m: belief_cells(m, geometry.frame)),
            (topics.BELIEF_ABSTRACT, run.abstract, lambda m: belief_cells(m, geometry.frame)),
        ]
        for current, into, read in readers:
            for m in _messages(bag, current):
                step, value = read(_decode(bag, m))
                into[step] = value  # the last message of a step wins
        current = topics.SYNTHESIS_SUMMARY
        summaries = _messages(bag, current)
        if summaries:
            run.synthesis = _key_values(_decode(bag, summaries[-1]), stepped=False)
    except (MessageError, KeyError, ValueError) as exc:
        raise BagError(f"{bag.path}: {current}: {exc}") from exc
    return run


def _key_values(msg: Any, *, stepped: bool = True) -> dict[str, str]:
    values = {str(kv.key): str(kv.value) for kv in msg.values}
    if stepped and "step" not in values:
        raise MessageError("values: expected a 'step' key")
    return values


def cell_box(geometry: GridGeometry, cell: int, cell_px: int) -> tuple[int, int]:
    """Top-left pixel ``(y, x)`` of ``cell`` in a frame."""
    row, col = divmod(cell, geometry.cols)
    return CAPTION + row * cell_px, col * cell_px


def shade_pixel(geometry: GridGeometry, cell: int, cell_px: int) -> tuple[int, int]:
    """A pixel of ``cell`` that shows its shading (no grid line, agent or target on it)."""
    y, x = cell_box(geometry, cell, cell_px)
    return y + cell_px - 2, x + cell_px - 2


def _marker(
    img: np.ndarray,
    corner: tuple[int, int],
    cell_px: int,
    inset: int,
    color: images.Color,
    *,
    outline: bool = False,
) -> None:
    """A square ``inset`` pixels inside the cell at ``corner``, filled or outlined."""
    y, x = corner[0] + inset, corner[1] + inset
    side = cell_px - 2 * inset
    if not outline:
        images.fill(img, (y, x, side, side), color)
        return
    for box in ((y, x, 1, side), (y + side - 1, x, 1, side), (y, x, side, 1)):
        images.fill(img, box, color)
    images.fill(img, (y, x + side - 1, side, 1), color)


def render_frame(run: Run, step: int, cell_px: int = 16, *, truth: bool = False) -> np.ndarray:
    """Frame ``step``: caption, obstacles, beliefs shaded, agent, target where seen.

    With ``truth`` the target's true cell is outlined in red when the agent does not see
    it (what the agent does not know, for whoever analyses the run).
    """
    g = run.geometry
    img = images.canvas(CAPTION + g.rows * cell_px + 1, g.cols * cell_px + 1, WHITE)
    exact = run.exact.get(step, frozenset())
    abstract = run.abstract.get(step, frozenset())
    for cell in range(g.rows * g.cols):
        y, x = cell_box(g, cell, cell_px)
        if cell in run.obstacles:
            color = OBSTACLE
        elif cell in exact:
            color = EXACT
        elif cell in abstract:
            color = ABSTRACT
        else:
            color = WHITE
        images.fill(img, (y, x, cell_px, cell_px), GRID)
        images.fill(img, (y + 1, x + 1, cell_px - 1, cell_px - 1), color)
    images.fill(img, (CAPTION + g.rows * cell_px, 0, 1, img.shape[1]), GRID)
    images.fill(img, (CAPTION, g.cols * cell_px, g.rows * cell_px + 1, 1), GRID)
    quarter = max(1, cell_px // 4)
    if step in run.agent:
        _marker(img, cell_box(g, run.agent[step], cell_px), cell_px, quarter, AGENT)
    seen, hidden = run.seen.get(step), run.truth.get(step)
    if seen is not None:
        _marker(img, cell_box(g, seen, cell_px), cell_px, quarter + 1, TARGET)
    elif truth and hidden is not None:
        _marker(img, cell_box(g, hidden, cell_px), cell_px, quarter + 1, TARGET, outline=True)
    room = img.shape[1] - 4
    captions = (
        f"STEP {step}  EXACT {len(exact)}  ABSTRACT {len(abstract)}",
        f"STEP {step} EXACT {len(exact)} ABS {len(abstract)}",
        f"{step}: {len(exact)}/{len(abstract)}",
    )
    caption = next((c for c in captions if images.text_width(c) <= room), captions[-1])
    scale = 2 if images.text_width(caption) <= room else 1
    images.text(img, (3, 2), caption, INK, scale)
    return img


def render_plot(run: Run, width: int = 720, height: int = 320) -> np.ndarray:
    """Belief sizes over the steps against the threshold, with the GF visits marked."""
    img = images.canvas(height, width, WHITE)
    left, right, top, bottom = 56, 16, 34, 40
    steps = [k for k in run.steps if k in run.executor]
    last = max(run.steps[-1], 1)
    series = {
        "EXACT": (EXACT, [int(run.executor[k].get("exact_size") or 0) for k in steps]),
        "UNSEEN": (UNKNOWN, [int(run.executor[k].get("exact_unknown") or 0) for k in steps]),
        "ABSTRACT": (AGENT, [int(run.executor[k].get("abstract_size") or 0) for k in steps]),
    }
    k_value = run.threshold()
    top_value = max([1, *(max(v, default=0) for _, v in series.values())])
    if k_value is not None:
        top_value = max(top_value, k_value)
    top_value = int(np.ceil(top_value * 1.1))
    w, h = width - left - right, height - top - bottom

    def px(step: float, value: float) -> tuple[float, float]:
        return top + h - value / top_value * h, left + step / last * w

    images.line(img, (top, left), (top + h, left), INK)
    images.line(img, (top + h, left), (top + h, left + w), INK)
    for frac in (0.0, 0.5, 1.0):
        value = round(top_value * frac)
        y, _ = px(0, value)
        images.line(img, (y, left - 4), (y, left), INK)
        label = str(value)
        images.text(img, (int(y) - 5, left - 8 - images.text_width(label)), label, INK)
        step = round(last * frac)
        _, x = px(step, 0)
        images.line(img, (top + h, x), (top + h + 4, x), INK)
        label = str(step)
        images.text(img, (top + h + 8, int(x) - images.text_width(label) // 2), label, INK)
    images.text(img, (height - 14, left + w // 2 - images.text_width("STEP") // 2), "STEP", INK)
    if k_value is not None:
        y, _ = px(0, k_value)
        for x0 in range(left, left + w, 10):
            images.line(img, (y, x0), (y, min(x0 + 5, left + w)), THRESHOLD, 2)
    atoms = sorted(
        key.removeprefix("visits:")
        for values in run.executor.values()
        for key in values
        if key.startswith("visits:")
    )
    for i, atom in enumerate(dict.fromkeys(atoms)):
        for k in steps:
            if run.executor[k].get(f"holds:{atom}") == "True":
                _, x = px(k, 0)
                y0 = top + h - 6 - 6 * i
                images.line(img, (y0, x), (y0 + 5, x), VISIT)
    for color, values in series.values():
        points = [px(k, v) for k, v in zip(steps, values, strict=True)]
        for start, end in itertools.pairwise(points):
            images.line(img, start, end, color, 2)
    legend = [(name, color) for name, (color, _) in series.items()]
    if k_value is not None:
        legend.append((f"K={k_value}", THRESHOLD))
    if atoms:
        legend.append(("GF " + " ".join(dict.fromkeys(atoms)), VISIT))
    x = left
    for name, color in legend:
        images.fill(img, (10, x, 12, 12), color)
        images.text(img, (11, x + 16), name, INK)
        x += 16 + images.text_width(name) + 16
    return img


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote."""

    frames: list[Path]
    gif: Path
    plot: Path
    summary_text: Path
    summary_json: Path
    summary: dict[str, Any]


def report_summary(bag: Bag, run: Run) -> dict[str, Any]:
    """The run's summary with the bag's facts and the synthesis answer if recorded."""
    out: dict[str, Any] = {"bag": str(bag.path), "storage": bag.storage}
    out["messages"] = {t: info.count for t, info in sorted(bag.topics.items())}
    out["recorded_seconds"] = round(bag.duration_ns / 1e9, 3)
    if run.synthesis is not None:
        for key in ("spec", "answer", "partition_size", "strategy_nodes"):
            if key in run.synthesis:
                out[f"synthesis_{key}"] = run.synthesis[key]
    out["threshold"] = run.threshold()
    out.update(summarize(run.sim, run.executor))
    return out


def write_report(
    bag_path: Path | str,
    out: Path | str,
    *,
    cell_px: int = 16,
    every: int = 1,
    delay_cs: int = 10,
    truth: bool = False,
) -> ReportFiles:
    """Read the bag at ``bag_path`` and write its report into the folder ``out``."""
    bag = read_bag(bag_path)
    run = load_run(bag)
    out = Path(out)
    frames_dir = out / "frames"
    frames_dir.mkdir(parents=True, exist_ok=True)
    for old in frames_dir.glob("step_*.png"):
        old.unlink()
    written: list[Path] = []
    gif_frames: list[np.ndarray] = []
    for step in run.steps[::every]:
        img = render_frame(run, step, cell_px, truth=truth)
        path = frames_dir / f"step_{step:05d}.png"
        write_atomic(path, images.png_bytes(img), sync=False)
        written.append(path)
        gif_frames.append(images.palette_indices(img, PALETTE))
    gif = out / "run.gif"
    write_atomic(gif, images.gif_bytes(gif_frames, PALETTE, delay_cs))
    plot = out / "belief.png"
    write_atomic(plot, images.png_bytes(render_plot(run)))
    summary = report_summary(bag, run)
    text_path = out / "summary.txt"
    lines = [f"{key}: {value}" for key, value in summary.items() if key != "messages"]
    lines += [f"messages {topic}: {n}" for topic, n in summary["messages"].items()]
    write_atomic(text_path, "\n".join(lines) + "\n")
    json_path = out / "summary.json"
    write_atomic(json_path, json.dumps(summary, indent=2) + "\n")
    return ReportFiles(written, gif, plot, text_path, json_path, summary)


def main(argv: Sequence[str] | None = None) -> int:
    """``report BAG [--out DIR]``: exit 0, or 2 with one line for a bag that is not a run."""
    parser = argparse.ArgumentParser(prog="report", description=__doc__.splitlines()[0])
    parser.add_argument("bag", help="the bag's folder (or its metadata.yaml)")
    parser.add_argument("--out", help="folder for the report (default: BAG-report)")
    parser.add_argument("--cell-px", type=int, default=16, help="pixels per cell (4 to 64)")
    parser.add_argument("--every", type=int, default=1, help="draw every K-th step")
    parser.add_argument("--delay", type=int, default=10, help="GIF frame time, 1/100 s")
    parser.add_argument(
        "--truth", action="store_true", help="outline the target's true cell when unseen"
    )
    args = parser.parse_args(argv)
    if not 4 <= args.cell_px <= 64:
        parser.error("--cell-px: expected 4 to 64")
    if args.every < 1 or args.delay < 1:
        parser.error("--every and --delay: expected positive numbers")
    out = Path(args.out) if args.out else Path(str(Path(args.bag)).rstrip("/") + "-report")
    try:
        files = write_report(
            args.bag,
            out,
            cell_px=args.cell_px,
            every=args.every,
            delay_cs=args.delay,
            truth=args.truth,
        )
    except BagError as exc:
        print(f"report: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        where = exc.filename or out
        print(
            f"report: error: {where}: cannot write the report: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    s = files.summary
    print(
        f"report: {len(files.frames)} frames, {files.gif}, {files.plot}, {files.summary_text}: "
        f"{s['steps']} steps, largest exact belief {s['largest_exact']}, "
        f"spec {'held' if s['spec_held'] else 'NOT held'}, {s['faults']} faults"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
