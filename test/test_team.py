"""A team over DDS: team_sim_node and one executor_node a region, each in its namespace.

The regions and their strategies come from ``regions --count 3 --kstar`` (each proved);
the drones share their evidence as peers. Every drone's region guarantee is checked on
the truth: at every step the true target, projected to the region, is in the region's
exact belief, and the executor claims its ``G pK`` on every decision.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import OccupancyGrid

from ros_harness import (
    PROBE_NAME,
    NodeProcess,
    TopicProbe,
    run_report,
    stop_cleanly,
    truth_during,
)
from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import belief_cells, belief_grid_cells, pose_cell
from surveillance_msgs_py.robot import seconds_stamp
from surveillance_msgs_py.status import from_status
from surveillance_sim.harness.observer import RecorderWatch
from surveillance_sim.harness.team import on_time_params, start_team, team_nodes
from surveillance_sim.recording.bag import read_bag
from surveillance_sim.report.frames import render_frame
from surveillance_sim.report.palette import AGENT, PALETTE
from surveillance_sim.report.run import load_run
from surveillance_synth.formats.world_file import load_world
from surveillance_synth.runtime.world_params import world_geometry
from synth_testlib import run_cli

HALLS = """\
format: surveillance-world/1
name: halls
map: |
  A.......#.........#......
  ........#.........#......
  ...##.......##.......##..
  ........#.........#......
  ........#.........#.....T
target: {speed: 1, may_stay: true}
sensor: {range: 5}
"""
STEPS = 40


def drone_reports(
    probe: TopicProbe, regions: Iterable[str]
) -> tuple[dict[str, list[DiagnosticStatus]], dict[str, list[OccupancyGrid]]]:
    """Each region's drone's executor statuses and exact beliefs, as the probe hears them."""
    status: dict[str, list[DiagnosticStatus]] = {}
    beliefs: dict[str, list[OccupancyGrid]] = {}
    for name in regions:
        ns = f"/drone_{name}"
        status[name] = probe.subscribe(f"{ns}/{topics.EXECUTOR_STATUS}", DiagnosticStatus, qos.STEP)
        beliefs[name] = probe.subscribe(f"{ns}/{topics.BELIEF_EXACT}", OccupancyGrid, qos.STEP)
    return status, beliefs


def start_heard(
    nodes: list[Any],
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    recorder: RecorderWatch,
    regions: Iterable[str],
) -> list[NodeProcess]:
    """Start the team's executors, wait until the probe's subscriptions to their status
    and belief match their publishers and the recorder has discovered every drone's
    topics, then start the simulator (procs: the simulator first).

    A lockstep run of 40 steps is over within a second, and the simulator then leaves:
    a subscriber that matched an executor later would miss its decisions.
    """
    executors = start_team(nodes[1:], launch)
    ns = [f"/drone_{r}" for r in regions]
    heard = [f"{n}/{t}" for n in ns for t in (topics.EXECUTOR_STATUS, topics.BELIEF_EXACT)]
    published = (
        topics.WAYPOINT,
        topics.EXECUTOR_STATUS,
        topics.BELIEF_EXACT,
        topics.BELIEF_ABSTRACT,
    )
    executor_topics = [f"{n}/{t}" for n in ns for t in published]
    probe.wait_for(
        lambda: (
            probe.hears_publishers(heard) and recorder.hears(["recorder_node"], executor_topics)
        ),
        60,
        what="the probe and the recorder to match every executor",
        watch=executors,
    )
    return [*start_team(nodes[:1], launch), *executors]


def team_recorder(
    launch: Callable[..., NodeProcess], bag: Path, regions: Iterable[str]
) -> NodeProcess:
    """A recorder of every topic of the team (``topics.team_topics``) into ``bag``."""
    recorded = topics.team_topics([f"drone_{name}" for name in regions])
    return launch(
        "surveillance_sim",
        "recorder_node",
        ros_args=["-p", f"bag:={bag}", "-p", "topics:=[" + ", ".join(recorded) + "]"],
    )


def solved_regions(tmp_path: Path) -> tuple[Path, dict[str, Any]]:
    """``regions --count 3 --kstar`` on the halls: the world with regions, each answer.

    The team's composed bound it proved goes into :data:`TEAM_BOUND`.
    """
    source = tmp_path / "halls.yaml"
    source.write_text(HALLS)
    world_path = tmp_path / "halls-regions.yaml"
    proofs = tmp_path / "proofs"
    proofs.mkdir()
    solved = run_cli(
        "regions",
        source,
        "--count",
        "3",
        "--candidates",
        "0",  # METIS's one cut: three regions, so three drones fly
        "-o",
        world_path,
        "--kstar",
        "--proof-dir",
        proofs,
        "--json",
    )
    assert solved.returncode == 0, solved.stderr
    answer = json.loads(solved.stdout)
    regions = {r["region"]: r for r in answer["regions"]}
    assert len(regions) == 3 and all(r["proved"] for r in regions.values())
    assert isinstance(answer["team_bound"], int)
    TEAM_BOUND[world_path] = answer["team_bound"]
    return world_path, regions


#: Each solved world's composed bound, as ``regions --kstar`` proved it.
TEAM_BOUND: dict[Path, int] = {}


def test_three_drones_keep_their_region_guarantees_on_the_truth(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    node_env: dict[str, str],
    tmp_path: Path,
) -> None:
    world_path, regions = solved_regions(tmp_path)
    strategies = {name: Path(r["strategy"]["file"]) for name, r in regions.items()}

    status, beliefs = drone_reports(probe, strategies)
    truth = probe.subscribe(f"/{topics.TARGET_TRUTH}", PoseStamped, qos.STEP)
    sim_status = probe.subscribe(f"/{topics.SIM_STATUS}", DiagnosticStatus, qos.STEP)

    bag = tmp_path / "team-bag"
    watch = RecorderWatch(probe.node)
    recorder = team_recorder(launch, bag, strategies)
    nodes = team_nodes(
        world_path,
        strategies,
        sim_params=[
            f"max_steps:={STEPS}",
            "wait_subscribers:=2",
            "waypoint_timeout:=5.0",
            "policy:=random",
            "seed:=2",
        ],
    )
    probe.wait_for(lambda: watch.started(["recorder_node"]), 30, what="the recorder")
    procs = start_heard(nodes, launch, probe, watch, strategies)
    probe.wait_for(
        lambda: any(from_status(m).get("done") == "True" for m in sim_status),
        240,
        what=f"the team's {STEPS} steps",
        watch=procs,
    )
    probe.wait_for(
        lambda: all(
            any(int(from_status(m)["step"]) == STEPS for m in status[n]) for n in strategies
        ),
        60,
        what="every drone's last decision",
        watch=procs,
    )
    for proc in procs:
        stop_cleanly(proc)
    stop_cleanly(recorder)

    check_on_truth(
        world_path, regions, status=status, beliefs=beliefs, truth=truth, sim_status=sim_status
    )
    check_report(bag, list(strategies), node_env, tmp_path, bound=TEAM_BOUND[world_path])


def check_report(
    bag: Path,
    regions: list[str],
    env: dict[str, str],
    tmp_path: Path,
    *,
    bound: int,
    on_time: bool = False,
) -> None:
    """The bag holds every drone and the regions; its report draws the drones, and its
    summary states the team's composed bound (``bound``, as ``regions --kstar`` proved
    it) and every drone by name, then sums up each."""
    run = load_run(read_bag(bag))
    assert run.continuous == on_time
    assert sorted(run.drones) == [f"drone_{r}" for r in regions]
    step = max(s for s in run.steps if all(s in cells for cells in run.drones.values()))
    # the regions are disjoint (no margin): three drones, three cells, three markers
    assert len({cells[step] for cells in run.drones.values()}) == len(regions)
    agent = PALETTE.index(AGENT)
    every = (np.asarray(render_frame(run, step)) == agent).sum()
    run.drones = {"one": run.drones[f"drone_{regions[0]}"]}
    assert every > (np.asarray(render_frame(run, step)) == agent).sum()
    out = tmp_path / "report"
    report = run_report([str(bag), "--out", str(out)], env)
    assert report.returncode == 0, report.stderr
    summary = json.loads((out / "summary.json").read_text())
    names = [f"drone_{r}" for r in regions]
    team = summary["team"]
    assert team["composed_bound"] == bound
    assert sorted(team["drones"]) == names == sorted(d["name"] for d in summary["drones"])
    assert [d["region"] for d in summary["drones"]] == regions
    assert all(d["spec_held"] and d["guarantee_held"] for d in summary["drones"])
    assert summary["spec_held"] is True and team["every_guarantee_held"] is True
    if not on_time:  # the drones' beliefs of one step: their unseen cells within the bound
        assert team["union_unseen_within_bound"] is True
    text = (out / "summary.txt").read_text().splitlines()
    assert text[0] == f"team: 3 drones ({', '.join(names)})"
    assert text[1].startswith(f"team composed bound: {bound} ")
    table = text[text.index("") + 1 :]
    assert [line.split()[0] for line in table[1:4]] == names
    # the frames outline the regions
    assert sorted(set(run.regions) - {-1}) == list(range(len(regions)))
    assert report.stdout.count("composed bound") == 1, report.stdout
    assert len(list((out / "frames").glob("step_*.png"))) == len(run.steps)


def check_on_truth(
    world_path: Path,
    regions: dict[str, Any],
    *,
    status: dict[str, list[DiagnosticStatus]],
    beliefs: dict[str, list[OccupancyGrid]],
    truth: list[PoseStamped],
    sim_status: list[DiagnosticStatus],
) -> None:
    """Every decision claims its guarantee; every region's belief holds the true target."""
    world = load_world(world_path)
    g = world_geometry(world, "map")
    truth_at = {pose_cell(g, m)[0]: pose_cell(g, m)[1] for m in truth}
    assert set(range(STEPS + 1)) <= set(truth_at)
    last = from_status(sim_status[-1])
    for name in regions:
        assert last[f"missed_waypoints:drone_{name}"] == "0"
        assert last[f"illegal_waypoints:drone_{name}"] == "0"
        assert last[f"foreign_waypoints:drone_{name}"] == "0"
    narrowed = 0
    for name, r in regions.items():
        cells = world.regions[name]
        k = r["k_star"]
        decided = {}
        for m in status[name]:
            v = from_status(m)
            decided[int(v["step"])] = v
            assert v["guarantee"] == "True", v
            assert v[f"holds:p{k}"] == "True", v
        assert set(decided) == set(range(STEPS + 1))
        narrowed = max(narrowed, int(decided[STEPS].get("info:peer_narrowed", "0")))
        for msg in beliefs[name]:
            step, belief = belief_cells(msg)
            target = truth_at[step]
            if target in cells:  # the projected truth is a region cell: it is believed
                assert target in belief, (name, step, target, sorted(belief))
            else:
                assert not belief - cells  # only region cells are drawn ('out' is none)
    assert narrowed > 0  # the drones' evidence was shared


DECISIONS = 25


def test_three_drones_on_time_keep_their_region_guarantees_on_the_truth(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    node_env: dict[str, str],
    tmp_path: Path,
) -> None:
    """The team in continuous time: each executor on the simulator's clock, its drone
    flying to its setpoints, its detector silent when it sees nothing, the peers'
    sightings narrowing its belief. Every decision claims its region's guarantee without
    a fault or an input error; the true target, projected to the region, is in the
    region's exact belief at an instant its observation is of; the bag's report draws
    and sums up all three."""
    world_path, regions = solved_regions(tmp_path)
    strategies = {name: Path(r["strategy"]["file"]) for name, r in regions.items()}
    status, beliefs = drone_reports(probe, strategies)
    truth = probe.subscribe(f"/{topics.TARGET_TRUTH}", PoseStamped, qos.STEP)
    bag = tmp_path / "team-bag"
    recorder = team_recorder(launch, bag, strategies)
    sim_params, executor_params = on_time_params()
    nodes = team_nodes(
        world_path,
        strategies,
        sim_params=[*sim_params, "policy:=random", "seed:=4"],
        executor_params=executor_params,
    )
    procs = start_team(nodes, launch)
    probe.wait_for(
        lambda: all(len(status[n]) >= DECISIONS and len(beliefs[n]) >= DECISIONS for n in status),
        240,
        what=f"{DECISIONS} decisions of every drone",
        watch=[*procs, recorder],
    )
    stop_cleanly(recorder)  # first: it drains what is on its way while the others publish
    for proc in procs:
        stop_cleanly(proc)
    world = load_world(world_path)
    g = world_geometry(world, "map")
    narrowed = 0
    for name, r in regions.items():
        decisions = list(zip(status[name], beliefs[name], strict=False))
        check_on_time(world.regions[name], r["k_star"], decisions, truth, g)
        narrowed += int(from_status(status[name][-1]).get("info:peer_narrowed", "0"))
    assert narrowed > 0  # the peers' sightings narrowed beliefs (and contradicted none)
    check_report(
        bag, list(strategies), node_env, tmp_path, bound=TEAM_BOUND[world_path], on_time=True
    )


def check_on_time(
    region: frozenset[int],
    k: int,
    decisions: list[tuple[DiagnosticStatus, OccupancyGrid]],
    truth: list[PoseStamped],
    g: Any,
) -> None:
    """A region drone's decisions on time: its guarantee claimed, no fault, no input
    error, and the projected truth in its exact belief at an instant its observation is
    of (a region cell in the drawn belief; a cell outside: the belief holds 'out', which
    has no cell, so the belief is larger than what it draws)."""
    during = truth_during(truth, g)
    checked = 0
    for msg, belief in decisions[1:]:
        v = from_status(msg)
        assert v["guarantee"] == "True" and v[f"holds:p{k}"] == "True", v
        bad = {key: n for key, n in v.items() if key.startswith(("fault:", "input:")) and int(n)}
        assert not bad, (bad, v["step"])
        cells = belief_grid_cells(belief)
        assert not cells - region  # only region cells are drawn
        # the status and the belief are one decision's (paired in the order published):
        # the belief draws the exact belief's cells, all but 'out'
        assert len(cells) <= int(v["exact_size"]) <= len(cells) + 1, (v["step"], sorted(cells))
        since, at = float(v["observed_since"]), float(v["observed_at"])
        here = during(since, at)
        if here is None:
            continue
        checked += 1
        out = int(v["exact_size"]) > len(cells)
        assert here & cells or (out and here - region), (since, at, v, here, sorted(cells))
    assert checked >= DECISIONS // 2


def test_a_lying_peer_that_contradicts_a_drone_is_a_conflict_and_claims_nothing(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    """A peer named in one drone's sources lies: when that drone knows the target is at
    one cell (its first decision: the target at its initial cell, in the drone's region),
    a sighting at the far end of the halls comes on another drone's detection topic. The
    drone's own evidence rules it out: ``peer_conflict``, the lie not taken in (then or
    later), no guarantee claimed for that decision, and the truth stays in the belief."""
    world_path, regions = solved_regions(tmp_path)
    strategies = {name: Path(r["strategy"]["file"]) for name, r in regions.items()}
    status, beliefs = drone_reports(probe, strategies)
    truth = probe.subscribe(f"/{topics.TARGET_TRUTH}", PoseStamped, qos.STEP)
    sim_params, executor_params = on_time_params()
    nodes = team_nodes(
        world_path,
        strategies,
        sim_params=[*sim_params, "policy:=random", "seed:=4"],
        executor_params=executor_params,
    )
    world = load_world(world_path)
    g = world_geometry(world, "map")
    start = world.grid.target_start
    a = next(r for r in strategies if start in world.regions[r])  # the lied-to drone
    b = next(r for r in strategies if r != a)  # the peer whose topic carries the lie
    region = world.regions[a]
    far = max(world.grid.free, key=lambda c: min(_distance(c, r, g.cols) for r in region))
    lie = probe.publisher(f"/drone_{b}/{topics.DETECTION}", PointStamped, qos.STEP)
    told: list[float] = []

    def lie_on(msg: DiagnosticStatus) -> None:
        v = from_status(msg)
        if v["exact_size"] == "1" and len(told) < 3:
            forged = PointStamped()
            forged.header.frame_id = g.frame
            forged.header.stamp = seconds_stamp(float(v["observed_at"]))
            forged.point.x, forged.point.y = g.centre(far)
            lie.publish(forged)
            told.append(float(v["observed_at"]))

    probe.node.create_subscription(
        DiagnosticStatus, f"/drone_{a}/{topics.EXECUTOR_STATUS}", lie_on, qos.STEP
    )
    # drone a names the test's probe among its sources: a lying peer
    trusting = ("-p", f"sources:=['/team_sim_node', '/{PROBE_NAME}']")
    nodes = [
        dataclasses.replace(n, ros_args=(*n.ros_args, *trusting))
        if f"__ns:=/drone_{a}" in n.ros_args
        else n
        for n in nodes
    ]
    procs = start_team(nodes, launch)
    probe.wait_for(
        lambda: bool(status[a]) and int(from_status(status[a][-1])["fault:peer_conflict"]) >= 1,
        240,
        what="drone a's peer_conflict",
        watch=procs,
    )
    probe.wait_for(
        lambda: len(status[a]) >= DECISIONS, 240, what="drone a's decisions", watch=procs
    )
    for proc in procs:
        stop_cleanly(proc)
    during = truth_during(truth, g)
    checked = 0
    decided = list(zip(status[a], beliefs[a], strict=False))
    for msg, belief in decided[1:]:
        v = from_status(msg)
        if "peer_conflict" in v["no_guarantee"]:
            assert v["guarantee"] == "False", v
        here = during(float(v["observed_since"]), float(v["observed_at"]))
        if here is None or v["guarantee"] != "True":
            continue
        checked += 1
        cells = belief_grid_cells(belief)
        out = int(v["exact_size"]) > len(cells)
        assert here & cells or (out and here - region), (v["step"], here, sorted(cells))
    assert told and checked >= 5
    assert any("peer_conflict" in from_status(m)["no_guarantee"] for m in status[a])


def _distance(c: int, d: int, cols: int) -> int:
    """Grid (Manhattan) distance of two cells."""
    (r0, c0), (r1, c1) = divmod(c, cols), divmod(d, cols)
    return abs(r0 - r1) + abs(c0 - c1)
