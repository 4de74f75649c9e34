"""The MAVLink bridge over real DDS and real UDP, against a stand-in autopilot (issue 31).

The closed loop: the simulator in continuous time for the target and the detector, the
executor on its clock, ``mavlink_bridge``, and ``standin_autopilot`` (pymavlink, on a
loopback UDP port) as the vehicle. The executor's goals reach the stand-in as
``SET_POSITION_TARGET_LOCAL_NED``; the stand-in's ``LOCAL_POSITION_NED`` comes back as
the executor's pose. The simulator's drone follows that pose (its setpoints are the
bridge's poses, at a speed no drone has), so its detector looks from where the stand-in
is. The logic is tested in process (``test_mavlink_link.py``, ``test_offboard.py``).
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from attacks import Claims, unsound_claims
from closed_loop import synthesize_to
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from test_on_time import staying_world

from ros_harness import NodeProcess, TopicProbe, stop_cleanly
from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.grid import GridGeometry
from surveillance_msgs_py.status import from_status, status_level
from surveillance_synth.formats.world_file import load_world
from surveillance_synth.runtime.mavlink_link import POSITION_AND_YAW, SAY_EVERY, yaw_enu_to_ned
from surveillance_synth.runtime.mavlink_socket import MavlinkSocket

SPEED = 0.2  # the target's top speed, m/s: a game step may take 5 s
ALTITUDE = 2.0
RATE = 10.0  # the bridge's setpoint rate
HOSTILE = ("stranger", "other_address", "malformed")  # what the bridge counts of them
PAPER = GridGeometry(5, 5, 1.0)
#: The bridge's pose, the executor's and the simulator's drone's (as its setpoints); the
#: simulator's own pose stays on its topic, heard by nobody
VEHICLE_POSE = "mavlink/agent/pose"


def free_port() -> int:
    """A UDP port of loopback nobody holds now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def read_record(path: Path) -> dict[str, Any]:
    """The stand-in's record (written anew every second)."""
    return dict(json.loads(path.read_text())) if path.exists() else {}


def bridge_diagnostics(diagnostics: list[DiagnosticArray]) -> list[tuple[int, dict[str, str]]]:
    """The bridge's statuses on ``/diagnostics``: (level, values)."""
    return [
        (status_level(s), from_status(s))
        for a in diagnostics
        for s in a.status
        if s.hardware_id.endswith("/mavlink_bridge")
    ]


class Loop:
    """The processes of a closed loop over MAVLink, and what the probe hears of them."""

    def __init__(
        self,
        launch: Callable[..., NodeProcess],
        probe: TopicProbe,
        tmp_path: Path,
        bridge: tuple[str, ...] = (),
    ) -> None:
        self.probe = probe
        world = staying_world(tmp_path)
        strategy = synthesize_to(world, "G p5", None, tmp_path / "s.json").path
        self.claims = Claims.heard_by(probe)
        self.goals = probe.subscribe(topics.WAYPOINT, PoseStamped, qos.STEP)
        self.diagnostics = probe.subscribe("/diagnostics", DiagnosticArray, 100)
        self.port = port = free_port()
        self.record = tmp_path / "standin.json"
        start = PAPER.centre(load_world(world).grid.agent_start)
        self.autopilot = launch(
            "surveillance_sim",
            "standin_autopilot",
            args=[
                "--connect", f"udpout:127.0.0.1:{port}", "--record", str(self.record),
                "--start", f"{start[1]},{start[0]},{-ALTITUDE}", "--speed", "2.0",
            ],
        )  # fmt: skip
        self.bridge = launch(
            "surveillance_synth",
            "mavlink_bridge",
            ros_args=[
                "-p", f"connection:=udpin:127.0.0.1:{port}", "-p", f"setpoint_rate_hz:={RATE}",
                "-p", "use_sim_time:=true", "-r", f"{topics.AGENT_POSE}:={VEHICLE_POSE}", *bridge,
            ],
        )  # fmt: skip
        # the simulator: the target, the detector, the clock; its drone flies to the
        # bridge's poses (its setpoints)
        self.sim = launch(
            "surveillance_sim",
            "sim_node",
            ros_args=[
                "-p", f"world:={world}", "-p", "mode:=continuous", "-p", "policy:=evasive",
                "-p", "real_time_factor:=1.0", "-p", f"target_speed_mps:={SPEED}",
                "-p", "seed:=5", "-p", "executor:=mavlink_bridge",
                "-p", "drone_max_speed:=100.0", "-p", "drone_max_accel:=10000.0",
                "-r", f"{topics.WAYPOINT}:={VEHICLE_POSE}",
            ],
        )  # fmt: skip
        self.executor = launch(
            "surveillance_synth",
            "executor_node",
            ros_args=[
                "-p", f"strategy:={strategy}", "-p", f"world:={world}", "-p", "clock:=time",
                "-p", "use_sim_time:=true", "-p", f"target_max_speed:={SPEED}",
                "-p", "detection_timeout:=0.3", "-p", "max_clock_offset:=3.0",
                "-p", f"altitude:={ALTITUDE}", "-p", "setpoint_rate_hz:=5.0",
                "-p", "sources:=['sim_node', 'mavlink_bridge']",
                "-r", f"{topics.AGENT_POSE}:={VEHICLE_POSE}",
            ],
        )  # fmt: skip
        self.procs = [self.autopilot, self.bridge, self.sim, self.executor]

    def decisions(self, count: int, timeout: float = 240.0) -> None:
        """Wait until ``count`` decisions were heard (with their beliefs)."""
        claims = self.claims
        self.probe.wait_for(
            lambda: min(len(claims.statuses), len(claims.beliefs)) >= count,
            timeout,
            what=f"{count} decisions",
            watch=self.procs,
        )

    def stop(self) -> dict[str, Any]:
        """Stop every process cleanly; the stand-in's last record."""
        for proc in (self.executor, self.sim, self.bridge, self.autopilot):
            stop_cleanly(proc)
        return read_record(self.record)


def assert_held_on_time(decisions: list[dict[str, str]]) -> None:
    """``G p5`` held on time at every decision after the first, as test_on_time checks."""
    for v in decisions[1:]:
        bad = {k: n for k, n in v.items() if k.startswith(("fault:", "input:")) and int(n)}
        assert not bad, (bad, v["step"])
        assert v["guarantee"] == "True" and v["exact_in_abstract"] == "True", v
        assert v["holds:p5"] == "True" and int(v["target_steps"]) == 1, v
        assert float(v["time_margin_s"]) > 0, v


def rounded(north: float, east: float, down: float, yaw: float) -> tuple[float, ...]:
    """A target to compare: millimetres, and a heading of pi or -pi alike."""
    heading = round(yaw, 3)
    return (
        round(north, 3),
        round(east, 3),
        round(down, 3),
        abs(heading) if abs(heading) == 3.142 else heading,
    )


def ned_of(goal: PoseStamped) -> tuple[float, ...]:
    """A goal of the map frame as the stand-in must hear it: NED, heading too."""
    p, q = goal.pose.position, goal.pose.orientation
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
    return rounded(p.y, p.x, -p.z, yaw_enu_to_ned(yaw))


def setpoint_rate(times: list[float], window: float = 5.0) -> float:
    """Setpoints a second over the last ``window`` s of arrival times."""
    last = [t for t in times if t >= times[-1] - window]
    return (len(last) - 1) / (last[-1] - last[0])


def hostile_messages(port: int, flood: int = 100) -> int:
    """To the bridge's port: a stranger's flood, the autopilot's id from another address
    with a position not finite, and bytes that are no MAVLink (a part of which may parse
    as a stranger's); how many datagrams were sent in all.

    A burst of hundreds of datagrams outgrows the kernel's receive buffer of a bridge a
    busy machine keeps from reading (CI, stop 35): the test sends a round at a time.
    """
    stranger = MavlinkSocket(f"udpout:127.0.0.1:{port}", 42, 1)
    beat = mavlink.MAVLink_heartbeat_message(2, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 4, 3)
    for _ in range(flood):
        stranger.send(beat)
    spoofer = MavlinkSocket(f"udpout:127.0.0.1:{port}", 1, 1)
    for _ in range(5):
        spoofer.send(mavlink.MAVLink_local_position_ned_message(0, math.nan, 0, 0, 0, 0, 0))
        spoofer.write(b"\xfd\x09\x00\x00\x00 no MAVLink at all")
    stranger.close()
    spoofer.close()
    return flood + 10


def test_the_closed_loop_over_mavlink_holds_g_p5_on_time(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    loop = Loop(launch, probe, tmp_path)
    loop.decisions(25)
    decisions = loop.claims.decisions()
    probe.spin_for(1.0)
    bridge = bridge_diagnostics(loop.diagnostics)
    record = loop.stop()
    assert_held_on_time(decisions)
    bad, checked = unsound_claims(loop.claims, PAPER)
    assert not bad and checked >= 10, (bad, checked)
    # the setpoints: NED, position and yaw only, at the configured rate
    assert record["frames"] == [mavlink.MAV_FRAME_LOCAL_NED]
    assert record["type_masks"] == [POSITION_AND_YAW]
    assert 0.8 * RATE <= setpoint_rate(record["setpoint_times"]) <= 1.2 * RATE
    sent = {ned_of(g) for g in loop.goals}
    heard = [rounded(*t) for t in record["targets"]]
    # the goals the probe heard (it may miss the first: discovery) reached it in NED
    assert len(set(heard) & sent) >= 4 and heard[-1] == ned_of(loop.goals[-1]), (heard, sent)
    # never armed, never told to change mode
    assert record["armed_ever"] is False and record["commands"] == []
    assert record["strangers"] == 0
    level, values = bridge[-1]
    assert values["link"] == "up" and values["link_lost"] == "0" and level == 0, values
    assert values["offboard"] == "off" and int(values["setpoints"]) > 100


def test_a_link_cut_for_five_seconds_is_a_fault_and_no_guarantee(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    loop = Loop(launch, probe, tmp_path)
    claims = loop.claims
    loop.decisions(10)
    cut_at = time.monotonic()
    os.kill(loop.autopilot.popen.pid, signal.SIGUSR1)  # silent for 5 s
    before, live_before = len(claims.statuses), len(claims.live)
    seen: dict[str, float] = {}

    def said_within_the_cut() -> bool:
        if any("pose_silent" in from_status(s)["no_guarantee"] for s in claims.live[-5:]):
            seen.setdefault("pose_silent", time.monotonic() - cut_at)
        if any(lv == 2 and v["link"] == "lost" for lv, v in bridge_diagnostics(loop.diagnostics)):
            seen.setdefault("link_lost", time.monotonic() - cut_at)
        return len(seen) == 2

    probe.wait_for(said_within_the_cut, 5.0, what="pose_silent and link_lost", watch=loop.procs)
    # within the cut: from the first live status that says pose_silent on, none claims
    during = [from_status(s) for s in claims.live[live_before:]]
    silent = next(i for i, v in enumerate(during) if "pose_silent" in v["no_guarantee"])
    claiming = [v for v in during[silent:] if v["guarantee"] == "True"]
    assert not claiming and time.monotonic() - cut_at < 5.0, claiming
    # after the cut: decisions again, the link back
    loop.decisions(before + 8)
    bridge = bridge_diagnostics(loop.diagnostics)
    record = loop.stop()
    assert record["silences"]
    after = claims.decisions()[before:]
    assert int(after[-1]["fault:pose_silent"]) >= 1
    # the executor's rules after a silence: a step longer than the time assumption (5 s
    # here: the cut alone is 5 s) is a fault (step_too_slow) and claims nothing; a
    # decision claims the guarantee again only from a step within the assumption and
    # without a new fault
    back = [v for v in after if int(v["fault:pose_silent"]) >= 1]
    assert back, after[-1]
    first = back[0]
    within = int(first["target_steps"]) == 1 and float(first["time_margin_s"]) > 0
    assert (first["guarantee"] == "True") <= within, first
    if not within:
        assert int(first["fault:step_too_slow"]) >= 1 and "fault" in first["no_guarantee"], first
    faults = [sum(int(n) for k, n in v.items() if k.startswith("fault:")) for v in after]
    for i, v in enumerate(after[1:], 1):
        if v["guarantee"] == "True":
            assert faults[i] == faults[i - 1] and v["exact_in_abstract"] == "True", v
            assert int(v["target_steps"]) == 1 and float(v["time_margin_s"]) > 0, v
    bad, _ = unsound_claims(claims, PAPER)
    assert not bad, bad
    _, values = bridge[-1]
    assert values["link"] == "up" and values["link_lost"] == "1", values


def test_arm_and_offboard_stream_setpoints_first_then_switch_then_arm(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    """With ``arm:=true offboard:=true`` the stand-in (PX4, disarmed in POSCTL) hears a
    second of setpoints, then OFFBOARD, then arming, each accepted; a stranger's messages
    and values no autopilot sends on the bridge's port are refused and counted."""
    loop = Loop(launch, probe, tmp_path, bridge=("-p", "arm:=true", "-p", "offboard:=true"))
    loop.decisions(5)
    probe.wait_for(
        lambda: any(v.get("offboard") == "done" for _, v in bridge_diagnostics(loop.diagnostics)),
        30.0,
        what="the offboard sequence done",
        watch=loop.procs,
    )
    sent, started = 0, time.monotonic()
    deadline = started + 60.0

    def counted() -> bool:
        values = bridge_diagnostics(loop.diagnostics)[-1][1]
        return all(int(values.get(f"input:{k}", 0)) >= 1 for k in HOSTILE)

    while not counted():  # a round lost to a full receive buffer is sent again
        assert time.monotonic() < deadline, "the bridge counted no hostile message of a kind"
        sent += hostile_messages(loop.port)
        probe.spin_for(1.0)
    loop.decisions(len(loop.claims.statuses) + 3)  # the loop goes on
    _, values = bridge_diagnostics(loop.diagnostics)[-1]
    # (the kernel may drop a part of a burst of datagrams: not every one is read)
    assert values["link"] == "up" and 1 <= int(values["input:stranger"]) <= sent, values
    record = loop.stop()
    said = [line for line in loop.bridge.output().splitlines() if "from system 42" in line]
    # one line for the flood (and one more each SAY_EVERY s of rounds), counted in the
    # diagnostics
    said_at_most = 1 + int((time.monotonic() - started) / SAY_EVERY)
    assert 1 <= len(said) <= said_at_most, said
    commands = [(c["command"], c["result"]) for c in record["commands"]]
    accepted = mavlink.MAV_RESULT_ACCEPTED
    assert commands == [
        (mavlink.MAV_CMD_DO_SET_MODE, accepted),
        (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, accepted),
    ], commands
    mode_at, arm_at = (c["at"] for c in record["commands"])
    first = record["setpoint_times"][0]
    before_mode = [t for t in record["setpoint_times"] if t < mode_at]
    assert first < mode_at < arm_at and len(before_mode) >= RATE * 0.8, len(before_mode)
    assert record["armed_ever"] is True and record["mode_changes"][0]["custom_mode"] == 6 << 16


def test_a_bad_connection_is_one_line_and_exit_2(
    launch: Callable[..., NodeProcess], tmp_path: Path
) -> None:
    for connection, expected in (
        ("serial:/dev/ttyS0", "expected udpin:HOST:PORT"),
        ("udpin:localhost:14540", "numeric IPv4 address"),
        ("udpin:127.0.0.1:70000", "not in 1..65535"),
    ):
        bridge = launch(
            "surveillance_synth",
            "mavlink_bridge",
            ros_args=["-p", f"connection:={connection}"],
        )
        assert bridge.popen.wait(timeout=60) == 2
        text = bridge.output()
        errors = [line for line in text.splitlines() if "error:" in line]
        assert len(errors) == 1 and expected in errors[0], text
        assert "Traceback" not in text
    standin = launch("surveillance_sim", "standin_autopilot", args=["--start", "1,2"])
    assert standin.popen.wait(timeout=60) == 2
    assert "--start: expected N,E,D" in standin.output() and "Traceback" not in standin.output()
