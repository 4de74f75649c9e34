"""Issue 13's workflow, end to end: a user's own Nav2 map to a recorded run and a report.

A TurtleBot3-style map of our own making (map_server YAML + PGM with an origin that is
not zero, ``scripts/example_map.py``) and an overlay in map metres go through
``import-map`` and ``solve``; then the simulator, the executor (given the imported world
too, so it knows the geometry without our map) and a recorder run over real DDS. The
map on ``surveillance/map`` must carry the map's resolution and origin, waypoints must
be cell centres in that frame, and the markers and ``/clock`` must be heard with their
types, frames and stamps. The bag is read back by an independent reader and turned
into a report.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bag_readers import read_mcap
from closed_loop import example_map, least_recorded, run_closed_loop, wait_hearing
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
from PIL import Image
from rosgraph_msgs.msg import Clock
from visualization_msgs.msg import Marker, MarkerArray

from ros_harness import NodeProcess, TopicProbe, run_report, stop_cleanly
from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.grid import GridGeometry
from surveillance_sim.harness.observer import RecorderWatch
from surveillance_synth.formats.world_file import load_world

ROOT = Path(__file__).resolve().parents[1]
STEPS = 25
CELL = 0.5


@pytest.fixture
def flat(tmp_path: Path) -> tuple[Any, Path, Path]:
    """The example map module, and its map YAML and overlay written into ``tmp_path``."""
    example: Any = example_map()
    map_yaml, overlay = example.write_example(tmp_path / "maps")
    return example, map_yaml, overlay


def _cli(env: dict[str, str], *args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "surveillance_synth", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
    )


def hearing(probe: TopicProbe, watch: RecorderWatch, procs: list[NodeProcess]) -> None:
    """Before the simulator starts: the recorder hears the executor, and so does the probe's
    markers subscription (the layout's markers go out with the first decision's)."""
    wait_hearing(watch, probe, ["recorder_node"], procs)
    probe.wait_for(
        lambda: probe.hears_publishers([topics.MARKERS]),
        30.0,
        what="the probe to hear the executor's markers",
        watch=procs,
    )


def test_your_own_map_from_the_map_file_to_a_recorded_run_and_its_report(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    node_env: dict[str, str],
    tmp_path: Path,
    flat: tuple[Any, Path, Path],
) -> None:
    example, map_yaml, overlay = flat
    world_path = tmp_path / "flat.yaml"
    done = _cli(
        node_env, "import-map", map_yaml, "--overlay", overlay, "--cell", CELL, "-o", world_path
    )
    assert done.returncode == 0, done.stderr
    strategy = tmp_path / "strategy.json"
    done = _cli(node_env, "solve", world_path, "--strategy-out", strategy, "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["realizable"] is True
    world = load_world(world_path)
    origin = tuple(example.ORIGIN)
    assert (world.cell_size, world.origin) == (CELL, origin)
    grid = world.grid
    placed = GridGeometry(grid.rows, grid.cols, CELL, "map", origin)

    maps = probe.subscribe(topics.MAP, OccupancyGrid, qos.LATCHED)
    markers = probe.subscribe(topics.MARKERS, MarkerArray, qos.STEP)
    clock = probe.subscribe(topics.CLOCK, Clock, qos.CLOCK)
    waypoints = probe.subscribe(topics.WAYPOINT, PoseStamped, qos.STEP)
    poses = probe.subscribe(topics.AGENT_POSE, PoseStamped, qos.STEP)
    bag = tmp_path / "bag"
    watch = RecorderWatch(probe.node)
    recorder = launch("surveillance_sim", "recorder_node", ros_args=["-p", f"bag:={bag}"])
    probe.wait_for(
        lambda: watch.started(["recorder_node"]), 30.0, what="the recorder", watch=[recorder]
    )
    obs = run_closed_loop(
        launch,
        probe,
        world_path,
        strategy,
        STEPS,
        executor_args=["-p", f"world:={world_path}"],
        policy="evasive",
        seed=5,
        wait_subscribers=2,  # the probe's observer and the recorder
        wait_nodes=["recorder_node"],
        before_sim=lambda procs: hearing(probe, watch, [recorder, *procs]),
    )
    heard = {
        topic: least_recorded(m.header.stamp.sec for m in heard_on)
        for topic, heard_on in ((topics.AGENT_POSE, poses), (topics.WAYPOINT, waypoints))
    }
    probe.wait_for(
        lambda: watch.wrote(["recorder_node"], heard),
        60.0,
        what=f"the recorder to write what the probe heard ({heard})",
        watch=[recorder],
    )
    stop_cleanly(recorder)

    # the published map overlays the user's map: its resolution, origin and frame
    assert maps, "no map heard"
    m = maps[-1]
    assert m.header.frame_id == "map"
    assert (m.info.resolution, m.info.width, m.info.height) == (CELL, grid.cols, grid.rows)
    assert (m.info.origin.position.x, m.info.origin.position.y) == origin
    # waypoints and poses are free cells' centres in that frame
    free = set(grid.free)
    assert len(waypoints) >= STEPS
    for msg in (*waypoints, *poses):
        p = msg.pose.position
        cell = placed.cell_at(p.x, p.y)
        assert cell in free and placed.centre(cell) == (p.x, p.y), (p.x, p.y)
    # the run kept its guarantee on the imported world
    for step in range(STEPS + 1):
        assert obs.executor[step]["holds:p30"] == "True", obs.executor[step]
        assert int(obs.executor[step]["exact_unknown"]) <= 30
    # markers: the executor's and the simulator's namespaces, in the map frame, stamped
    pose_at = {msg.header.stamp.sec: msg.pose.position for msg in poses}
    namespaces = set()
    for array in markers:
        for marker in array.markers:
            namespaces.add(marker.ns)
            assert marker.header.frame_id == "map"
            assert marker.header.stamp.nanosec == 0 and 0 <= marker.header.stamp.sec <= STEPS
            if marker.ns == "agent":
                at = pose_at[marker.header.stamp.sec]
                assert (marker.pose.position.x, marker.pose.position.y) == (at.x, at.y)
                assert marker.type == Marker.SPHERE
    assert {"agent", "seen", "waypoint", "belief", "partition", "label:goal", "target_truth"} <= (
        namespaces
    )
    # /clock is each step's stamp
    ticks = [(c.clock.sec, c.clock.nanosec) for c in clock]
    assert ticks, "no /clock heard"
    assert all(ns == 0 for _, ns in ticks)
    assert {s for s, _ in ticks} <= set(range(STEPS + 1))
    assert ticks == sorted(ticks)

    # the bag, read by the mcap library, holds the run on the imported map
    records = read_mcap(next(bag.glob("*.mcap")))
    in_bag = {r.topic for r in records}
    assert f"/{topics.MAP}" in in_bag and f"/{topics.AGENT_POSE}" in in_bag
    bag_map = next(r for r in records if r.topic == f"/{topics.MAP}").fields
    assert bag_map["info"]["resolution"] == CELL
    assert bag_map["info"]["origin"]["position"]["x"] == origin[0]

    # and the report draws it
    out = tmp_path / "report"
    report = run_report([str(bag), "--out", str(out)], node_env)
    assert report.returncode == 0, report.stderr
    frames = sorted((out / "frames").glob("step_*.png"))
    assert len(frames) == STEPS + 1
    first = np.asarray(Image.open(frames[0]).convert("RGB"))
    assert first.shape[0] > grid.rows and first.shape[1] > grid.cols
    gif = Image.open(out / "run.gif")
    assert gif.format == "GIF" and gif.n_frames == STEPS + 1


def test_the_nodes_take_the_map_and_its_overlay_directly(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    node_env: dict[str, str],
    tmp_path: Path,
    flat: tuple[Any, Path, Path],
) -> None:
    """No world file at all: ``solve``, ``sim_node`` and ``executor_node`` read the map."""
    example, map_yaml, overlay = flat
    strategy = tmp_path / "strategy.json"
    map_args = ["--overlay", overlay, "--cell", CELL]
    done = _cli(node_env, "solve", map_yaml, *map_args, "--strategy-out", strategy)
    assert done.returncode == 0, done.stderr
    params = ["-p", f"overlay:={overlay}", "-p", f"cell_size:={CELL}"]
    maps = probe.subscribe(topics.MAP, OccupancyGrid, qos.LATCHED)
    steps = 10
    obs = run_closed_loop(
        launch,
        probe,
        map_yaml,
        strategy,
        steps,
        executor_args=["-p", f"world:={map_yaml}", *params],
        overlay=str(overlay),
        cell_size=CELL,
        policy="random",
        seed=2,
        # the map is latched: heard while the simulator is up (a 10-step run can end first)
        during=lambda _obs, procs: probe.wait_for(
            lambda: bool(maps), 30.0, what="the latched map", watch=procs
        ),
    )
    m = maps[-1]
    origin = tuple(example.ORIGIN)
    assert m.info.resolution == CELL
    assert (m.info.origin.position.x, m.info.origin.position.y) == origin
    for step in range(steps + 1):
        assert obs.executor[step]["holds:p30"] == "True"
        assert obs.executor[step]["fault:belief_escaped"] == "0"


def test_kstar_under_a_limit_keeps_the_bracket_it_proved(
    node_env: dict[str, str], tmp_path: Path, flat: tuple[Any, Path, Path]
) -> None:
    """Issue 20: ``kstar`` stopped by ``--max-states`` on a user's map answers with what it
    settled (exit 3): ``k_upper`` with its strategy written and verified, ``k_lower``, and
    the least K of the run without a limit lies between them."""
    _, map_yaml, overlay = flat
    world = tmp_path / "flat.yaml"
    done = _cli(node_env, "import-map", map_yaml, "--overlay", overlay, "--cell", CELL, "-o", world)
    assert done.returncode == 0, done.stderr
    whole = _cli(node_env, "kstar", world, "--json")
    assert whole.returncode == 0, whole.stderr
    k_star = json.loads(whole.stdout)["k_star"]
    strategy = tmp_path / "upper.json"
    cut = _cli(
        node_env, "kstar", world, "--json", "--max-states", "10000", "--strategy-out", strategy
    )
    assert cut.returncode == 3, cut.stderr
    assert cut.stderr.count("\n") == 1 and "--max-states 10000" in cut.stderr
    answer = json.loads(cut.stdout)
    assert answer["k_star"] is None and "--max-states" in answer["limit"]
    # the total counts the check the limit stopped too, not only the finished ones
    assert answer["seconds"] > sum(c["seconds"] for c in answer["checks"])
    upper, lower = answer["k_upper"], answer["k_lower"]
    assert upper is not None and lower <= k_star <= upper, (lower, k_star, upper)
    assert answer["strategy"]["k"] == upper and answer["strategy"]["verified"] is True
    assert answer["checks"] and all(c["realizable"] for c in answer["checks"] if c["k"] >= upper)
    verdict = _cli(node_env, "verify", world, strategy, "--spec", f"G p{upper}")
    assert verdict.returncode == 0, verdict.stdout
    text = _cli(node_env, "kstar", world, "--max-states", "10000")
    assert text.returncode == 3 and f"K* in [{lower}, {upper}]" in text.stdout, text.stdout
    # the bracket resumed without the limit: the same least K, proved, from inside it
    resumed = _cli(node_env, "kstar", world, "--json", "--bracket", str(lower), str(upper))
    assert resumed.returncode == 0, resumed.stderr
    again = json.loads(resumed.stdout)
    assert again["k_star"] == k_star and again["proved"] is True
    assert all(lower - 1 <= c["k"] <= upper for c in again["checks"])
