"""executor_node in process: its parameter checks, every message path, its status record.

Each test builds the node on its own rclpy context (test/in_process.py) and talks to it
through a probe node on the same context; the answers are checked against the ROS-free
core (:class:`~surveillance_synth.runtime.execution.Executor`) fed the same evidence.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from closed_loop import WORLDS, synthesize_to
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from in_process import InProcess, in_process
from nav_msgs.msg import OccupancyGrid

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import detection_msg, map_msg, pose_cell, pose_msg
from surveillance_msgs_py.grid import GridGeometry
from surveillance_msgs_py.param_table import ParamError
from surveillance_msgs_py.status import from_status, status_level
from surveillance_synth.formats.errors import InputError
from surveillance_synth.nodes.executor_node import ExecutorNode
from surveillance_synth.runtime.execution import Executor
from surveillance_synth.runtime.status import Fault, Level, Status
from surveillance_synth.runtime.world_params import world_geometry
from surveillance_synth.solve.strategy import load_strategy


@pytest.fixture
def ros(ros_domain: int) -> Iterator[InProcess]:
    with in_process(ros_domain) as world:
        yield world


@pytest.fixture(scope="module")
def paper(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The paper's world and a strategy for ``G p5`` on it."""
    out = tmp_path_factory.mktemp("paper") / "s.json"
    made = synthesize_to("paper5x5", "G p5", None, out)
    return made.world_path, made.path


def staying(tmp_path: Path) -> Path:
    """The paper's world with a target that may stay (a robot's clock needs one)."""
    text = (WORLDS / "paper5x5.yaml").read_text()
    path = tmp_path / "stay.yaml"
    path.write_text(text.replace("may_stay: false}", "may_stay: true}"))
    return path


@pytest.mark.parametrize(
    ("params", "error", "said"),
    [
        ({}, InputError, "strategy: the executor needs a strategy file"),
        ({"clock": "sundial"}, ParamError, "clock: expected one of lockstep, time"),
        ({"pose_type": "gps"}, ParamError, "pose_type: expected one of pose"),
        ({"yaw_mode": "spin"}, ParamError, "yaw_mode: expected one of move, fixed"),
        ({"start": "later"}, ParamError, "start: expected one of initial, unknown"),
    ],
)
def test_a_bad_parameter_is_refused_in_one_line(
    ros: InProcess, paper: tuple[Path, Path], params: dict[str, str], error: type, said: str
) -> None:
    strategy = {} if not params else {"strategy": str(paper[1])}
    with pytest.raises(error) as caught:
        ros.start(ExecutorNode, **strategy, **params)
    assert str(caught.value).startswith(said), caught.value
    assert "\n" not in str(caught.value)


def test_a_world_that_is_not_the_strategys_game_is_refused(
    ros: InProcess, paper: tuple[Path, Path]
) -> None:
    with pytest.raises(InputError, match="is not the strategy's game"):
        ros.start(ExecutorNode, strategy=str(paper[1]), world=str(WORLDS / "case1.yaml"))


def test_peers_in_lockstep_need_the_world(ros: InProcess, paper: tuple[Path, Path]) -> None:
    with pytest.raises(InputError, match="peers: the executor needs its world"):
        ros.start(ExecutorNode, strategy=str(paper[1]), peers=["drone_b"])


def _lockstep(ros: InProcess, world: Path, strategy: Path) -> tuple[ExecutorNode, dict]:
    node = ros.start(ExecutorNode, strategy=str(strategy), world=str(world), sources=[""])
    assert isinstance(node, ExecutorNode)
    io = {
        "pose": ros.publisher(topics.AGENT_POSE, PoseStamped, qos.INPUT),
        "detection": ros.publisher(topics.DETECTION, PointStamped, qos.INPUT),
        "waypoints": ros.subscribe(topics.WAYPOINT, PoseStamped, qos.STEP),
        "status": ros.subscribe(topics.EXECUTOR_STATUS, DiagnosticStatus, qos.STEP),
    }
    ros.matched(io["pose"])
    ros.matched(io["detection"])
    ros.wait_for(
        lambda: (
            node.count_subscribers(topics.EXECUTOR_STATUS) >= 1
            and node.count_subscribers(topics.WAYPOINT) >= 1
        ),
        what="the probe's subscriptions",
    )
    return node, io


def test_lockstep_steps_are_the_cores_decisions(ros: InProcess, paper: tuple[Path, Path]) -> None:
    world_path, strategy_path = paper
    node, io = _lockstep(ros, world_path, strategy_path)
    geometry = node.run.geometry
    assert geometry is not None
    core = Executor(load_strategy(strategy_path))
    game = core.game
    cells = node.run.agent_cells
    agent, target = game.agent_initial, game.target_initial
    for step in range(4):
        seen = target if game.vis(agent, target) else None
        expected = core.observe(step, agent, seen)
        assert expected is not None
        io["detection"].publish(
            detection_msg(geometry, step, None if seen is None else node.run.cells[seen])
        )
        io["pose"].publish(pose_msg(geometry, cells[agent], step))
        ros.wait_for(lambda n=step: len(io["status"]) > n, what=f"step {step}'s status")
        status = Status.parse(from_status(io["status"][step]), status_level(io["status"][step]))
        assert status.step == step
        assert status.waypoint == cells[expected.waypoint]
        assert status.exact_size == expected.exact.bit_count()
        assert status.guarantee and status.exact_in_abstract and status.level == Level.OK
        assert status.holds == {"p5": True}
        assert all(n == 0 for n in status.faults.values()) and set(status.faults) == set(Fault)
        # the waypoint of the step is the one the status names
        ros.wait_for(lambda n=step: len(io["waypoints"]) > n, what=f"step {step}'s waypoint")
        assert pose_cell(geometry, io["waypoints"][step]) == (step, status.waypoint)
        agent = expected.waypoint
        target = min(game.target_moves[target])  # one of the target's moves


def test_malformed_and_stale_evidence_is_counted_and_said_at_exit(
    ros: InProcess, paper: tuple[Path, Path]
) -> None:
    world_path, strategy_path = paper
    node, io = _lockstep(ros, world_path, strategy_path)
    geometry = node.run.geometry
    assert geometry is not None
    game = node.run.executor.game
    bad = PointStamped()
    bad.header.frame_id = geometry.frame
    bad.point.x = 1e9  # off the grid
    io["detection"].publish(bad)
    agent, target = game.agent_initial, game.target_initial
    seen = node.run.cells[target] if game.vis(agent, target) else None
    io["detection"].publish(detection_msg(geometry, 0, seen))
    io["pose"].publish(pose_msg(geometry, node.run.agent_cells[agent], 0))
    ros.wait_for(lambda: len(io["status"]) >= 1, what="step 0's status")
    values = from_status(io["status"][0])
    status = Status.parse(values)
    assert status.input.get("malformed_detection") == 1, values
    assert values["input:malformed_detection"] == "1"
    assert node.fault_counts() == {"input:malformed_detection": 1}


def test_on_time_a_pose_at_the_start_is_a_decision_with_a_goal(
    ros: InProcess, tmp_path: Path
) -> None:
    world = staying(tmp_path)
    strategy = synthesize_to(world, "G p5", None, tmp_path / "s.json").path
    node = ros.start(
        ExecutorNode,
        strategy=str(strategy),
        world=str(world),
        clock="time",
        altitude=2.5,
        sources=[""],
    )
    assert isinstance(node, ExecutorNode)
    pose = ros.publisher(topics.AGENT_POSE, PoseStamped, qos.INPUT)
    goals = ros.subscribe(topics.WAYPOINT, PoseStamped, qos.STEP)
    statuses = ros.subscribe(topics.EXECUTOR_STATUS, DiagnosticStatus, qos.STEP)
    ros.matched(pose)
    geometry = world_geometry(node.run.world, "map")  # type: ignore[arg-type]
    game = node.run.executor.game
    start = node.run.agent_cells[game.agent_initial]
    msg = pose_msg(geometry, start, 0)
    ros.wait_for(lambda: node.count_subscribers(topics.WAYPOINT) >= 1, what="the probe")

    def flown() -> bool:
        msg.header.stamp = ros.probe.get_clock().now().to_msg()
        pose.publish(msg)
        return bool(statuses) and bool(goals)

    ros.wait_for(flown, what="the first decision on time")
    status = Status.parse(from_status(statuses[0]), status_level(statuses[0]))
    core = Executor(load_strategy(strategy)).observe(0, game.agent_initial, None)
    assert core is not None
    assert status.timed is not None and status.timed.flying == "strategy"
    assert status.step == 0 and status.waypoint == node.run.agent_cells[core.waypoint]
    assert goals[0].pose.position.z == 2.5
    x, y = geometry.centre(status.waypoint)
    assert (goals[0].pose.position.x, goals[0].pose.position.y) == (x, y)


def test_a_map_that_is_not_the_games_is_an_error_on_diagnostics_and_the_console(
    ros: InProcess, paper: tuple[Path, Path], capfd: pytest.CaptureFixture[str]
) -> None:

    # the probe publishes the evidence: it is the source
    node = ros.start(ExecutorNode, strategy=str(paper[1]), sources=["in_process_probe"])
    diagnostics = ros.subscribe("/diagnostics", DiagnosticArray, 10)
    latched = ros.publisher(topics.MAP, OccupancyGrid, qos.LATCHED)
    latched.publish(map_msg(GridGeometry(5, 5), []))  # the paper's map has obstacles
    said = "the map's free cells are not the strategy's game: map ignored"

    def errored() -> bool:
        return any(
            status_level(s) == Level.ERROR and s.message == said
            for array in diagnostics
            for s in array.status
        )

    ros.wait_for(errored, what="the map's error on /diagnostics")
    assert isinstance(node, ExecutorNode) and node.run.geometry is None
    assert said in capfd.readouterr().err
    # evidence on the refused map's geometry is heard, counted and not decided on
    g = GridGeometry(5, 5)
    pose_pub = ros.publisher(topics.AGENT_POSE, PoseStamped, qos.INPUT)
    det_pub = ros.publisher(topics.DETECTION, PointStamped, qos.INPUT)
    ros.matched(pose_pub)
    ros.matched(det_pub)
    pose_pub.publish(pose_msg(g, 0, 0))
    det_pub.publish(detection_msg(g, 0, None))
    ros.wait_for(lambda: node.run.counts["before_map"] >= 2, what="the pair counted before a map")
    assert node.run.last is None  # no decision (so no waypoint either)
