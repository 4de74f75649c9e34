"""A team's report, from a hand-written team bag (no DDS): the team first, a row a drone.

The bag is what ``team_sim_node`` and two executors publish (each drone in its
namespace, the regions latched); the tests read it with the report's loader and check
which lines the summary has and in which order, the plot's lines and labels, and the
frames' region boundaries and drone names, pixel by pixel.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from report_testlib import at, decision, rgb

from surveillance_msgs_py import topics
from surveillance_msgs_py.grid import GridGeometry
from surveillance_sim.recording.bag import read_bag
from surveillance_sim.report import cli as report
from surveillance_sim.report import frames as report_frames
from surveillance_sim.report import palette as report_palette
from surveillance_sim.report import plot as report_plot
from surveillance_sim.report import run as report_run

PX = 16
#: A 3x4 grid, cell 5 an obstacle; region a the two left columns, b the right two.
REGIONS = ({0, 1, 4, 8, 9}, {2, 3, 6, 7, 10, 11})
DRONES = ("drone_a", "drone_b")
STEPS = (0, 1, 2)


def drone_status(step: int, drone: int, *, guarantee: bool = True) -> dict[str, str]:
    """Drone a (K 3) draws 2 cells and holds ``out`` (3 unseen); b (K 2) draws 3, one
    seen from its next cell (2 unseen): 4 region cells unseen, the bound 3 + 2 - 1."""
    if drone == 0:
        values = decision(step, agent=0, waypoint=0, exact=3, unknown=3, abstract=3)
    else:
        values = decision(step, agent=3, waypoint=3, exact=3, unknown=2, abstract=3)
        values["threshold"] = "2"
        values["holds:p2"] = values.pop("holds:p3")
    if not guarantee:
        values["guarantee"], values["no_guarantee"] = "False", "stale_step"
    return values


BELIEFS = (frozenset({8, 9}), frozenset({6, 7, 10}))


def write_team_bag(path: Path, *, lost_at: int | None = None) -> None:
    """A lockstep team run of :data:`STEPS` in a bag; drone b without its guarantee at
    step ``lost_at``."""
    from rclpy.serialization import serialize_message

    from surveillance_msgs_py.convert import (
        belief_msg,
        detection_msg,
        map_msg,
        pose_msg,
        regions_msg,
    )
    from surveillance_msgs_py.status import to_status
    from surveillance_sim.recording.bag import BagWriter, make_qos

    g, obstacles = GridGeometry(3, 4), frozenset({5})
    writer = BagWriter(path)
    qos = [make_qos(reliable=True, transient_local=False, depth=10)]

    def put(topic: str, msg: object, step: int, ns: str = "") -> None:
        name = f"/{ns}/{topic}" if ns else f"/{topic}"
        if not writer.has_topic(name):
            writer.add_topic(name, topics.TYPES[topic], qos)
        writer.write(name, serialize_message(msg), step * 10**9 + len(name))

    put(topics.MAP, map_msg(g, obstacles), 0)
    put(topics.TEAM_REGIONS, regions_msg(g, obstacles, REGIONS), 0)
    for k in STEPS:
        sim = {"step": k, "target": 10, "seen": "", "drones": " ".join(DRONES)}
        sim |= {"agent:drone_a": 0, "agent:drone_b": 3, "done": k == STEPS[-1]}
        put(topics.SIM_STATUS, to_status("team_sim_node", {a: str(v) for a, v in sim.items()}), k)
        put(topics.TARGET_TRUTH, pose_msg(g, 10, k), k)
        for i, ns in enumerate(DRONES):
            put(topics.AGENT_POSE, pose_msg(g, (0, 3)[i], k), k, ns)
            put(topics.DETECTION, detection_msg(g, k, None), k, ns)
            put(topics.BELIEF_EXACT, belief_msg(g, obstacles, BELIEFS[i], k), k, ns)
            put(topics.BELIEF_ABSTRACT, belief_msg(g, obstacles, BELIEFS[i], k), k, ns)
            status = drone_status(k, i, guarantee=not (i == 1 and k == lost_at))
            put(topics.EXECUTOR_STATUS, to_status("executor_node", status), k, ns)
    writer.close()


def test_a_team_summary_leads_with_the_composed_bound_then_a_row_a_drone(tmp_path: Path) -> None:
    write_team_bag(tmp_path / "bag")
    files = report.write_report(tmp_path / "bag", tmp_path / "out", cell_px=PX)
    s = files.summary
    team = s["team"]
    assert team["drones"] == list(DRONES)
    assert team["composed_from"] == {"drone_a": 3, "drone_b": 2}
    assert team["composed_bound"] == 3 + 2 - 1
    assert team["largest_union_belief"] == len(BELIEFS[0] | BELIEFS[1])
    assert team["largest_union_unseen"] == 4 and team["union_unseen_within_bound"] is True
    assert team["every_guarantee_held"] is True and s["spec_held"] is True
    # no drone's figure stands at the top as if it were the team's
    assert not {"threshold", "G p3", "largest_exact"} & set(s)
    assert [d["name"] for d in s["drones"]] == list(DRONES)
    assert [d["region"] for d in s["drones"]] == ["a", "b"]
    assert [d["threshold"] for d in s["drones"]] == [3, 2]
    assert [d["decisions_with_guarantee"] for d in s["drones"]] == [2, 2]
    lines = files.summary_text.read_text().splitlines()
    assert lines[0] == "team: 2 drones (drone_a, drone_b)"
    assert lines[1] == "team composed bound: 4 (G p4 for the team: K 3 + 2 - 1)"
    assert lines[2] == "team largest union belief: 5 cells, 4 unseen (within the bound)"
    assert lines[3] == "team guarantees: held by drone_a, drone_b"
    header = lines[6].split()
    assert header[:3] == ["drone", "region", "K"]
    assert lines[7].split()[:5] == ["drone_a", "a", "3", "held", "2/2"]
    assert lines[8].split()[:5] == ["drone_b", "b", "2", "held", "2/2"]
    assert not any(line.startswith(("threshold:", "largest_exact:")) for line in lines)


def test_a_drone_that_lost_its_guarantee_is_named_and_the_team_has_not_held(
    tmp_path: Path,
) -> None:
    write_team_bag(tmp_path / "bag", lost_at=1)
    files = report.write_report(tmp_path / "bag", tmp_path / "out", cell_px=PX)
    team = files.summary["team"]
    assert team["every_guarantee_held"] is False
    b = files.summary["drones"][1]
    assert b["guarantee_held"] is False and b["decisions_with_guarantee"] == 1
    text = files.summary_text.read_text()
    assert "team guarantees: held by drone_a; NOT held by drone_b" in text
    assert "NOT held 1/2" in text


def test_the_team_plot_has_a_line_a_drone_the_union_and_the_composed_bound(
    tmp_path: Path,
) -> None:
    write_team_bag(tmp_path / "bag")
    run = report_run.load_run(read_bag(tmp_path / "bag"))
    series = report_plot.plot_series(run)
    assert [line.label for line in series] == [
        "drone_a: exact belief",
        "drone_b: exact belief",
        "team: union of the beliefs",
    ]
    assert series[-1].ys == [5, 5, 5] and series[0].ys == [3, 3, 3]
    assert report_plot.threshold_line(run, 4) == ("team bound = 4", 4)
    assert report_plot.x_label(run) == "step"
    colours = {line.color for line in series}
    assert len(colours) == 3  # every line its own colour


def test_team_frames_outline_the_regions_and_name_the_drones(tmp_path: Path) -> None:
    write_team_bag(tmp_path / "bag")
    run = report_run.load_run(read_bag(tmp_path / "bag"))
    assert run.regions[0] == 0 and run.regions[3] == 1 and run.regions[5] == -1
    painter = report_frames.FramePainter(run, PX)
    lay = painter.layout
    assert ("region", report_palette.REGION, "region boundary") in lay.legend
    pixels = rgb(painter.frame(1))
    # the boundary between columns 1 and 2 (regions a | b), not between columns 0 and 1
    y, x = lay.cell_box(2)
    assert at(pixels, (y + PX // 2, x)) == report_palette.REGION
    y, x = lay.cell_box(1)
    assert at(pixels, (y + PX // 2, x)) != report_palette.REGION
    # each drone's name beside its cell: "a" right of cell 0, "b" left of cell 3
    ink = np.all(pixels == report_palette.INK, axis=-1)
    y, x = lay.cell_box(1)
    assert ink[y : y + PX, x : x + PX].any()
    y, x = lay.cell_box(2)
    assert ink[y : y + PX, x : x + PX].any()
    run.drones = {}
    bare = np.all(rgb(report_frames.FramePainter(run, PX).frame(1)) == report_palette.INK, axis=-1)
    y, x = lay.cell_box(1)
    assert not bare[y : y + PX, x : x + PX].any()


def test_the_smallest_map_gets_cells_large_enough_and_a_legend_beside_it() -> None:
    small = GridGeometry(5, 5)
    px = report_frames.auto_cell_px(small)
    lay = report_frames.frame_layout(small, px, last_step=100, truth=True)
    assert lay.width >= 600
    assert lay.legend_left >= lay.grid_left + 5 * px  # beside the grid, not over it
    assert report_frames.auto_cell_px(GridGeometry(40, 60)) == report_palette.MIN_CELL_PX


def test_a_run_on_time_is_plotted_against_seconds_with_its_flight_path_named() -> None:
    run = report_run.Run(GridGeometry(3, 4), frozenset({5}))
    run.executor = {
        k: decision(k, agent=0, waypoint=1, exact=2, unknown=2, abstract=3) for k in (0, 1, 2)
    }
    run.sim = {k: {"step": str(k)} for k in (0, 1, 2)}
    run.decided_at = {0: 100.0, 1: 100.5, 2: 101.25}
    run.agent_path = [(100.0, 0.5, 2.5), (100.5, 1.5, 2.5)]
    run.target_path = [(100.0, 3.5, 0.5)]
    assert report_plot.x_label(run) == "time (s)"
    assert report_plot.plot_series(run)[0].xs == [0.0, 0.5, 1.25]
    legend = report_frames.run_legend(run, truth=True)
    assert [words for _, _, words in legend] == [
        "flight path since the last frame",
        "target's path (true)",
    ]
    assert report_frames.run_legend(run, truth=False) == list(report_frames.PATH_LEGEND)
