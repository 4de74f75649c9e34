"""The MAVLink link to an autopilot, without ROS or sockets: frames, validation, link timing.

The executor speaks ROS in the map frame, ENU (x east, y north, z up, yaw from x towards
y); PX4 and ArduPilot speak MAVLink in their local frame, NED (x north, y east, z down,
yaw from north towards east). :func:`enu_to_ned` and :func:`ned_to_enu` swap x and y and
negate z, :func:`yaw_enu_to_ned` turns a heading (``pi/2 - yaw``, wrapped); the
autopilot's local origin sits at ``LinkConfig.origin`` in the map.

:class:`Link` takes the autopilot's messages as pymavlink decoded them, each with the
address it came from, and says what they mean: the vehicle's pose in the map (stamped by
the caller at receipt: ``time_boot_ms`` is milliseconds since the *autopilot* booted, a
clock of its own that drifts from and restarts without ours, so it is no ROS stamp),
its heartbeat, a command's answer. Everything else is refused and counted under its own
name, one line said per kind (at most every :data:`SAY_EVERY` s): a message of another
system id (``stranger``), one claiming the autopilot's id from another address while the
link is up (``other_address``), bytes that are no MAVLink (``malformed``), a position that
is not finite or beyond ``max_coordinate`` metres (``position_not_finite``,
``position_out_of_range``), positions faster than ``max_position_rate`` (``flood_position``).

The link is up while the autopilot's heartbeat and its position are both younger than
``link_timeout``; positions are forwarded only then (one that comes before the first
heartbeat is held back). When either goes silent the link is lost: counted
(``link_lost``, once a loss), an error in :meth:`Link.status`, no pose until both speak
again. The address of the autopilot's heartbeat is pinned while that heartbeat speaks:
silent for ``link_timeout``, the pin is released (a restarted autopilot speaks from a
new port, and a spoofer's one heartbeat holds nothing for long).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from surveillance_synth.runtime.status import Level

#: Seconds between two lines said about one kind of refused message.
SAY_EVERY = 5.0
#: Seconds a refusal is said in the status after it happened.
REFUSAL_SAID = 5.0
#: The position messages the link can take the pose from (``position_message``).
POSITION_MESSAGES = ("local_position_ned", "odometry")


def wrap(angle: float) -> float:
    """``angle`` in ``(-pi, pi]``."""
    wrapped = math.remainder(angle, 2 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def enu_to_ned(x: float, y: float, z: float) -> tuple[float, float, float]:
    """A point of the ENU frame in NED: ``(y, x, -z)``."""
    return y, x, -z


def ned_to_enu(north: float, east: float, down: float) -> tuple[float, float, float]:
    """A point of the NED frame in ENU: ``(east, north, -down)``."""
    return east, north, -down


def yaw_enu_to_ned(yaw: float) -> float:
    """An ENU heading (from x east towards y north) as NED's (from north towards east)."""
    return wrap(math.pi / 2 - yaw)


#: The conversion is its own inverse.
yaw_ned_to_enu = yaw_enu_to_ned


@dataclass(frozen=True)
class LinkConfig:
    """What the link expects of the autopilot (the bridge's parameters, validated)."""

    #: the autopilot's system and component ids (0: any component)
    target_system: int = 1
    target_component: int = 1
    #: seconds without a heartbeat or a position that lose the link
    link_timeout: float = 2.0
    #: the autopilot's local origin in the map frame (ENU, metres)
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: metres a coordinate may be from the origin
    max_coordinate: float = 10_000.0
    #: positions a second taken at most (a burst of one second's worth is allowed)
    max_position_rate: float = 250.0
    #: ``local_position_ned`` or ``odometry`` (:data:`POSITION_MESSAGES`)
    position_message: str = "local_position_ned"
    #: the bridge's own system and component ids (a command's answer must be to them)
    system_id: int = 1
    component_id: int = 191


@dataclass(frozen=True)
class Pose:
    """The vehicle in the map frame, ENU: position (m) and heading (rad)."""

    x: float
    y: float
    z: float
    yaw: float


@dataclass(frozen=True)
class Autopilot:
    """What the autopilot's heartbeat says about it."""

    autopilot: int
    vehicle_type: int
    base_mode: int
    custom_mode: int
    system_status: int

    @property
    def armed(self) -> bool:
        """Whether the vehicle says it is armed."""
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def flavor(self) -> str:
        """``px4``, ``ardupilot`` or ``other``."""
        if self.autopilot == mavlink.MAV_AUTOPILOT_PX4:
            return "px4"
        if self.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
            return "ardupilot"
        return "other"


@dataclass(frozen=True)
class Received:
    """What one message meant: a pose to publish, a heartbeat, a command's answer."""

    pose: Pose | None = None
    heartbeat: Autopilot | None = None
    #: ``(command, result)`` of a ``COMMAND_ACK``
    ack: tuple[int, int] | None = None


NOTHING = Received()


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def odometry_yaw(q: Any) -> float:
    """The heading of an ``ODOMETRY`` quaternion ``(w, x, y, z)``, NED."""
    w, x, y, z = (float(v) for v in q)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class Link:
    """The autopilot's messages in, the vehicle's pose and the link's state out.

    ``say`` takes each line worth a log (a refusal, once per kind per :data:`SAY_EVERY`
    s; the link lost and back). Times are seconds of one monotonic clock.
    """

    def __init__(self, config: LinkConfig, say: Callable[[str], None]) -> None:
        self.config, self.say = config, say
        self.counts: Counter[str] = Counter()
        self.refused: Counter[str] = Counter()
        self.heartbeat_at: float | None = None
        self.position_at: float | None = None
        self.autopilot: Autopilot | None = None
        #: the address the autopilot speaks from, while the link is up
        self.address: object = None
        self.up = False
        self.lost_since: float | None = None
        self.yaw_ned: float | None = None
        self.last_refusal = ""
        self._refused_at = -math.inf
        self._said: dict[str, float] = {}
        self._tokens = config.max_position_rate
        self._filled_at: float | None = None

    # -- refusals -----------------------------------------------------------------
    def refuse(self, key: str, why: str, now: float) -> None:
        """Count ``key``; say ``why`` unless this kind was said in the last SAY_EVERY s."""
        self.refused[key] += 1
        self.last_refusal, self._refused_at = why, now
        if now - self._said.get(key, -math.inf) >= SAY_EVERY:
            self._said[key] = now
            self.say(f"refused: {why} ({key}: {self.refused[key]} so far)")

    # -- messages -----------------------------------------------------------------
    def receive(self, msg: Any, address: object, now: float) -> Received:
        """One decoded message from ``address`` at ``now``: what it means (module docstring)."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.refuse("malformed", f"bytes from {address} that are no MAVLink message", now)
            return NOTHING
        system, component = msg.get_srcSystem(), msg.get_srcComponent()
        config = self.config
        if system != config.target_system:
            why = f"{kind} from system {system} (the autopilot is system {config.target_system})"
            self.refuse("stranger", why, now)
            return NOTHING
        if config.target_component and component != config.target_component:
            self.counts["other_component"] += 1  # a camera, a GCS on the vehicle: not ours
            return NOTHING
        if not self._heard_recently(self.heartbeat_at, now):
            self.address = None  # a pin whose heartbeat went silent holds nothing
        if self.address is not None and address != self.address:
            why = f"{kind} claiming system {system} from {address} (it speaks from {self.address})"
            self.refuse("other_address", why, now)
            return NOTHING
        if kind == "HEARTBEAT":
            return self._heartbeat(msg, address, now)
        if kind == "COMMAND_ACK":
            if msg.target_system not in (0, config.system_id) or msg.target_component not in (
                0,
                config.component_id,
            ):
                self.counts["ack_to_another"] += 1  # a ground station's answer
                return NOTHING
            return Received(ack=(int(msg.command), int(msg.result)))
        if kind == "ATTITUDE":
            if _finite(msg.yaw):
                self.yaw_ned = float(msg.yaw)
            return NOTHING
        if kind == "LOCAL_POSITION_NED" and config.position_message == "local_position_ned":
            return self._position(msg.x, msg.y, msg.z, self.yaw_ned, now)
        if kind == "ODOMETRY" and config.position_message == "odometry":
            if msg.frame_id != mavlink.MAV_FRAME_LOCAL_NED:
                self.refuse(
                    "odometry_frame", f"ODOMETRY in frame {msg.frame_id}, not LOCAL_NED", now
                )
                return NOTHING
            if not _finite(*msg.q):
                return self._position(math.nan, 0.0, 0.0, None, now)
            return self._position(msg.x, msg.y, msg.z, odometry_yaw(msg.q), now)
        self.counts["other_message"] += 1
        return NOTHING

    def _heartbeat(self, msg: Any, address: object, now: float) -> Received:
        if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            self.counts["not_an_autopilot"] += 1  # a ground station or companion of ours
            return NOTHING
        self.heartbeat_at = now
        if self.address is None:
            self.address = address
        self.autopilot = Autopilot(
            int(msg.autopilot),
            int(msg.type),
            int(msg.base_mode),
            int(msg.custom_mode),
            int(msg.system_status),
        )
        self.counts["heartbeats"] += 1
        self._update(now)
        return Received(heartbeat=self.autopilot)

    def _position(
        self, north: float, east: float, down: float, yaw: float | None, now: float
    ) -> Received:
        if not _finite(north, east, down) or (yaw is not None and not _finite(yaw)):
            self.refuse(
                "position_not_finite", f"a position ({north}, {east}, {down}) not finite", now
            )
            return NOTHING
        bound = self.config.max_coordinate
        if max(abs(north), abs(east), abs(down)) > bound:
            why = f"a position ({north:g}, {east:g}, {down:g}) beyond {bound:g} m"
            self.refuse("position_out_of_range", why, now)
            return NOTHING
        if not self._take_token(now):
            why = f"positions faster than {self.config.max_position_rate:g} a second"
            self.refuse("flood_position", why, now)
            return NOTHING
        if not self._heard_recently(self.heartbeat_at, now):
            self.counts["position_before_heartbeat"] += 1
            return NOTHING
        self.position_at = now
        self.counts["positions"] += 1
        self._update(now)
        if not self.up:
            return NOTHING
        x, y, z = ned_to_enu(north, east, down)
        ox, oy, oz = self.config.origin
        heading = 0.0 if yaw is None else yaw_ned_to_enu(yaw)
        return Received(pose=Pose(x + ox, y + oy, z + oz, heading))

    def _take_token(self, now: float) -> bool:
        rate = self.config.max_position_rate
        if self._filled_at is not None:
            self._tokens = min(rate, self._tokens + (now - self._filled_at) * rate)
        self._filled_at = now
        if self._tokens < 1.0:
            return False
        self._tokens -= 1.0
        return True

    # -- the link's state -----------------------------------------------------------
    def _heard_recently(self, at: float | None, now: float) -> bool:
        return at is not None and now - at <= self.config.link_timeout

    def tick(self, now: float) -> None:
        """The clock: a heartbeat or a position silent for ``link_timeout`` loses the link."""
        self._update(now)

    def _update(self, now: float) -> None:
        up = self._heard_recently(self.heartbeat_at, now) and self._heard_recently(
            self.position_at, now
        )
        if up == self.up:
            return
        self.up = up
        if up:
            if self.lost_since is not None:
                self.say(f"link back after {now - self.lost_since:.1f} s")
            self.lost_since = None
            return
        self.lost_since = now
        self.counts["link_lost"] += 1
        if not self._heard_recently(self.heartbeat_at, now):
            self.address = None  # a restarted autopilot may speak from another port
        self.say(self.silence(now))

    def silence(self, now: float) -> str:
        """Why the link is lost now: what has been silent for how long."""
        parts = []
        for what, at in (("heartbeat", self.heartbeat_at), ("position", self.position_at)):
            if not self._heard_recently(at, now):
                parts.append(f"no {what}" + ("" if at is None else f" for {now - at:.1f} s"))
        return "link_lost: " + ", ".join(parts) + f" (link_timeout {self.config.link_timeout:g} s)"

    def state(self) -> str:
        """``up``, ``lost`` (it was up) or ``waiting`` (never up yet)."""
        if self.up:
            return "up"
        return "lost" if self.counts["link_lost"] else "waiting"

    def status(self, now: float) -> tuple[Level, str, dict[str, object]]:
        """The link's level, message and values for ``/diagnostics``."""
        self._update(now)
        state = self.state()
        values: dict[str, object] = {"link": state, "link_lost": self.counts["link_lost"]}
        ap = self.autopilot
        values["autopilot"] = "" if ap is None else ap.flavor
        values["armed"] = ap is not None and ap.armed
        values["custom_mode"] = "" if ap is None else ap.custom_mode
        for what, at in (
            ("heartbeat_age_s", self.heartbeat_at),
            ("position_age_s", self.position_at),
        ):
            values[what] = "" if at is None else f"{now - at:.2f}"
        values.update({f"input:{k}": n for k, n in sorted(self.refused.items())})
        values.update({k: n for k, n in sorted(self.counts.items()) if k != "link_lost"})
        refusing = self.last_refusal if now - self._refused_at < REFUSAL_SAID else ""
        if state == "lost":
            message = self.silence(now)
            level = Level.ERROR
        elif state == "waiting":
            message = "waiting for the autopilot's heartbeat and position"
            level = Level.WARN
        else:
            message, level = "", Level.OK
        if refusing:
            message = "; ".join(m for m in (message, f"refused: {refusing}") if m)
            level = max(level, Level.WARN)
        return level, message, values


#: ``SET_POSITION_TARGET_LOCAL_NED``'s type mask: position and yaw only.
POSITION_AND_YAW = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)


def goal_problem(goal: Pose, config: LinkConfig) -> str:
    """Why a goal of the map frame cannot be sent ('' when it can)."""
    if not _finite(goal.x, goal.y, goal.z, goal.yaw):
        return f"goal ({goal.x}, {goal.y}, {goal.z}) not finite"
    ox, oy, oz = config.origin
    far = max(abs(goal.x - ox), abs(goal.y - oy), abs(goal.z - oz))
    if far > config.max_coordinate:
        return f"goal ({goal.x:g}, {goal.y:g}, {goal.z:g}) beyond {config.max_coordinate:g} m"
    return ""


def position_target(goal: Pose, config: LinkConfig, time_boot_ms: int) -> Any:
    """The ``SET_POSITION_TARGET_LOCAL_NED`` of a goal of the map frame (ENU): NED, yaw too."""
    ox, oy, oz = config.origin
    north, east, down = enu_to_ned(goal.x - ox, goal.y - oy, goal.z - oz)
    return mavlink.MAVLink_set_position_target_local_ned_message(
        time_boot_ms & 0xFFFFFFFF,
        config.target_system,
        config.target_component,
        mavlink.MAV_FRAME_LOCAL_NED,
        POSITION_AND_YAW,
        north,
        east,
        down,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        yaw_enu_to_ned(goal.yaw),
        0.0,
    )


def command_long(
    command: int, params: tuple[float, ...], confirmation: int, config: LinkConfig
) -> Any:
    """A ``COMMAND_LONG`` to the autopilot."""
    return mavlink.MAVLink_command_long_message(
        config.target_system, config.target_component, command, confirmation, *params
    )


def heartbeat() -> Any:
    """The bridge's own ``HEARTBEAT``: an onboard controller, no autopilot, active."""
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink.MAV_AUTOPILOT_INVALID,
        0,
        0,
        mavlink.MAV_STATE_ACTIVE,
        3,
    )
