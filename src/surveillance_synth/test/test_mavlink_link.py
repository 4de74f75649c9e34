"""The MAVLink bridge's logic in process: frames, the link's timing, hostile messages.

No rclpy, no socket: every message is encoded by a pymavlink sender of its system and
component and decoded by a parser, as the bridge's socket does, then handed to
:class:`~surveillance_synth.runtime.mavlink_link.Link` with a made-up address and time.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from surveillance_synth.runtime.mavlink_link import (
    POSITION_AND_YAW,
    Link,
    LinkConfig,
    Pose,
    command_long,
    enu_to_ned,
    goal_problem,
    heartbeat,
    ned_to_enu,
    position_target,
    wrap,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)
from surveillance_synth.runtime.status import Level

AUTOPILOT = ("127.0.0.1", 14580)
finite = st.floats(-1e4, 1e4, allow_nan=False)


def wire(msg: Any, system: int = 1, component: int = 1) -> Any:
    """``msg`` as the bridge receives it: packed by its sender, parsed back."""
    sender = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    receiver = mavlink.MAVLink(None)
    receiver.robust_parsing = True
    (decoded,) = receiver.parse_buffer(msg.pack(sender))
    return decoded


def px4_heartbeat(system: int = 1, armed: bool = False, custom_mode: int = 3 << 16) -> Any:
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
        mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
    )
    msg = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base, custom_mode, 3, 3
    )
    return wire(msg, system)


def position(north: float, east: float, down: float, system: int = 1) -> Any:
    msg = mavlink.MAVLink_local_position_ned_message(0, north, east, down, 0.0, 0.0, 0.0)
    return wire(msg, system)


class Said(list[str]):
    """The lines a link says."""

    def __call__(self, line: str) -> None:
        self.append(line)


def up_link(config: LinkConfig | None = None, now: float = 0.0) -> tuple[Link, Said]:
    said = Said()
    link = Link(config or LinkConfig(), said)
    link.receive(px4_heartbeat(), AUTOPILOT, now)
    link.receive(position(0, 0, 0), AUTOPILOT, now)
    assert link.up
    return link, said


# -- frames ---------------------------------------------------------------------------
def test_enu_and_ned_swap_x_and_y_and_negate_z() -> None:
    assert enu_to_ned(3.0, 1.0, 2.0) == (1.0, 3.0, -2.0)
    assert ned_to_enu(1.0, 3.0, -2.0) == (3.0, 1.0, 2.0)


def test_headings_turn_between_east_and_north() -> None:
    assert yaw_enu_to_ned(0.0) == pytest.approx(math.pi / 2)  # facing east
    assert yaw_enu_to_ned(math.pi / 2) == pytest.approx(0.0)  # facing north
    assert yaw_enu_to_ned(math.pi) == pytest.approx(-math.pi / 2)  # facing west
    assert yaw_enu_to_ned(-math.pi / 2) == pytest.approx(math.pi)  # facing south
    assert wrap(3 * math.pi) == pytest.approx(math.pi) and wrap(-math.pi) == math.pi


@given(finite, finite, finite, st.floats(-10, 10))
def test_the_conversions_are_their_own_inverses(x: float, y: float, z: float, yaw: float) -> None:
    assert ned_to_enu(*enu_to_ned(x, y, z)) == (x, y, z)
    back = yaw_ned_to_enu(yaw_enu_to_ned(yaw))
    assert math.isclose(math.cos(back), math.cos(yaw), abs_tol=1e-9)
    assert math.isclose(math.sin(back), math.sin(yaw), abs_tol=1e-9)
    assert -math.pi < yaw_enu_to_ned(yaw) <= math.pi


def test_a_goal_becomes_a_position_target_in_ned_from_the_origin() -> None:
    config = LinkConfig(target_system=7, target_component=1, origin=(1.0, 1.0, 0.5))
    msg = wire(position_target(Pose(3.0, 1.0, 2.5, 0.0), config, 1234), 1, 191)
    assert msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert (msg.target_system, msg.target_component) == (7, 1)
    assert msg.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED
    assert (msg.x, msg.y, msg.z) == (0.0, 2.0, -2.0)
    assert msg.yaw == pytest.approx(math.pi / 2, abs=1e-6)
    assert msg.time_boot_ms == 1234
    ignored = msg.type_mask
    assert ignored == POSITION_AND_YAW
    assert not ignored & (
        mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    )
    assert ignored & mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE


def test_goals_not_finite_or_too_far_are_refused() -> None:
    config = LinkConfig(max_coordinate=100.0)
    assert goal_problem(Pose(1, 2, 3, 0), config) == ""
    assert "not finite" in goal_problem(Pose(math.nan, 2, 3, 0), config)
    assert "not finite" in goal_problem(Pose(1, 2, 3, math.inf), config)
    assert "beyond 100 m" in goal_problem(Pose(1, 200, 3, 0), config)


def test_the_bridge_says_it_is_an_onboard_controller_and_commands_its_autopilot() -> None:
    beat = wire(heartbeat(), 1, 191)
    assert beat.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert beat.autopilot == mavlink.MAV_AUTOPILOT_INVALID
    cmd = wire(command_long(400, (1, 0, 0, 0, 0, 0, 0), 2, LinkConfig(target_system=3)), 1, 191)
    assert (cmd.command, cmd.target_system, cmd.confirmation, cmd.param1) == (400, 3, 2, 1.0)


# -- the link's timing ------------------------------------------------------------------
def test_a_position_before_the_heartbeat_is_held_back() -> None:
    link = Link(LinkConfig(origin=(10.0, 20.0, 0.0)), Said())
    assert link.receive(position(1, 2, -3), AUTOPILOT, 0.0).pose is None
    assert link.counts["position_before_heartbeat"] == 1 and link.state() == "waiting"
    level, message, _ = link.status(0.1)
    assert level == Level.WARN and "waiting" in message
    heard = link.receive(px4_heartbeat(), AUTOPILOT, 0.5)
    assert heard.heartbeat is not None and heard.heartbeat.flavor == "px4"
    assert not link.up  # no position since the heartbeat yet
    pose = link.receive(position(1, 2, -3), AUTOPILOT, 0.6).pose
    assert pose == Pose(12.0, 21.0, 3.0, 0.0)  # ENU, from the origin
    assert link.up and link.status(0.6)[0] == Level.OK


def test_a_late_heartbeat_or_a_silent_position_loses_the_link_once_a_loss() -> None:
    link, said = up_link(LinkConfig(link_timeout=2.0))
    link.tick(1.9)
    assert link.up
    for t in (2.1, 2.5, 3.0):  # positions go on, the heartbeat does not
        assert link.receive(position(0, 0, 0), AUTOPILOT, t).pose is None
        link.tick(t)
    assert link.state() == "lost" and link.counts["link_lost"] == 1
    level, message, values = link.status(3.0)
    assert level == Level.ERROR and message.startswith("link_lost: no heartbeat for 3.0 s")
    assert values["link"] == "lost" and values["link_lost"] == 1
    assert any("link_lost" in line for line in said)
    link.receive(px4_heartbeat(), AUTOPILOT, 3.2)
    assert link.receive(position(1, 0, 0), AUTOPILOT, 3.3).pose == Pose(0.0, 1.0, 0.0, 0.0)
    assert link.up and link.status(3.3)[0] == Level.OK and "link back" in said[-1]
    for t in (4.0, 5.0, 5.4):  # now the position stops and the heartbeats go on
        link.receive(px4_heartbeat(), AUTOPILOT, t)
        link.tick(t)
    assert link.state() == "lost" and link.counts["link_lost"] == 2
    assert "no position for 2.1 s" in link.status(5.4)[1]


def test_the_heading_comes_from_attitude() -> None:
    link, _ = up_link()
    attitude = mavlink.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # north
    link.receive(wire(attitude), AUTOPILOT, 0.1)
    pose = link.receive(position(0, 0, 0), AUTOPILOT, 0.1).pose
    assert pose is not None and pose.yaw == pytest.approx(math.pi / 2)


def test_odometry_in_the_local_ned_frame_gives_position_and_heading() -> None:
    link = Link(LinkConfig(position_message="odometry"), Said())
    link.receive(px4_heartbeat(), AUTOPILOT, 0.0)
    half = math.sqrt(0.5)  # a quaternion of yaw pi/2 (east), NED
    zeros = [math.nan] * 21

    def odometry(frame: int) -> Any:
        msg = mavlink.MAVLink_odometry_message(
            0, frame, 0, 4.0, 5.0, -1.0, [half, 0, 0, half], 0, 0, 0, 0, 0, 0, zeros, zeros
        )
        return wire(msg)

    pose = link.receive(odometry(mavlink.MAV_FRAME_LOCAL_NED), AUTOPILOT, 0.1).pose
    assert pose is not None
    assert (pose.x, pose.y, pose.z) == (5.0, 4.0, 1.0) and pose.yaw == pytest.approx(0.0, abs=1e-6)
    assert link.receive(odometry(mavlink.MAV_FRAME_BODY_FRD), AUTOPILOT, 0.2).pose is None
    assert link.refused["odometry_frame"] == 1
    assert link.receive(position(1, 1, 1), AUTOPILOT, 0.3).pose is None  # not the source
    assert link.counts["other_message"] == 1


# -- hostile messages -----------------------------------------------------------------
@pytest.mark.parametrize(
    ("north", "key"),
    [
        (math.nan, "position_not_finite"),
        (math.inf, "position_not_finite"),
        (-math.inf, "position_not_finite"),
        (1e9, "position_out_of_range"),
        (3e38, "position_out_of_range"),
    ],
)
def test_positions_not_finite_or_huge_are_refused_counted_and_said_once(
    north: float, key: str
) -> None:
    link, said = up_link()
    before = len(said)
    for i in range(50):
        assert link.receive(position(north, 0, 0), AUTOPILOT, 0.01 * i).pose is None
    assert link.refused[key] == 50 and len(said) == before + 1
    level, message, values = link.status(0.5)
    assert level == Level.WARN and "refused" in message and values[f"input:{key}"] == 50
    assert link.receive(position(1, 1, 1), AUTOPILOT, 0.5).pose is not None  # it goes on
    assert link.status(6.0)[0] == Level.ERROR  # no position since: the link is lost


def test_a_strangers_messages_are_refused_and_the_link_is_the_autopilots() -> None:
    link, said = up_link()
    for t in (0.1, 0.2):
        assert link.receive(px4_heartbeat(system=42), ("127.0.0.1", 9), t) == link.receive(
            position(5, 5, 5, system=42), ("127.0.0.1", 9), t
        )
    assert link.refused["stranger"] == 4 and sum("system 42" in line for line in said) == 1
    # the autopilot's id from another address, while the link is up: a spoofer
    assert link.receive(position(9, 9, 9), ("127.0.0.1", 9), 0.3).pose is None
    assert link.refused["other_address"] == 1
    # another component of the autopilot's system (a camera) is not refused, only ignored
    beat = mavlink.MAVLink_heartbeat_message(30, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    link.receive(wire(beat, 1, 100), AUTOPILOT, 0.4)
    assert link.counts["other_component"] == 1 and link.up
    # a ground station sharing the system id is no autopilot
    gcs = mavlink.MAVLink_heartbeat_message(6, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    link.receive(wire(gcs, 1, 1), AUTOPILOT, 0.5)
    assert link.counts["not_an_autopilot"] == 1


def test_after_a_loss_the_autopilot_may_speak_from_a_new_address() -> None:
    link, _ = up_link()
    link.tick(3.0)
    assert link.state() == "lost" and link.address is None
    moved = ("127.0.0.1", 15000)
    link.receive(px4_heartbeat(), moved, 3.1)
    assert link.receive(position(0, 0, 0), moved, 3.2).pose is not None
    assert link.receive(position(0, 0, 0), AUTOPILOT, 3.3).pose is None


def test_bytes_that_are_no_mavlink_are_refused() -> None:
    link, _ = up_link()
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    bad = parser.parse_buffer(b"\xfd\x09\x00\x00\x00garbage that is no message")
    assert bad
    for msg in bad:
        link.receive(msg, AUTOPILOT, 0.1)
    assert link.refused["malformed"] >= 1 and link.up


def test_a_flood_of_positions_is_cut_to_the_rate_and_the_link_stays() -> None:
    link, _ = up_link(LinkConfig(max_position_rate=100.0))
    taken = sum(
        link.receive(position(0, 0, 0), AUTOPILOT, 0.1 + i * 1e-5).pose is not None
        for i in range(5000)
    )
    assert 100 <= taken <= 106  # a second's worth of burst and the 0.05 s since, no more
    assert link.refused["flood_position"] == 5000 - taken
    assert link.receive(position(0, 0, 0), AUTOPILOT, 1.0).pose is not None
    assert link.up


def test_a_commands_answer_to_another_is_not_ours() -> None:
    link, _ = up_link()
    ours = mavlink.MAVLink_command_ack_message(400, 0, 0, 0, 1, 191)
    assert link.receive(wire(ours), AUTOPILOT, 0.1).ack == (400, 0)
    untargeted = mavlink.MAVLink_command_ack_message(400, 4)  # MAVLink 1 style: no target
    assert link.receive(wire(untargeted), AUTOPILOT, 0.1).ack == (400, 4)
    to_gcs = mavlink.MAVLink_command_ack_message(400, 0, 0, 0, 255, 190)
    assert link.receive(wire(to_gcs), AUTOPILOT, 0.1).ack is None
    assert link.counts["ack_to_another"] == 1


def test_a_spoofers_heartbeat_holds_the_pin_only_while_it_beats() -> None:
    link = Link(LinkConfig(link_timeout=2.0), Said())
    spoofer = ("127.0.0.1", 9)
    link.receive(px4_heartbeat(), spoofer, 0.0)  # first, claiming the autopilot's id
    link.receive(px4_heartbeat(), AUTOPILOT, 0.5)
    assert link.refused["other_address"] == 1 and not link.up
    link.receive(px4_heartbeat(), AUTOPILOT, 2.5)  # the spoofer's beat is 2.5 s old
    assert link.receive(position(0, 0, 0), AUTOPILOT, 2.6).pose is not None
    assert link.address == AUTOPILOT
