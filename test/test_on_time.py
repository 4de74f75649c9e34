"""The executor on a robot's clock over real DDS (``clock:=time``).

A small "drone" in the test process speaks as a real one does: ``nav_msgs/Odometry`` at
20 Hz stamped with the wall clock, a detector that publishes a ``PointStamped`` 1.5 m up
only when it sees the target and nothing otherwise, and a flight controller that
follows the latest setpoint. No step stamp anywhere. The wiring is what is tested here;
the logic (:mod:`surveillance_synth.runtime.timed_steps`) is tested in process.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from closed_loop import WORLDS, synthesize_to
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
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
from surveillance_msgs_py.convert import belief_grid_cells
from surveillance_msgs_py.grid import GridGeometry
from surveillance_msgs_py.status import from_status
from surveillance_sim.harness.drone import Drone, Flight
from surveillance_sim.harness.observer import EXECUTOR_TOPICS, RecorderWatch
from surveillance_sim.recording.bag import read_bag
from surveillance_sim.report.frames import render_frame
from surveillance_sim.report.palette import AGENT, PALETTE
from surveillance_sim.report.run import load_run
from surveillance_synth.formats.world_file import load_world
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize

ALTITUDE = 2.0


def staying_world(tmp_path: Path) -> Path:
    """The paper's 5x5 world with a target that may stay (as on time it may)."""
    text = (WORLDS / "paper5x5.yaml").read_text()
    path = tmp_path / "paper5x5_stay.yaml"
    path.write_text(
        text.replace("target: {speed: 1, may_stay: false}", "target: {speed: 1, may_stay: true}")
    )
    return path


def start_on_time(
    launch: Callable[..., NodeProcess],
    world: Path,
    strategy: Path,
    *,
    policy: str = "evasive",
    seed: int = 5,
    target_speed_mps: float = 0.2,
    sim: tuple[str, ...] = (),
    executor_first: Callable[[NodeProcess], None] | None = None,
) -> tuple[NodeProcess, NodeProcess]:
    """The simulator in continuous mode (3x real time) and the executor on its clock.

    ``executor_first`` is called with the executor before the simulator starts (to wait
    for a recorder to hear it); otherwise the simulator starts first.
    """
    sim_args = [
        "-p", f"world:={world}", "-p", "mode:=continuous", "-p", f"policy:={policy}",
        "-p", "goal_cells:=[0]", "-p", "real_time_factor:=3.0",
        "-p", f"target_speed_mps:={target_speed_mps}", "-p", f"seed:={seed}", *sim,
    ]  # fmt: skip
    executor_args = [
        "-p", f"strategy:={strategy}", "-p", f"world:={world}", "-p", "clock:=time",
        "-p", "use_sim_time:=true", "-p", f"target_max_speed:={target_speed_mps}",
        "-p", "detection_timeout:=0.3",
        # the default 1 s of wall time at 3x: a busy machine delays the clock's messages
        # by a third of a second (CI, stop 34); test_honest_guarantees refuses off the clock
        "-p", "max_clock_offset:=3.0",
    ]  # fmt: skip
    if executor_first is None:
        sim_node = launch("surveillance_sim", "sim_node", ros_args=sim_args)
        executor = launch("surveillance_synth", "executor_node", ros_args=executor_args)
    else:
        executor = launch("surveillance_synth", "executor_node", ros_args=executor_args)
        executor_first(executor)
        sim_node = launch("surveillance_sim", "sim_node", ros_args=sim_args)
    return sim_node, executor


def truth_in_beliefs(
    decisions: list[tuple[DiagnosticStatus, OccupancyGrid]],
    truth: list[PoseStamped],
    g: GridGeometry,
) -> int:
    """Check the true target is in each exact belief at the instants its observation is
    of (a sighting: its stamp; a silence: some detector sample since the arrival);
    returns how many decisions could be checked (the truth heard spans their window)."""
    during = truth_during(truth, g)
    checked = 0
    for status, belief in decisions[1:]:
        v = from_status(status)
        cells = belief_grid_cells(belief)
        assert len(cells) == int(v["exact_size"])
        since, at = float(v["observed_since"]), float(v["observed_at"])
        here = during(since, at)
        if here is None:
            continue
        checked += 1
        assert here & cells, (since, at, v, here, sorted(cells))
    return checked


def test_a_wall_clock_drone_with_odometry_is_driven_and_streamed_setpoints(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    world = staying_world(tmp_path)
    result = synthesize(load_world(world).to_game(), parse_spec("G p5"))
    assert result.strategy is not None
    strategy = tmp_path / "p5.json"
    result.strategy.write(strategy)
    diagnostics = probe.subscribe("/diagnostics", DiagnosticArray, 50)
    statuses = probe.subscribe(topics.EXECUTOR_STATUS, DiagnosticStatus, qos.STEP)
    drone = Drone(probe.node, load_world(world), Flight(speed=1.0))
    executor = launch(
        "surveillance_synth",
        "executor_node",
        ros_args=[
            "-p", f"strategy:={strategy}",
            "-p", f"world:={world}",
            "-p", "clock:=time",
            "-p", "pose_type:=odometry",
            "-p", f"altitude:={ALTITUDE}",
            "-p", "setpoint_rate_hz:=20",
            "-p", "detection_timeout:=0.4",
            "-p", f"sources:=['{PROBE_NAME}']",  # the drone speaks on the probe's node
        ],
    )  # fmt: skip
    probe.wait_for(
        lambda: any(
            s.hardware_id.endswith("/executor_node") for a in diagnostics for s in a.status
        ),
        30.0,
        what="the executor on /diagnostics",
        watch=[executor],
    )

    def steps() -> int:
        return max((int(from_status(s)["step"]) for s in statuses), default=-1)

    probe.wait_for(lambda: steps() >= 12, 90.0, what="12 steps", watch=[executor])
    values = [from_status(s) for s in statuses]
    assert all(v["clock"] == "time" for v in values)
    assert not any(k.startswith("input:") and int(n) for v in values for k, n in v.items()), values[
        -1
    ]
    assert all(v["guarantee"] == "True" and v["exact_in_abstract"] == "True" for v in values)
    seen = [v for v in values if v["exact_size"] == "1" and int(v["step"]) > 0]
    assert drone.sightings and seen  # a detection 1.5 m up is taken
    # the goals: at the cell centres of legal moves, 2 m up, stamped with the wall clock
    goals = [g for _, g in drone.goals]
    assert {g.pose.position.z for g in goals} == {ALTITUDE}
    assert all(abs(g.header.stamp.sec - time.time()) < 600 for g in goals)
    # the stream: 20 Hz +- 10 % over 5 s, as a subscriber hears it
    before = len(drone.goals)
    probe.spin_for(5.0)
    window = [t for t, _ in drone.goals[before:]]
    rate = (len(window) - 1) / (window[-1] - window[0])
    assert 18.0 <= rate <= 22.0, rate
    stop_cleanly(executor)


@pytest.mark.parametrize(
    "case",
    [
        ("paper5x5", "G p5", "random"),
        ("paper5x5", "G p5", "evasive"),
        ("paper5x5", "G p5", "goal"),
        ("case1", "GF p1 & GF goal", "random"),
    ],
)
def test_a_continuous_run_keeps_the_guarantee_on_time(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    tmp_path: Path,
    case: tuple[str, str, str],
) -> None:
    """The simulator's drone, target and silent detector in continuous time, the executor on
    its clock: no fault, the belief inside its abstraction, the spec's G holds, and the true
    target is in the exact belief at the instants its observation is of."""
    world_name, spec, policy = case
    world = staying_world(tmp_path) if world_name == "paper5x5" else WORLDS / "case1.yaml"
    w = load_world(world)
    parsed = parse_spec(spec)
    safety = [str(a) for a in parsed.safety]
    partition = "p7" if world_name == "case1" else None
    strategy = synthesize_to(world, spec, partition, tmp_path / "s.json").path
    statuses = probe.subscribe(topics.EXECUTOR_STATUS, DiagnosticStatus, qos.STEP)
    beliefs = probe.subscribe(topics.BELIEF_EXACT, OccupancyGrid, qos.STEP)
    truth = probe.subscribe(topics.TARGET_TRUTH, PoseStamped, qos.STEP)
    sim, executor = start_on_time(launch, world, strategy, policy=policy)
    probe.wait_for(
        lambda: min(len(statuses), len(beliefs)) >= 30,
        120.0,
        what="30 decisions",
        watch=[sim, executor],
    )
    g = GridGeometry(w.grid.rows, w.grid.cols, 1.0)
    decisions = list(zip(statuses, beliefs, strict=False))  # one of each a decision, in order
    assert len(decisions) >= 30
    for status, _ in decisions[1:]:
        v = from_status(status)
        bad = {k: n for k, n in v.items() if k.startswith(("fault:", "input:")) and int(n)}
        assert not bad, (bad, v["step"], status.message)
        assert v["guarantee"] == "True" and v["exact_in_abstract"] == "True", (status.message, v)
        broken = [a for a in safety if v[f"holds:{a}"] != "True"]
        assert not broken, (broken, v["step"], v["exact_size"], v["exact_unknown"])
        assert int(v["target_steps"]) == 1 and float(v["time_margin_s"]) > 0, v
    checked = truth_in_beliefs(decisions, truth, g)
    assert checked >= 20
    last = from_status(decisions[-1][0])
    for atom in parsed.buchi:  # GF: visited again and again
        assert int(last[f"visits:{atom}"]) >= 2, (atom, last[f"visits:{atom}"])
    stop_cleanly(executor)
    stop_cleanly(sim)


def test_a_continuous_run_is_recorded_and_reported_with_positions(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    tmp_path: Path,
    node_env: dict[str, str],
) -> None:
    """A continuous run in a real bag, read back as the report reads it: one frame per
    decision with its beliefs, the drone's flown positions (not only cells) drawn as a
    trail, and the report's summary of the run's spec."""
    world = staying_world(tmp_path)
    strategy = synthesize_to(world, "G p5", None, tmp_path / "s.json").path
    statuses = probe.subscribe(topics.EXECUTOR_STATUS, DiagnosticStatus, qos.STEP)
    bag = tmp_path / "bag"
    watch = RecorderWatch(probe.node)
    recorder = launch("surveillance_sim", "recorder_node", ros_args=["-p", f"bag:={bag}"])
    probe.wait_for(
        lambda: watch.started(["recorder_node"]), 30.0, what="the recorder", watch=[recorder]
    )

    def heard(executor: NodeProcess) -> None:
        # the sim starts once the recorder hears the executor's topics: no decision unheard
        probe.wait_for(
            lambda: watch.hears(["recorder_node"], EXECUTOR_TOPICS),
            30.0,
            what="the recorder to hear the executor",
            watch=[recorder, executor],
        )

    sim, executor = start_on_time(launch, world, strategy, seed=3, executor_first=heard)
    probe.wait_for(
        lambda: len(statuses) >= 25, 120.0, what="25 decisions", watch=[sim, executor, recorder]
    )
    stop_cleanly(recorder)  # first: it drains what is on its way while the others publish
    stop_cleanly(executor)
    stop_cleanly(sim)

    run = load_run(read_bag(bag))
    assert run.continuous and len(run.executor) >= 25
    decided = sorted(run.executor)
    truth_from = run.target_path[0][0]  # the recorder may hear the simulator's truth late
    for step in decided[1:]:
        v = run.executor[step]
        assert len(run.exact[step]) == int(v["exact_size"]), (step, v)
        assert v["holds:p5"] == "True" and int(v["fault:step_too_slow"]) == 0, v
        assert run.agent[step] == int(v["agent"])
        assert step in run.truth or run.decided_at[step] < truth_from, step
    g = run.geometry
    centres = {g.centre(c) for c in range(g.rows * g.cols)}
    flown = [(x, y) for _, x, y in run.agent_path]
    assert len(flown) > 5 * len(decided)  # poses at their rate, not one a decision
    assert any(p not in centres for p in flown)  # positions between the cells' centres
    moved = next(
        k for k in decided if len({g.cell_at(*p) for p in run.between(run.agent_path, k)}) > 1
    )
    with_trail = np.asarray(render_frame(run, moved))
    run.agent_path.clear()
    without = np.asarray(render_frame(run, moved))
    agent = PALETTE.index(AGENT)
    assert (with_trail == agent).sum() > (without == agent).sum()

    out = tmp_path / "report"
    report = run_report([str(bag), "--out", str(out)], node_env)
    assert report.returncode == 0, report.stderr
    frames = sorted((out / "frames").glob("step_*.png"))
    assert len(frames) == len(decided)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["decisions"] == len([k for k in decided if k > 0])
    assert summary["G p5"] is True and summary["spec_held"] is True and summary["faults"] == 0


def test_a_drone_too_slow_for_the_game_widens_its_belief_and_claims_nothing(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    tmp_path: Path,
) -> None:
    """The same closed loop with a drone too slow for the game's time assumption (1 m
    cells, a target of 0.5 m/s: a step may take 2 s; the drone needs about 4 s): every
    such step is counted as ``step_too_slow``, its status claims no guarantee, the belief
    time allows is no smaller than the game's, and the widened exact belief still holds
    the true target."""
    world = staying_world(tmp_path)
    w = load_world(world)
    strategy = synthesize_to(world, "G p5", None, tmp_path / "s.json").path
    statuses = probe.subscribe(topics.EXECUTOR_STATUS, DiagnosticStatus, qos.STEP)
    beliefs = probe.subscribe(topics.BELIEF_EXACT, OccupancyGrid, qos.STEP)
    truth = probe.subscribe(topics.TARGET_TRUTH, PoseStamped, qos.STEP)
    sim, executor = start_on_time(
        launch,
        world,
        strategy,
        policy="random",
        seed=2,
        target_speed_mps=0.5,
        sim=("-p", "drone_max_speed:=0.3"),
    )
    probe.wait_for(
        lambda: min(len(statuses), len(beliefs)) >= 12,
        180.0,
        what="12 decisions",
        watch=[sim, executor],
    )
    decisions = list(zip(statuses, beliefs, strict=False))
    slow = 0
    for status, _ in decisions[1:]:
        v = from_status(status)
        assert int(v["belief_allowed"]) >= int(v["belief_assumed"]), v
        if int(v["target_steps"]) > 1:  # this step took longer than the game allows
            slow += 1
            assert v["guarantee"] == "False" and float(v["time_margin_s"]) < 0, v
    assert slow >= 3
    last = from_status(decisions[-1][0])
    assert int(last["fault:step_too_slow"]) >= slow
    g = GridGeometry(w.grid.rows, w.grid.cols, 1.0)
    assert truth_in_beliefs(decisions, truth, g) >= 6
    stop_cleanly(executor)
    stop_cleanly(sim)
