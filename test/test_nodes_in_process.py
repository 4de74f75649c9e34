"""synthesis_node, recorder_node and player_node in process (test/in_process.py), and
every node's ``--help``.

Parameter checks, the message paths (a summary out, messages into a bag and back out
of it) and ``--help``, each node built on the test's own rclpy context. The bag is read
back by the independent reader of test/bag_readers.py.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from bag_readers import read_any
from closed_loop import WORLDS, synthesize_to
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from in_process import InProcess, in_process

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import pose_cell, pose_msg
from surveillance_msgs_py.grid import GridGeometry
from surveillance_msgs_py.node_main import PARAMETER_ERRORS
from surveillance_msgs_py.param_table import ParamError
from surveillance_msgs_py.status import from_status
from surveillance_sim.nodes import player_node, recorder_node, sim_node, team_sim_node
from surveillance_sim.nodes.player_node import PlayerNode
from surveillance_sim.nodes.recorder_node import RecorderNode
from surveillance_sim.nodes.sim_node import SimNode
from surveillance_sim.nodes.team_sim_node import TeamSimNode
from surveillance_sim.recording.bag import BagError
from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.world_dump import dump_world
from surveillance_synth.formats.world_file import load_world
from surveillance_synth.nodes import executor_node, mavlink_bridge, synthesis_node
from surveillance_synth.nodes.executor_node import ExecutorNode
from surveillance_synth.nodes.synthesis_node import Outcome, SynthesisNode
from surveillance_synth.solve.strategy import load_strategy


@pytest.fixture
def ros(ros_domain: int) -> Iterator[InProcess]:
    with in_process(ros_domain) as world:
        yield world


#: Every node of the suite, each with its parameter table (``TABLE``) and ``main``.
NODES = [
    synthesis_node,
    executor_node,
    sim_node,
    team_sim_node,
    recorder_node,
    player_node,
    mavlink_bridge,
]


@pytest.mark.parametrize("module", NODES, ids=[m.__name__.rsplit(".", 1)[1] for m in NODES])
def test_help_lists_every_parameter_and_needs_nothing(
    module: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--help`` exits 0 with the node's table, without a strategy, world or DDS."""
    main: Callable[[list[str]], int] = module.main
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: ")
    for param in module.TABLE:
        assert f"  {param.name} ({param.type_name}, default " in out, param.name
    # the nodes that place messages on a map name its frame too
    assert ("frame_id (string, default 'map')" in out) == (
        module not in (synthesis_node, recorder_node, player_node)
    ), out


def test_synthesis_writes_the_strategy_and_publishes_the_summary(
    ros: InProcess, tmp_path: Path
) -> None:
    out = tmp_path / "s.json"
    node = ros.start(
        SynthesisNode,
        game=str(WORLDS / "paper5x5.yaml"),
        spec="G p5",
        strategy_out=str(out),
        linger=0.0,
    )
    assert isinstance(node, SynthesisNode)
    assert node.run() == synthesis_node.EXIT_REALIZABLE
    strategy = load_strategy(out)
    assert strategy.spec == "G p5"
    summaries = ros.subscribe(topics.SYNTHESIS_SUMMARY, DiagnosticStatus, qos.LATCHED)
    ros.wait_for(lambda: bool(summaries), what="the latched summary")
    values = from_status(summaries[0])
    assert values["answer"] == Outcome.REALIZABLE
    assert values["strategy_nodes"] == str(len(strategy))


def test_synthesis_of_an_unrealizable_spec_writes_the_counterexample(
    ros: InProcess, tmp_path: Path
) -> None:
    out = tmp_path / "c.json"
    node = ros.start(
        SynthesisNode,
        game=str(WORLDS / "paper5x5.yaml"),
        spec="G p2",
        counterexample_out=str(out),
        linger=0.0,
    )
    assert node.run() == synthesis_node.EXIT_UNREALIZABLE  # type: ignore[attr-defined]
    assert json.loads(out.read_text())["spec"] == "G p2"


def test_synthesis_on_a_dask_cluster_writes_the_strategy_verified_here(
    ros: InProcess, tmp_path: Path
) -> None:
    """``scheduler``: the synthesis is a task on a cluster started with Dask's commands."""
    from dask_testlib import dask_cluster

    here, there = tmp_path / "here.json", tmp_path / "there.json"
    game = str(WORLDS / "paper5x5.yaml")
    local = ros.start(SynthesisNode, game=game, spec="G p5", strategy_out=str(here), linger=0.0)
    assert local.run() == synthesis_node.EXIT_REALIZABLE  # type: ignore[attr-defined]
    with dask_cluster(tmp_path / "dask", workers=1) as cluster:
        node = ros.start(
            SynthesisNode,
            game=game,
            spec="G p5",
            strategy_out=str(there),
            scheduler=cluster.address,
            linger=0.0,
        )
        assert node.run() == synthesis_node.EXIT_REALIZABLE  # type: ignore[attr-defined]
    assert load_strategy(there).to_json() == load_strategy(here).to_json()
    bad = ros.start(SynthesisNode, game=game, spec="G p5", scheduler="nowhere", linger=0.0)
    with pytest.raises(InputError, match=r"^scheduler: 'nowhere'"):
        bad.run()  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    "case",
    [
        (SynthesisNode, {"margin": -1}, Exception, "margin"),
        (SynthesisNode, {"time_limit": "soon"}, Exception, "time_limit"),
        (RecorderNode, {}, BagError, "bag: a folder for the bag is required"),
        (RecorderNode, {"bag": "b", "storage": "rosbag"}, ParamError, "storage: expected one of"),
        (RecorderNode, {"bag": "b", "topics": ["bad topic"]}, BagError, "topics: 'bad topic'"),
        (PlayerNode, {}, BagError, "bag: a bag folder to play is required"),
        (PlayerNode, {"bag": "b", "rate": -1.0}, Exception, "rate"),
    ],
)
def test_a_bad_parameter_is_refused_in_one_line(
    ros: InProcess, tmp_path: Path, case: tuple[type, dict[str, object], type, str]
) -> None:
    factory, params, error, said = case
    if "bag" in params:
        params = {**params, "bag": str(tmp_path / params["bag"])}
    with pytest.raises(error) as caught:
        ros.start(factory, **params)
    assert said in str(caught.value)
    assert "\n" not in str(caught.value)


def test_a_synthesis_without_a_game_is_refused(ros: InProcess) -> None:
    node = ros.start(SynthesisNode, spec="G p5")
    with pytest.raises(InputError, match="game: the synthesis node needs a game"):
        node.run()  # type: ignore[attr-defined]


def test_recorded_messages_are_in_the_bag_and_play_back(ros: InProcess, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    geometry = GridGeometry(5, 5)
    recorder = ros.start(
        RecorderNode, bag=str(bag), topics=[topics.AGENT_POSE], discovery_period=0.05
    )
    pub = ros.publisher(topics.AGENT_POSE, PoseStamped, qos.STEP)
    ros.matched(pub)
    for step in range(5):
        pub.publish(pose_msg(geometry, step, step))
    assert isinstance(recorder, RecorderNode)
    ros.wait_for(lambda: sum(recorder.writer.counts.values()) == 5, what="5 poses recorded")
    ros.executor.remove_node(recorder)
    ros.nodes.remove(recorder)
    recorder.destroy_node()  # closes the bag
    records = read_any(bag)
    assert [r.topic for r in records] == ["/" + topics.AGENT_POSE] * 5
    assert [r.fields["header"]["stamp"]["sec"] for r in records] == list(range(5))

    heard = ros.subscribe(topics.AGENT_POSE, PoseStamped, qos.STEP)
    player = ros.start(PlayerNode, bag=str(bag), rate=0.0, wait_subscribers=1)
    assert isinstance(player, PlayerNode)
    ros.wait_for(lambda: len(heard) >= 5, what="the bag's poses played")
    played = [pose_cell(geometry, m) for m in heard]
    assert played == [(k, k) for k in range(5)]


#: Parameters each node refuses, and a word its one-line answer names. ``{world}``,
#: ``{regions}``, ``{staying}``, ``{strategy}`` and ``{tmp}`` are filled in by the test.
REFUSED: list[tuple[str, dict[str, Any], str]] = [
    ("sim_node", {}, "world"),
    ("sim_node", {"world": "/no/such/world.yaml"}, "/no/such/world.yaml"),
    ("sim_node", {"world": "{world}", "policy": "teleport"}, "policy"),
    ("sim_node", {"world": "{world}", "seed": "minus"}, "seed"),
    ("sim_node", {"world": "{world}", "frame_id": "/bad frame"}, "frame_id"),
    ("sim_node", {"world": "{world}", "rate_hz": 0.0}, "rate_hz"),
    ("sim_node", {"world": "{world}", "rate_hz": "fast"}, "rate_hz"),
    ("executor_node", {}, "strategy"),
    ("executor_node", {"strategy": "/no/such.json"}, "/no/such.json"),
    ("executor_node", {"strategy": "{strategy}", "peers": ["drone_b"]}, "peers"),
    (
        "executor_node",
        {"strategy": "{staying}", "peers": ["drone_b"], "clock": "time"},
        "target_max_speed",
    ),
    ("recorder_node", {}, "bag"),
    ("recorder_node", {"bag": ""}, "bag"),
    ("recorder_node", {"bag": "/no/such/folder/bag"}, "/no/such/folder"),
    ("recorder_node", {"bag": "{tmp}/b", "flush_period": 0.0}, "flush_period"),
    ("recorder_node", {"bag": "{tmp}/b", "flush_period": 0}, "flush_period"),
    ("recorder_node", {"bag": "{tmp}/b", "topics": ["bad topic!!"]}, "bad topic!!"),
    ("player_node", {}, "bag"),
    ("player_node", {"bag": "/no/such/bag"}, "/no/such/bag"),
    ("player_node", {"bag": "{tmp}/b", "rate": -1}, "rate"),
    ("player_node", {"bag": "{tmp}/b", "rate": -1.0}, "rate"),
    ("team_sim_node", {}, "world"),
    ("team_sim_node", {"world": "{world}"}, "regions"),
    ("team_sim_node", {"world": "{regions}", "policy": "goal"}, "policy"),
    ("team_sim_node", {"world": "{regions}", "drones": ["a", "b", "c"]}, "drones"),
    ("team_sim_node", {"world": "{regions}", "drones": ["bad name", "b"]}, "drones"),
    ("team_sim_node", {"world": "{regions}", "mode": "rate"}, "mode"),
]
#: The node classes by name.
FACTORIES: dict[str, type] = {
    "sim_node": SimNode,
    "team_sim_node": TeamSimNode,
    "executor_node": ExecutorNode,
    "recorder_node": RecorderNode,
    "player_node": PlayerNode,
}


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The files the refused parameters name: worlds, strategies, a folder."""
    tmp = tmp_path_factory.mktemp("refused")
    world = load_world(WORLDS / "paper5x5.yaml")
    left = frozenset(c for c in world.grid.free if c % world.grid.cols < 2)
    regions = tmp / "regions.yaml"
    halves = {"a": left, "b": frozenset(world.grid.free) - left}
    regions.write_text(dump_world(dataclasses.replace(world, regions=halves)))
    stay = tmp / "stay.yaml"
    stay.write_text(
        (WORLDS / "paper5x5.yaml").read_text().replace("may_stay: false}", "may_stay: true}")
    )
    return {
        "world": str(WORLDS / "paper5x5.yaml"),
        "regions": str(regions),
        "strategy": str(synthesize_to("paper5x5", "G p5", None, tmp / "p5.json").path),
        "staying": str(synthesize_to(stay, "G p5", None, tmp / "stay.json").path),
        "tmp": str(tmp),
    }


@pytest.mark.parametrize(
    ("name", "params", "needle"),
    REFUSED,
    ids=[f"{n}-{'-'.join(p) or 'nothing'}" for n, p, _ in REFUSED],
)
def test_a_refused_parameter_is_one_line_naming_it(
    ros: InProcess, files: dict[str, str], name: str, params: dict[str, Any], needle: str
) -> None:
    """The node's constructor refuses it (run_node makes that exit 2 with the line: the
    DDS test of test_nodes.py shows that for one parameter of each node)."""
    given = {k: v.format(**files) if isinstance(v, str) else v for k, v in params.items()}
    with pytest.raises(Exception) as caught:
        ros.start(FACTORIES[name], **given)
    said = str(caught.value)
    assert needle in said and "\n" not in said, said
    assert isinstance(caught.value, (*PARAMETER_ERRORS, InputError, BagError)), caught.value


def test_a_time_limit_stops_the_synthesis_while_its_team_game_is_built(
    ros: InProcess, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 30: loading is a phase; the node answers 'no answer' naming it (exit 3)."""
    monkeypatch.setenv("SURVEILLANCE_MAX_LOCATIONS", "1000000000")
    team = "\n".join(f"    - {{name: d{i}, start: [0, {i}]}}" for i in range(6))
    world = tmp_path / "six.yaml"
    world.write_text(
        "format: surveillance-world/1\nname: six\nmap: |\n"
        + "  ......\n" * 4
        + "  .....T\nteam:\n  drones:\n"
        + team
        + "\n  collisions: true\ntarget: {speed: 1, may_stay: false}\n"
    )
    node = ros.start(SynthesisNode, game=str(world), spec="G p3", time_limit=1.0, linger=0.0)
    assert node.run() == synthesis_node.EXIT_LIMIT  # type: ignore[attr-defined]
    summaries = ros.subscribe(topics.SYNTHESIS_SUMMARY, DiagnosticStatus, qos.LATCHED)
    ros.wait_for(lambda: bool(summaries), what="the latched summary")
    values = from_status(summaries[0])
    assert values["answer"] == Outcome.NO_ANSWER
    assert "no answer within 1 s (loading the game (phase: the team product))" in values["reason"]
