"""The continuous simulator over real DDS: a true start, and strangers' setpoints.

- The target waits for the executor: a continuous simulator with nobody to drive it
  runs its clock and poses, but its target stays at its initial cell until the
  executor's first setpoint is taken (the logic, every ordering, is
  ``src/surveillance_sim/test/test_continuous_mode.py``'s).
- A forger flooding the waypoint topic at 1 kHz is refused, counted and named (status
  and log); the simulator's loop goes on: poses keep coming and the drone flies to the
  goal it had taken, and once the forger has left the executor's goals are taken again.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from closed_loop import synthesize_to
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from test_on_time import staying_world

from ros_harness import PROBE_NAME, NodeProcess, TopicProbe, stop_cleanly
from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.grid import GridGeometry
from surveillance_msgs_py.robot import stamp_seconds
from surveillance_msgs_py.status import from_status
from surveillance_synth.formats.world_file import load_world

FORGER = Path(__file__).with_name("forger.py")


def sim_values(statuses: list[DiagnosticStatus]) -> list[dict[str, str]]:
    """The simulator's statuses heard, as key-values."""
    return [from_status(s) for s in statuses]


def test_a_continuous_target_stays_at_its_initial_cell_until_the_executor_comes(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    world = staying_world(tmp_path)
    w = load_world(world)
    g = GridGeometry(w.grid.rows, w.grid.cols, 1.0)
    strategy = synthesize_to(world, "G p5", None, tmp_path / "s.json").path
    statuses = probe.subscribe(topics.SIM_STATUS, DiagnosticStatus, qos.STEP)
    truth = probe.subscribe(topics.TARGET_TRUTH, PoseStamped, qos.STEP)
    sim = launch(
        "surveillance_sim",
        "sim_node",
        ros_args=[
            "-p", f"world:={world}", "-p", "mode:=continuous", "-p", "policy:=random",
            "-p", "real_time_factor:=3.0", "-p", "target_speed_mps:=1.0", "-p", "seed:=5",
        ],
    )  # fmt: skip

    def waited(seconds: float) -> bool:
        return any(
            v["waiting_for_executor"] == "True" and float(v["time"]) >= seconds
            for v in sim_values(statuses)
        )

    probe.wait_for(lambda: waited(6.0) and truth, 60.0, what="6 s without executor", watch=[sim])
    initial = w.grid.target_start
    assert {g.cell_at(m.pose.position.x, m.pose.position.y) for m in truth} == {initial}
    executor = launch(
        "surveillance_synth",
        "executor_node",
        ros_args=[
            "-p", f"strategy:={strategy}", "-p", f"world:={world}", "-p", "clock:=time",
            "-p", "use_sim_time:=true", "-p", "target_max_speed:=1.0",
            "-p", "detection_timeout:=0.3",
        ],
    )  # fmt: skip

    def started() -> float | None:
        return next((float(v["started_at"]) for v in sim_values(statuses) if v["started_at"]), None)

    def ran(seconds: float) -> bool:
        began = started()
        return began is not None and any(
            float(v["time"]) >= began + seconds for v in sim_values(statuses)
        )

    probe.wait_for(lambda: ran(8.0), 120.0, what="8 s of run", watch=[sim, executor])
    began = started()
    assert began is not None and began >= 6.0
    stamped = [
        (stamp_seconds(m.header.stamp), g.cell_at(m.pose.position.x, m.pose.position.y))
        for m in truth
    ]
    before = {cell for t, cell in stamped if t <= began}
    after = {cell for t, cell in stamped if t > began}
    assert before == {initial}  # the truth published before the first goal
    assert len(after) > 1  # and it moves once the executor is there
    stop_cleanly(executor)
    stop_cleanly(sim)


def test_a_forger_flooding_setpoints_is_refused_and_named_and_the_drone_flies_on(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    tmp_path: Path,
    node_env: dict[str, str],
) -> None:
    world = staying_world(tmp_path)
    w = load_world(world)
    g = GridGeometry(w.grid.rows, w.grid.cols, 1.0)
    statuses = probe.subscribe(topics.SIM_STATUS, DiagnosticStatus, qos.STEP)
    poses = probe.subscribe(topics.AGENT_POSE, PoseStamped, qos.STEP)
    goals = probe.publisher(topics.WAYPOINT, PoseStamped, qos.STEP)
    sim = launch(
        "surveillance_sim",
        "sim_node",
        ros_args=[
            "-p", f"world:={world}", "-p", "mode:=continuous", "-p", "policy:=random",
            "-p", f"executor:={PROBE_NAME}", "-p", "drone_max_speed:=1.0",
        ],
    )  # fmt: skip
    start = g.centre(w.grid.agent_start)
    far = max(w.grid.free, key=lambda c: math.dist(g.centre(c), start))
    near = min(
        (c for c in w.grid.free if c != w.grid.agent_start),
        key=lambda c: math.dist(g.centre(c), start),
    )

    def goal(cell: int) -> PoseStamped:
        msg = PoseStamped()
        msg.header.frame_id = g.frame
        msg.pose.position.x, msg.pose.position.y = g.centre(cell)
        msg.pose.position.z = 2.0
        msg.pose.orientation.w = 1.0
        return msg

    def last() -> dict[str, str]:
        return from_status(statuses[-1]) if statuses else {}

    def taken(cell: int, count: int) -> Callable[[], bool]:
        msg = goal(cell)

        def check() -> bool:
            if int(last().get("goals", 0)) >= count:
                return True
            goals.publish(msg)  # until the simulator has matched the probe and taken it
            return False

        return check

    def at(cell: int) -> Callable[[], bool]:
        x, y = g.centre(cell)
        return lambda: (
            bool(poses)
            and math.dist((poses[-1].pose.position.x, poses[-1].pose.position.y), (x, y)) < 1e-6
        )

    probe.wait_for(taken(far, 1), 60.0, what="the first goal taken", watch=[sim])
    probe.spin_for(1.0)  # the goals the probe sent until the status said so: all in now
    before = int(last()["goals"])
    out, err = tmp_path / "forger.out", tmp_path / "forger.err"
    with out.open("w") as stdout, err.open("w") as stderr:
        forger = subprocess.Popen(
            [sys.executable, str(FORGER), "setpoint", "0", "1000", "600"],
            stdout=stdout,
            stderr=stderr,
            env=node_env,
        )
    try:
        probe.wait_for(
            lambda: (
                "/forger" in last().get("foreign_publishers", "")
                and int(last()["foreign_waypoints"]) >= 1000
            ),
            60.0,
            what="a thousand forged setpoints refused",
            watch=[sim],
        )
        flooded, named = len(poses), int(last()["goals"])
        # The forger's first setpoints, before the graph names it (looked up 5 Hz,
        # discovery lagging), are taken as the executor's: rclpy gives no publisher id
        # with a message. Once it is named, none is: the goal taken last (ours, or the
        # forger's cell 0) is flown during the flood, and poses keep coming.
        forged = g.cell_at(0.5, 4.5)
        probe.wait_for(
            lambda: at(far)() or at(forged)(), 60.0, what="the drone at its goal", watch=[sim]
        )
        probe.wait_for(lambda: len(poses) >= flooded + 100, 60.0, what="poses", watch=[sim])
        assert forger.poll() is None, err.read_text()[-2000:]  # all during the flood
        v = last()
        assert int(v["goals"]) == named >= before and "/forger" in v["foreign_publishers"]
        assert int(v["foreign_waypoints"]) >= 1000
    finally:
        if forger.poll() is None:
            forger.send_signal(signal.SIGINT)
        try:
            forger.wait(30)
        except subprocess.TimeoutExpired:
            forger.kill()
            forger.wait(10)
    # the forger has left: the executor's goals are taken again and flown to
    probe.wait_for(
        lambda: not last().get("foreign_publishers"), 60.0, what="the forger gone", watch=[sim]
    )
    probe.wait_for(taken(near, named + 1), 60.0, what="a goal taken after the flood", watch=[sim])
    probe.wait_for(at(near), 60.0, what="the drone at its new goal", watch=[sim])
    stop_cleanly(sim)
    text = sim.output()
    assert "a publisher other than the executor (/forger)" in text
    assert "/forger" in text and "besides the followed executor" in text
