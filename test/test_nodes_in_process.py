"""synthesis_node, recorder_node and player_node in process (test/in_process.py), and
every node's ``--help``.

Parameter checks, the message paths (a summary out, messages into a bag and back out
of it) and ``--help``, each node built on the test's own rclpy context. The bag is read
back by the independent reader of test/bag_readers.py.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from bag_readers import read_any
from closed_loop import WORLDS
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from in_process import InProcess, in_process

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import pose_cell, pose_msg
from surveillance_msgs_py.grid import GridGeometry
from surveillance_msgs_py.param_table import ParamError
from surveillance_msgs_py.status import from_status
from surveillance_sim.nodes import player_node, recorder_node, sim_node, team_sim_node
from surveillance_sim.nodes.player_node import PlayerNode
from surveillance_sim.nodes.recorder_node import RecorderNode
from surveillance_sim.recording.bag import BagError
from surveillance_synth.formats.errors import InputError
from surveillance_synth.nodes import executor_node, synthesis_node
from surveillance_synth.nodes.synthesis_node import Outcome, SynthesisNode
from surveillance_synth.solve.strategy import load_strategy


@pytest.fixture
def ros(ros_domain: int) -> Iterator[InProcess]:
    with in_process(ros_domain) as world:
        yield world


#: Every node of the suite, each with its parameter table (``TABLE``) and ``main``.
NODES = [synthesis_node, executor_node, sim_node, team_sim_node, recorder_node, player_node]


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
