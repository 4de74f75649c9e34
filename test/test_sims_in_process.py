"""sim_node and team_sim_node in process (test/in_process.py).

The parameter checks, and the lockstep wiring: a simulator and an executor
built on the test's own rclpy context run a whole run (``max_steps``) to its end, and a
team simulator publishes each drone's step 0 in its namespace. The protocol itself is
tested ROS-free (src/surveillance_sim/test/test_lockstep.py, test_team_lockstep.py).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from closed_loop import WORLDS, synthesize_to
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from in_process import InProcess, in_process
from rclpy.exceptions import InvalidParameterValueException

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.exit_status import fault_line
from surveillance_msgs_py.param_table import ParamError
from surveillance_msgs_py.status import from_status
from surveillance_sim.nodes.sim_node import SimNode
from surveillance_sim.nodes.team_sim_node import TeamSimNode
from surveillance_synth.formats.errors import InputError
from surveillance_synth.nodes.executor_node import ExecutorNode

#: The two rooms of team_rooms.yaml, a region each (the door's column is b's).
ROOMS_REGIONS = """\
regions: |
  aaaa#bbbb
  aaaa#bbbb
  aaaabbbbb
  aaaa#bbbb
  aaaa#bbbb
"""


@pytest.fixture
def ros(ros_domain: int) -> Iterator[InProcess]:
    with in_process(ros_domain) as world:
        yield world


@pytest.mark.parametrize(
    "case",
    [
        (SimNode, {}, InputError, "world: "),
        (SimNode, {"mode": "warp"}, ParamError, "mode: expected one of lockstep, rate, continuous"),
        (SimNode, {"policy": "psychic"}, ParamError, "policy: expected one of random, evasive"),
        (SimNode, {"max_steps": -1}, InvalidParameterValueException, "max_steps out of range"),
        (TeamSimNode, {"mode": "rate"}, ParamError, "mode: expected one of lockstep, continuous"),
        (TeamSimNode, {}, InputError, "world: the team simulator needs a world with regions"),
    ],
    ids=["no-world", "mode", "policy", "max-steps", "team-mode", "team-no-regions"],
)
def test_a_bad_parameter_is_refused_in_one_line(
    ros: InProcess, case: tuple[type, dict[str, object], type, str]
) -> None:
    factory, params, error, said = case
    world = {} if (factory, params) == (SimNode, {}) else {"world": str(WORLDS / "paper5x5.yaml")}
    with pytest.raises(error) as caught:
        ros.start(factory, **world, **params)
    assert said in str(caught.value), caught.value
    assert "\n" not in str(caught.value)


def test_a_lockstep_run_in_process_ends_at_max_steps_with_its_guarantee(
    ros: InProcess, tmp_path: Path
) -> None:
    made = synthesize_to("paper5x5", "G p5", None, tmp_path / "s.json")
    steps = 6
    statuses = ros.subscribe(topics.EXECUTOR_STATUS, DiagnosticStatus, qos.STEP)
    truths = ros.subscribe(topics.TARGET_TRUTH, PoseStamped, qos.STEP)
    sim_statuses = ros.subscribe(topics.SIM_STATUS, DiagnosticStatus, qos.STEP)
    sim = ros.start(
        SimNode, world=str(made.world_path), max_steps=steps, linger=0.0, wait_subscribers=1
    )
    ex = ros.start(ExecutorNode, strategy=str(made.path), world=str(made.world_path))
    assert isinstance(sim, SimNode) and isinstance(ex, ExecutorNode)
    ros.wait_for(lambda: sim.finished, timeout=60.0, what=f"the run's end at step {steps}")
    # the run ends once the waypoint for step max_steps came: that decision was published
    ros.wait_for(
        lambda: (
            any(from_status(s)["step"] == str(steps) for s in statuses)
            and any(m.header.stamp.sec == steps for m in truths)
        ),
        what=f"the executor's status and the truth of step {steps}",
    )
    decided = [from_status(s) for s in statuses]
    # one decision a step (step 0 may be heard again while it waits for its waypoint)
    assert sorted({int(v["step"]) for v in decided}) == list(range(steps + 1))
    assert all(v["guarantee"] == "True" for v in decided), decided
    assert sorted({t.header.stamp.sec for t in truths}) == list(range(steps + 1))
    assert from_status(sim_statuses[-1])["illegal_waypoints"] == "0"
    assert fault_line(sim.fault_counts()) == "faults: none"
    assert fault_line(ex.fault_counts()) == "faults: none"


def test_the_team_simulator_puts_each_drones_step_in_its_namespace(
    ros: InProcess, tmp_path: Path
) -> None:
    world = tmp_path / "rooms.yaml"
    world.write_text((WORLDS / "team_rooms.yaml").read_text() + ROOMS_REGIONS)
    poses = {
        d: ros.subscribe(f"/drone_{d}/{topics.AGENT_POSE}", PoseStamped, qos.STEP) for d in "ab"
    }
    team = ros.start(TeamSimNode, world=str(world))
    assert isinstance(team, TeamSimNode)
    ros.wait_for(lambda: all(poses.values()), what="step 0 of both drones")
    firsts = {d: heard[0] for d, heard in poses.items()}
    assert {m.header.stamp.sec for m in firsts.values()} == {0}
    assert firsts["a"].pose.position.x != firsts["b"].pose.position.x  # one a room
