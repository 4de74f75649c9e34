"""The simulators end their runs by themselves, over real DDS: exit 0 at ``duration`` or
``max_steps`` in every mode, after their subscribers have the last messages, saying
their fault counts on the console.

An executor here is the probe (or, for a team, a node of the test process named as the
drone's executor): it acknowledges step 0 by sending the step's own pose back, then
stays silent, so every later step ends at its timeout (a missed waypoint, a fault).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import pytest
from closed_loop import WORLDS, sim_args
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from test_nodes import regions_world

from ros_harness import PROBE_NAME, NodeProcess, TopicProbe
from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.exit_status import fault_line
from surveillance_msgs_py.grid import stamp_step
from surveillance_msgs_py.status import from_status

#: Seconds a run here may take at most, on a busy machine.
BOUND = 120.0
FAULT_KINDS = ("illegal", "missed", "stale", "malformed", "foreign", "repeated")


def ended(probe: TopicProbe, proc: NodeProcess) -> str:
    """Spin the probe until the node exits by itself; assert 0 and no traceback; its output."""
    probe.wait_for(lambda: not proc.alive, BOUND, what=f"{proc.name} to exit by itself")
    code = proc.popen.wait()
    text = proc.output()
    assert code == 0, text[-4000:]
    assert "Traceback" not in text, text[-4000:]
    return text


def said_faults(text: str) -> str:
    """The node's one fault line at exit."""
    lines = re.findall(r"\]: (faults: .*)$", text, re.MULTILINE)
    assert len(lines) == 1, text[-4000:]
    return lines[0]


def status_faults(values: dict[str, str]) -> dict[str, int]:
    """The fault counts a simulator's status shows, in its order."""
    return {
        k: int(v)
        for k, v in values.items()
        if k.split(":")[0].removesuffix("_waypoints") in FAULT_KINDS
    }


def step_zero_echo(
    node: Node, pose_topic: str, waypoint_topic: str, first: PoseStamped | None = None
) -> list[PoseStamped]:
    """Answer each step-0 pose on ``pose_topic`` with itself as the waypoint; the poses heard.

    Answers start once the waypoint publisher is matched (step 0 comes again until it is
    acknowledged); ``first`` goes out once, just before the first answer.
    """
    pub = node.create_publisher(PoseStamped, waypoint_topic, qos.STEP)
    poses: list[PoseStamped] = []
    before = [first] if first is not None else []

    def heard(msg: PoseStamped) -> None:
        poses.append(msg)
        if stamp_step(msg.header.stamp) == 0 and pub.get_subscription_count() > 0:
            while before:
                pub.publish(before.pop())
            pub.publish(msg)

    node.create_subscription(PoseStamped, pose_topic, heard, qos.STEP)
    return poses


def pose_echo(node: Node, pose_topic: str, waypoint_topic: str) -> None:
    """An executor that sends each pose back as its setpoint: the continuous run starts
    (its target waits for an executor's first setpoint) and the drone stays."""
    pub = node.create_publisher(PoseStamped, waypoint_topic, qos.STEP)
    node.create_subscription(PoseStamped, pose_topic, pub.publish, qos.STEP)


def test_sim_node_in_continuous_mode_exits_0_at_its_duration_after_its_last_status(
    launch: Callable[..., NodeProcess], probe: TopicProbe
) -> None:
    """``sim_node -p mode:=continuous -p duration:=10`` (real time) exits 0 by itself, once
    the probe, a subscriber, has the last status (done); the console says it finished and
    that nothing was refused."""
    status = probe.subscribe(topics.SIM_STATUS, DiagnosticStatus, qos.STEP)
    pose_echo(probe.node, topics.AGENT_POSE, topics.WAYPOINT)
    args = ["-p", f"world:={WORLDS / 'paper5x5.yaml'}", "-p", "mode:=continuous"]
    args += ["-p", f"executor:={PROBE_NAME}"]
    sim = launch("surveillance_sim", "sim_node", ros_args=[*args, "-p", "duration:=10"])
    probe.wait_for(lambda: bool(status), 60.0, what="the first status", watch=[sim])
    text = ended(probe, sim)
    probe.wait_for(
        lambda: from_status(status[-1])["done"] == "True", 10.0, what="the last status (done)"
    )
    last = from_status(status[-1])
    # (the run starts at the executor's first setpoint: duration counts from there)
    assert float(last["time"]) == pytest.approx(float(last["started_at"]) + 10.0, abs=0.03)
    assert "finished after 10.0 simulated seconds" in text
    assert said_faults(text) == "faults: none"


def test_team_sim_node_in_continuous_mode_exits_0_at_its_duration(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    world = regions_world(tmp_path)
    for drone in ("drone_a", "drone_b"):
        node = Node("executor_node", namespace=f"/{drone}", context=probe.context)
        probe.executor.add_node(node)
        pose_echo(node, f"/{drone}/{topics.AGENT_POSE}", f"/{drone}/{topics.WAYPOINT}")
    sim = launch(
        "surveillance_sim",
        "team_sim_node",
        ros_args=[
            "-p", f"world:={world}", "-p", "mode:=continuous",
            "-p", "duration:=5", "-p", "real_time_factor:=0",
        ],
    )  # fmt: skip
    text = ended(probe, sim)
    assert "finished after 5.0 simulated seconds" in text
    assert said_faults(text) == "faults: none"


@pytest.mark.parametrize("mode", ["lockstep", "rate"])
def test_sim_node_exits_0_at_max_steps_and_says_its_faults(
    launch: Callable[..., NodeProcess], probe: TopicProbe, mode: str
) -> None:
    """An executor that acknowledges step 0, sends one malformed waypoint and then nothing:
    the run still reaches ``max_steps`` (at the timeouts, or at the rate), the node exits 0
    by itself, and its fault line has the counts of its last status."""
    status = probe.subscribe(topics.SIM_STATUS, DiagnosticStatus, qos.STEP)
    wrong = PoseStamped()
    wrong.header.frame_id = "elsewhere"  # not the map's frame: malformed
    step_zero_echo(probe.node, topics.AGENT_POSE, topics.WAYPOINT, wrong)
    sim = launch(
        "surveillance_sim",
        "sim_node",
        ros_args=sim_args(
            WORLDS / "paper5x5.yaml",
            mode=mode,
            max_steps=4,
            rate_hz=10.0,
            waypoint_timeout=0.3,
            executor=PROBE_NAME,
        ),
    )
    text = ended(probe, sim)
    probe.wait_for(lambda: from_status(status[-1])["done"] == "True", 10.0, what="the last status")
    counts = status_faults(from_status(status[-1]))
    assert counts["missed_waypoints"] >= 1 and counts["malformed_waypoints"] == 1, counts
    assert said_faults(text) == fault_line(counts)
    assert "finished after 4 steps" in text


def test_team_sim_node_exits_0_at_max_steps_and_says_each_drones_faults(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    """Each drone's executor acknowledges step 0 and then says nothing: the team's run
    reaches ``max_steps`` at the timeouts, the node exits 0 by itself, and its fault line
    names each drone's missed waypoints as its last status counts them."""
    status = probe.subscribe(f"/{topics.SIM_STATUS}", DiagnosticStatus, qos.STEP)
    executors = []
    for drone in ("drone_a", "drone_b"):
        node = Node("executor_node", namespace=f"/{drone}", context=probe.context)
        probe.executor.add_node(node)
        executors.append(node)
        step_zero_echo(node, f"/{drone}/{topics.AGENT_POSE}", f"/{drone}/{topics.WAYPOINT}")
    sim = launch(
        "surveillance_sim",
        "team_sim_node",
        ros_args=[
            "-p", f"world:={regions_world(tmp_path)}", "-p", "max_steps:=3",
            "-p", "waypoint_timeout:=0.3", "-p", "wait_subscribers:=1",
        ],
    )  # fmt: skip
    try:
        text = ended(probe, sim)
        probe.wait_for(lambda: from_status(status[-1])["done"] == "True", 10.0, what="the end")
    finally:
        for node in executors:
            probe.executor.remove_node(node)
            node.destroy_node()
    counts = status_faults(from_status(status[-1]))
    assert counts["missed_waypoints:drone_a"] == counts["missed_waypoints:drone_b"] >= 1, counts
    # the node's order: the team's stale and malformed (not in its status), then each drone's
    stale = counts.pop("stale_waypoints")
    expected = {"stale_waypoints": stale, "malformed_waypoints": 0, **counts}
    assert said_faults(text) == fault_line(expected)
    assert "finished after 3 steps" in text
