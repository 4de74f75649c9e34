"""``report``: a recorded run turned into pictures and a summary.

A bag of a run (:mod:`surveillance_sim.nodes.recorder_node`) in; files out, in ``--out``:

- ``frames/step_NNNNN.png``: the grid at each step, as in the paper's Figures 8-10:
  obstacles dark, the exact belief of the executor at that step shaded orange, the rest
  of the abstract belief's concretization γ light blue, the edge of γ (where it meets
  free cells outside it) as a dark teal line, the partition's block boundaries as grey
  lines, the cells of each label of the spec (``goal``) where it held with a corner in
  the label's colour, the agent a blue square and its next cell (the executor's
  waypoint) a blue outline, the target a red square where the agent saw it (with
  ``--truth`` a red outline where it was when unseen); a caption with the step and
  the belief sizes above, a legend of all of it beside the grid. The bag holds neither
  the partition nor the labels' cells: the blocks are what the run's abstract beliefs
  tell apart (:meth:`.run.Run.blocks`), the labelled cells those the agent was sent to
  while the label held (:meth:`.run.Run.label_cells`);
- ``run.gif``: the same frames, animated, in the same palette;
- ``belief.png``: abstract belief size, exact belief size and its part outside the
  agent's sight (what ``G pK`` bounds) over the steps, the threshold K as a labelled
  dashed red line, and one row per predicate of the spec marking the steps where it
  held, in the colour its cells have in the frames (matplotlib);
- ``summary.txt`` and ``summary.json``: steps, largest beliefs, visits and longest gaps,
  faults, whether the spec held (:func:`surveillance_sim.report.summary.summarize`), and what
  the bag holds.

The parts, in the order a report is made: :mod:`.run` reads the bag into a
:class:`~surveillance_sim.report.run.Run`; :mod:`.frames` paints the frames and the GIF
in the colours of :mod:`.palette`; :mod:`.plot` draws the belief plot; this module
writes the files. A bag that is not a complete recording of a run is refused with one
line and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from PIL import Image

from surveillance_msgs_py import exit_status, topics
from surveillance_sim.recording.bag import Bag, BagError, read_bag
from surveillance_sim.report.frames import FramePainter, auto_cell_px, gif_bytes, png_bytes
from surveillance_sim.report.palette import GRID_PX, MAX_CELL_PX, MIN_CELL_PX
from surveillance_sim.report.plot import render_plot
from surveillance_sim.report.run import Run, load_run
from surveillance_sim.report.summary import summarize
from surveillance_sim.report.team import drone_row, team_head, team_lines
from surveillance_synth.cli.files import Files, Kind, Read, Written
from surveillance_synth.cli.program import Program
from surveillance_synth.cli.program import run as run_program
from surveillance_synth.formats.errors import InputError, one_line
from surveillance_synth.formats.files.writing import write_atomic

EXIT_BAD_INPUT = exit_status.BAD_INPUT
#: the smallest ``--cell-px``
MIN_PX = 4
#: what :func:`write_report` writes in its folder
REPORT_NAMES = ("frames/step_*.png", "run.gif", "belief.png", "summary.txt", "summary.json")
FILES = Files(
    reads=(Read("bag", "BAG", folder=True, folder_of="metadata.yaml"),),
    writes=(Written("out", "--out", Kind.FOLDER, REPORT_NAMES, beside="bag", suffix="-report"),),
)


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
    if run.team:  # a team: the team first, then each drone's own summary
        rows = [drone_row(name, run, _summary(bag, run, ex, name)) for name, ex in run.team.items()]
        if run.regions and max(run.regions) >= len(rows):
            raise BagError(f"{bag.path}: {topics.TEAM_REGIONS}: more regions than drones")
        out["team"] = team_head(run, rows)
        out["steps"] = max(run.sim, default=0)
        out["spec_held"] = all(row["spec_held"] for row in rows)
        out["drones"] = rows
        return out
    out["threshold"] = None
    out.update(_summary(bag, run, run.executor, ""))
    out["threshold"] = run.threshold()  # after the statuses are checked
    return out


def _summary(bag: Bag, run: Run, executor: dict[int, dict[str, str]], drone: str) -> dict:
    """:func:`summarize`, a status not as its node writes it said as a :class:`BagError`."""
    try:
        return summarize(run.sim, executor)
    except ValueError as exc:
        where = f"{drone}'s " if drone else ""
        raise BagError(f"{bag.path}: {where}{exc}") from None


def write_report(
    bag_path: Path | str,
    out: Path | str,
    *,
    cell_px: int | None = None,
    every: int = 1,
    delay_cs: int = 10,
    truth: bool | None = None,
) -> ReportFiles:
    """Read the bag at ``bag_path`` and write its report into the folder ``out``.

    ``cell_px`` None: :func:`~surveillance_sim.report.frames.auto_cell_px`; ``truth``
    None: the target's truth is drawn whenever the bag has it.
    """
    bag = read_bag(bag_path)
    run = load_run(bag)
    if cell_px is None:
        cell_px = auto_cell_px(run.geometry)
    if truth is None:
        truth = bool(run.truth or run.target_path)
    summary = report_summary(bag, run)  # first: a bad status is said before any file
    out = Path(out)
    frames_dir = out / "frames"
    frames_dir.mkdir(parents=True, exist_ok=True)
    for old in frames_dir.glob("step_*.png"):
        old.unlink()
    written: list[Path] = []
    gif_frames: list[Image.Image] = []
    painter = FramePainter(run, cell_px, truth=truth)
    for step in run.steps[::every]:
        img = painter.frame(step)
        path = frames_dir / f"step_{step:05d}.png"
        write_atomic(path, png_bytes(img), sync=False)
        written.append(path)
        gif_frames.append(img)
    gif = out / "run.gif"
    write_atomic(gif, gif_bytes(gif_frames, delay_cs))
    plot = out / "belief.png"
    bound = summary["team"]["composed_bound"] if "team" in summary else None
    write_atomic(plot, render_plot(run, bound=bound))
    text_path = out / "summary.txt"
    write_atomic(text_path, summary_text(summary))
    json_path = out / "summary.json"
    write_atomic(json_path, json.dumps(summary, indent=2) + "\n")
    return ReportFiles(written, gif, plot, text_path, json_path, summary)


def summary_text(summary: dict[str, Any]) -> str:
    """``summary.txt``: a team's head and table first, a line a figure, the messages.

    The team's part is :func:`team_lines`; then a line a figure of the summary, and one
    a topic with its count of messages.
    """
    lines = team_lines(summary) if "team" in summary else []
    skip = {"messages", "team", "drones", "spec_held"} if "team" in summary else {"messages"}
    lines += [f"{key}: {value}" for key, value in summary.items() if key not in skip]
    lines += [f"messages {topic}: {n}" for topic, n in summary["messages"].items()]
    return "\n".join(lines) + "\n"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``report``."""
    parser.add_argument("bag", help="the bag's folder (or its metadata.yaml)")
    parser.add_argument(
        "--out",
        help="folder for the report (default: BAG-report); it may hold earlier reports, "
        "not other files under the report's names",
    )
    parser.add_argument(
        "--cell-px",
        type=int,
        help=f"pixels per cell ({MIN_PX} to {MAX_CELL_PX}; default: a grid some {GRID_PX} "
        f"pixels wide, cells of {MIN_CELL_PX} pixels at least)",
    )
    parser.add_argument("--every", type=int, default=1, help="draw every K-th step")
    parser.add_argument("--delay", type=int, default=10, help="GIF frame time, 1/100 s")
    parser.add_argument(
        "--no-truth",
        action="store_true",
        help="leave the target's truth out (drawn by default whenever the bag has it: its "
        "true cell outlined when unseen, on time its path): what the agent knew",
    )
    parser.add_argument(
        "--truth",
        action="store_true",
        help="deprecated: the truth is drawn by default; kept so older command lines run",
    )


def run(args: argparse.Namespace) -> int:
    """Write the report; exit 0, or 2 with one line for a bag that is not a run."""
    if args.cell_px is not None and not MIN_PX <= args.cell_px <= MAX_CELL_PX:
        raise InputError(f"--cell-px: expected {MIN_PX} to {MAX_CELL_PX}")
    if args.truth and args.no_truth:
        raise InputError("--truth: not with --no-truth (the truth is drawn by default)")
    if args.every < 1:
        raise InputError("--every: expected a positive number")
    most_cs = 2**16 - 1  # a GIF keeps a frame's time in 16 bits of 1/100 s
    if not 1 <= args.delay <= most_cs:
        raise InputError(f"--delay: expected 1 to {most_cs} (hundredths of a second)")
    out = Path(args.out)  # BAG-report unless given (FILES)
    try:
        files = write_report(
            args.bag,
            out,
            cell_px=args.cell_px,
            every=args.every,
            delay_cs=args.delay,
            truth=False if args.no_truth else None,
        )
    except OSError as exc:
        where = exc.filename or out
        raise InputError(f"{where}: cannot write the report: {exc.strerror or exc}") from None
    s = files.summary
    if "team" in s:
        team = s["team"]
        figures = (
            f"a team of {len(team['drones'])} ({', '.join(team['drones'])}), composed bound "
            f"{team['composed_bound']}, largest union belief {team['largest_union_belief']}, "
            f"guarantees {'held' if team['every_guarantee_held'] else 'NOT held'}"
        )
    else:
        figures = f"largest exact belief {s['largest_exact']}, {s['faults']} faults"
    print(
        one_line(
            f"report: {len(files.frames)} frames, {files.gif}, {files.plot}, "
            f"{files.summary_text}: {s['steps']} steps, {figures}, "
            f"spec {'held' if s['spec_held'] else 'NOT held'}"
        )
    )
    return exit_status.OK


PROGRAM = Program(
    "report", __doc__.splitlines()[0], add_arguments, run, input_errors=(BagError,), files=FILES
)


def main(argv: Sequence[str] | None = None) -> int:
    """``report BAG [--out DIR]``: exit 0, or 2 with one line for a bag that is not a run."""
    return run_program(PROGRAM, argv)


if __name__ == "__main__":
    sys.exit(main())
