"""The stand-in autopilot's vehicle in process: its flight, its answers, its heartbeat."""

from __future__ import annotations

import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from surveillance_sim.autopilot.standin import Vehicle, parse_args
from surveillance_synth.runtime.mavlink_link import Link, LinkConfig
from surveillance_synth.runtime.offboard import PX4_OFFBOARD, px4_main_mode


def wire(msg: Any, system: int = 1, component: int = 191) -> Any:
    sender = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    receiver = mavlink.MAVLink(None)
    (decoded,) = receiver.parse_buffer(msg.pack(sender))
    return decoded


def target(north: float, east: float, down: float) -> Any:
    return wire(
        mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 2552, north, east, down, 0, 0, 0, 0, 0, 0, 0.5, 0
        )
    )


def command(cmd: int, *params: float) -> Any:
    padded = [*params, *[0.0] * (7 - len(params))]
    return wire(mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *padded))


def test_it_flies_to_the_target_no_faster_than_its_speed() -> None:
    v = Vehicle("px4", (0.0, 0.0, 0.0), speed=2.0)
    v.setpoint(target(3.0, 4.0, 0.0), 0.0)
    v.fly(1.0)
    assert math.dist(v.position, (0, 0, 0)) == pytest.approx(2.0)
    v.fly(10.0)
    assert v.position == [3.0, 4.0, 0.0] and v.yaw == pytest.approx(0.5)
    assert v.record["frames"] == [1] and v.record["type_masks"] == [2552]


def test_offboard_only_while_setpoints_stream_and_arming_is_recorded() -> None:
    v = Vehicle("px4", (0.0, 0.0, 0.0), speed=2.0)
    set_mode = command(mavlink.MAV_CMD_DO_SET_MODE, 1, PX4_OFFBOARD)
    assert v.command(set_mode, 1.0) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    v.setpoint(target(1, 1, -2), 1.0)
    assert v.command(set_mode, 1.2) == mavlink.MAV_RESULT_ACCEPTED and v.in_offboard()
    assert not v.record["armed_ever"]
    arm = command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert v.command(arm, 1.3) == mavlink.MAV_RESULT_ACCEPTED and v.record["armed_ever"]
    assert v.command(command(mavlink.MAV_CMD_DO_REPOSITION), 1.4) == (
        mavlink.MAV_RESULT_UNSUPPORTED
    )
    # what its heartbeat says, read as the bridge reads it
    link = Link(LinkConfig(), lambda _: None)
    ap = link.receive(wire(v.heartbeat(), 1, 1), "here", 2.0).heartbeat
    assert ap is not None and ap.flavor == "px4" and ap.armed
    assert px4_main_mode(ap.custom_mode) == PX4_OFFBOARD


def test_ardupilots_heartbeat_and_guided() -> None:
    v = Vehicle("ardupilot", (0.0, 0.0, 0.0), speed=2.0)
    v.setpoint(target(1, 1, -2), 0.0)
    assert v.command(command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4), 0.1) == 0 and v.in_offboard()
    assert v.command(command(mavlink.MAV_CMD_NAV_TAKEOFF), 0.2) == (
        mavlink.MAV_RESULT_UNSUPPORTED  # not armed: no takeoff
    )
    link = Link(LinkConfig(), lambda _: None)
    ap = link.receive(wire(v.heartbeat(), 1, 1), "here", 1.0).heartbeat
    assert ap is not None and ap.flavor == "ardupilot" and ap.custom_mode == 4


def test_bad_options_are_refused() -> None:
    with pytest.raises(SystemExit):
        parse_args(["--start", "1,nan,0"])
    with pytest.raises(SystemExit):
        parse_args(["--speed", "-1"])
    assert parse_args(["--start", "1,2,-3"]).start == (1.0, 2.0, -3.0)
