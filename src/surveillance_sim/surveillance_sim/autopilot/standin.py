"""A stand-in MAVLink autopilot (pymavlink, loopback UDP): PX4's or ArduPilot's side of a link.

For the tests of ``mavlink_bridge`` where no PX4 or ArduPilot SITL can run. It sends
``HEARTBEAT`` at 1 Hz (PX4's or ArduPilot's, ``--flavor``), flies towards the latest
``SET_POSITION_TARGET_LOCAL_NED`` at ``--speed`` m/s at most (straight, no dynamics;
armed or not: it stands in for the vehicle's motion, not for its arming checks), reports
``LOCAL_POSITION_NED`` and ``ATTITUDE`` at ``--rate`` Hz and answers each
``COMMAND_LONG`` with a ``COMMAND_ACK``: ``DO_SET_MODE`` to OFFBOARD (PX4) or GUIDED
(ArduPilot) is accepted only while setpoints stream (one in the last 0.5 s, as PX4 asks:
else ``TEMPORARILY_REJECTED``), arming and takeoff are accepted, anything else is
``UNSUPPORTED``. SIGUSR1 makes it go silent for ``--silence`` s (it sends nothing and
drops what it hears, flying on to its last target): a cut link. ``--record FILE``
keeps what it saw as JSON, written anew every second and at exit: whether it was ever
armed, the setpoints' arrival times, frames, type masks and last targets, the commands
with their answers.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import tempfile
import time
from collections import deque
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from surveillance_synth.runtime.mavlink_socket import (
    MavlinkConnectionError,
    MavlinkSocket,
)
from surveillance_synth.runtime.offboard import COPTER_GUIDED, PX4_OFFBOARD, px4_main_mode

#: PX4's custom main mode POSCTL, the stand-in's mode before OFFBOARD.
PX4_POSCTL = 3
#: ArduCopter's LOITER, the stand-in's mode before GUIDED.
COPTER_LOITER = 5
#: Setpoint arrival times kept in the record.
KEPT = 2000


class Vehicle:
    """The stand-in's state: position (NED), target, mode, armed, what it was told."""

    def __init__(self, flavor: str, start: tuple[float, float, float], speed: float) -> None:
        self.flavor, self.speed = flavor, speed
        self.position = list(start)
        self.target: tuple[float, float, float] | None = None
        self.yaw = 0.0
        px4 = flavor == "px4"
        self.custom_mode = (PX4_POSCTL << 16) if px4 else COPTER_LOITER
        self.armed = False
        self.record: dict[str, Any] = {
            "flavor": flavor,
            "armed_ever": False,
            "setpoints": 0,
            "setpoint_times": [],
            "frames": [],
            "type_masks": [],
            "targets": [],
            "commands": [],
            "mode_changes": [],
            "silences": [],
            "strangers": 0,
        }
        self.times: deque[float] = deque(maxlen=KEPT)
        self.last_setpoint = -math.inf

    def in_offboard(self) -> bool:
        """Whether the vehicle is in its offboard mode."""
        if self.flavor == "px4":
            return px4_main_mode(self.custom_mode) == PX4_OFFBOARD
        return self.custom_mode == COPTER_GUIDED

    def fly(self, dt: float) -> None:
        """``dt`` seconds towards the target at the speed at most."""
        if self.target is None:
            return
        d = [t - p for t, p in zip(self.target, self.position, strict=True)]
        dist = math.sqrt(sum(c * c for c in d))
        step = self.speed * dt
        if dist <= step:
            self.position = list(self.target)
        else:
            self.position = [p + c / dist * step for p, c in zip(self.position, d, strict=True)]

    def setpoint(self, msg: Any, now: float) -> None:
        """A ``SET_POSITION_TARGET_LOCAL_NED``: recorded, and flown to."""
        rec = self.record
        rec["setpoints"] += 1
        self.times.append(now)
        self.last_setpoint = now
        for key, value in (("frames", msg.coordinate_frame), ("type_masks", msg.type_mask)):
            if value not in rec[key]:
                rec[key].append(value)
        target = (float(msg.x), float(msg.y), float(msg.z))
        if all(math.isfinite(v) for v in target):
            self.target = target
            self.yaw = float(msg.yaw)
            entry = [*target, self.yaw]
            if not rec["targets"] or rec["targets"][-1] != entry:
                rec["targets"] = [*rec["targets"][-199:], entry]

    def command(self, msg: Any, now: float) -> int:
        """A ``COMMAND_LONG``: the result to answer (module docstring)."""
        cmd = int(msg.command)
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            wanted = int(msg.param2)
            mode = (wanted << 16) if self.flavor == "px4" else wanted
            offboard = PX4_OFFBOARD if self.flavor == "px4" else COPTER_GUIDED
            if wanted == offboard and now - self.last_setpoint > 0.5:
                result = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            else:
                result = mavlink.MAV_RESULT_ACCEPTED
                self.custom_mode = mode
                self.record["mode_changes"].append({"at": now, "custom_mode": mode})
        elif cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = msg.param1 == 1.0
            self.record["armed_ever"] |= self.armed
            result = mavlink.MAV_RESULT_ACCEPTED
        elif cmd == mavlink.MAV_CMD_NAV_TAKEOFF and self.armed:
            result = mavlink.MAV_RESULT_ACCEPTED
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        self.record["commands"].append({"at": now, "command": cmd, "result": result})
        return result

    def heartbeat(self) -> Any:
        """Its ``HEARTBEAT``."""
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        autopilot = (
            mavlink.MAV_AUTOPILOT_PX4
            if self.flavor == "px4"
            else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        )
        state = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, autopilot, base, self.custom_mode, state, 3
        )

    def reports(self, boot_ms: int) -> list[Any]:
        """Its ``LOCAL_POSITION_NED`` and ``ATTITUDE`` now."""
        x, y, z = self.position
        position = mavlink.MAVLink_local_position_ned_message(boot_ms, x, y, z, 0.0, 0.0, 0.0)
        attitude = mavlink.MAVLink_attitude_message(boot_ms, 0.0, 0.0, self.yaw, 0.0, 0.0, 0.0)
        return [position, attitude]


def write_record(path: Path, vehicle: Vehicle) -> None:
    """The record as JSON, written atomically (temp file, then rename)."""
    record = dict(vehicle.record, setpoint_times=list(vehicle.times), armed=vehicle.armed)
    record["position"] = vehicle.position
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(record, f)
    os.replace(tmp, path)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The stand-in's options."""
    p = argparse.ArgumentParser(prog="standin_autopilot", description=__doc__.split("\n")[0])
    p.add_argument("--connect", default="udpout:127.0.0.1:14540", help="pymavlink connection")
    p.add_argument("--flavor", choices=("px4", "ardupilot"), default="px4")
    p.add_argument("--system", type=int, default=1, help="its system id")
    p.add_argument("--start", default="0,0,0", help="start position N,E,D (m)")
    p.add_argument("--speed", type=float, default=2.0, help="top speed, m/s")
    p.add_argument("--rate", type=float, default=30.0, help="position reports a second")
    p.add_argument("--silence", type=float, default=5.0, help="seconds silent on SIGUSR1")
    p.add_argument("--record", type=Path, default=None, help="JSON record of what it saw")
    args = p.parse_args(argv)
    try:
        start = tuple(float(v) for v in args.start.split(","))
    except ValueError:
        p.error(f"--start: expected N,E,D in metres, got {args.start!r}")
    if len(start) != 3 or not all(math.isfinite(v) for v in start):
        p.error(f"--start: expected N,E,D in metres, got {args.start!r}")
    if not (0 < args.speed < 1000 and 0 < args.rate <= 1000 and 0 <= args.silence < 3600):
        p.error("--speed, --rate and --silence: expected positive numbers of a sane size")
    if not 1 <= args.system <= 255:
        p.error("--system: expected 1..255")
    args.start = start
    return args


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``standin_autopilot``: runs until SIGINT or SIGTERM."""
    args = parse_args(argv)
    try:
        link = MavlinkSocket(args.connect, args.system, mavlink.MAV_COMP_ID_AUTOPILOT1)
    except MavlinkConnectionError as exc:
        print(f"standin_autopilot: error: {exc}", file=sys.stderr)
        return 2
    vehicle = Vehicle(args.flavor, args.start, args.speed)
    stop: list[int] = []
    silent_until = [0.0]

    def go_silent(*_: object) -> None:
        now = time.monotonic()
        silent_until[0] = now + args.silence
        vehicle.record["silences"].append([now, now + args.silence])

    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGUSR1, go_silent)
    run(link, vehicle, args, stop, silent_until)
    if args.record is not None:
        write_record(args.record, vehicle)
    link.close()
    return 0


def run(
    link: MavlinkSocket,
    vehicle: Vehicle,
    args: argparse.Namespace,
    stop: list[int],
    silent_until: list[float],
) -> None:
    """The stand-in's loop: hear, fly, report, beat, record, until ``stop``."""
    start = last = time.monotonic()
    next_report = next_beat = next_record = start
    period = 1.0 / args.rate
    while not stop:
        now = time.monotonic()
        silent = now < silent_until[0]
        messages, _ = link.read(1000)
        for msg, address in messages:
            if silent:
                continue
            if msg.get_srcSystem() != args.system:
                vehicle.record["strangers"] += 1
                continue
            if link.listens:
                link.peer = address
            kind = msg.get_type()
            if kind == "SET_POSITION_TARGET_LOCAL_NED":
                vehicle.setpoint(msg, now)
            elif kind == "COMMAND_LONG":
                result = vehicle.command(msg, now)
                link.send(mavlink.MAVLink_command_ack_message(int(msg.command), result))
        vehicle.fly(now - last)
        last = now
        boot_ms = int((now - start) * 1000)
        if now >= next_report:
            next_report = max(next_report + period, now - period)
            if not silent:
                for report in vehicle.reports(boot_ms):
                    link.send(report)
        if now >= next_beat:
            next_beat += 1.0
            if not silent:
                link.send(vehicle.heartbeat())
        if args.record is not None and now >= next_record:
            next_record += 1.0
            write_record(args.record, vehicle)
        time.sleep(0.002)


if __name__ == "__main__":
    sys.exit(main())
