"""The offboard sequences of PX4 and ArduPilot as a state machine (ROS-free, no sockets).

An autopilot follows a companion's position targets only in its offboard mode (PX4
``OFFBOARD``, ArduPilot ``GUIDED``) and armed. Neither is done unless asked
(:class:`OffboardSequence` with ``mode`` and ``arm`` False does nothing, ever). Asked,
it waits until the link is up and the setpoint stream has run for ``stream_before``
seconds without a gap (PX4 refuses OFFBOARD without a stream above 2 Hz, and leaves it
when the stream stops), then, one command at a time, each only once the last was
accepted:

- PX4: ``MAV_CMD_DO_SET_MODE`` with the custom main mode OFFBOARD (6), then
  ``MAV_CMD_COMPONENT_ARM_DISARM``;
- ArduPilot: ``MAV_CMD_DO_SET_MODE`` with GUIDED (4 for a copter, 15 for a plane or a
  rover), then arming, then ``MAV_CMD_NAV_TAKEOFF`` to the setpoint's altitude (a copter
  in GUIDED does not leave the ground for a position target).

A step the heartbeat already shows done (the mode, armed) is not asked. Each command
waits ``ack_timeout`` s for its ``COMMAND_ACK``: none, it is sent again (confirmation
+1) up to ``attempts`` times; ``TEMPORARILY_REJECTED`` is asked again after
``ack_timeout`` (as often as it comes: PX4 says it while its checks settle); any other
refusal (``DENIED``, ``FAILED``, ``UNSUPPORTED``, ...) ends the sequence (``refused``,
said why). A link lost midway abandons the command and starts again from the stream
once it is back. Once done, the sequence is never run again: a
vehicle that leaves the mode or disarms (the pilot, a failsafe) is said
(``left_offboard``) and not taken back.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from surveillance_synth.runtime.mavlink_link import Autopilot

#: PX4's custom main mode OFFBOARD (``px4_custom_mode.h``).
PX4_OFFBOARD = 6
#: ArduCopter's GUIDED mode number; ArduPlane's and ArduRover's.
COPTER_GUIDED = 4
PLANE_ROVER_GUIDED = 15
#: Vehicle types whose ArduPilot GUIDED is 15.
GUIDED_15 = frozenset(
    {
        mavlink.MAV_TYPE_FIXED_WING,
        mavlink.MAV_TYPE_GROUND_ROVER,
        mavlink.MAV_TYPE_SURFACE_BOAT,
    }
)
#: Seconds between two setpoints that break the stream.
STREAM_GAP = 0.5


def px4_main_mode(custom_mode: int) -> int:
    """The main mode of a PX4 heartbeat's ``custom_mode`` (bits 16-23)."""
    return (custom_mode >> 16) & 0xFF


def guided_mode(vehicle_type: int) -> int:
    """ArduPilot's GUIDED mode number for a vehicle of ``vehicle_type``."""
    return PLANE_ROVER_GUIDED if vehicle_type in GUIDED_15 else COPTER_GUIDED


@dataclass(frozen=True)
class Command:
    """A ``COMMAND_LONG`` to send: its id, seven parameters, confirmation, and a name."""

    name: str
    command: int
    params: tuple[float, float, float, float, float, float, float]
    confirmation: int = 0


@dataclass(frozen=True)
class Step:
    """One step of a sequence: its command, and whether a heartbeat shows it done."""

    name: str
    command: int
    params: tuple[float, float, float, float, float, float, float]
    done: Callable[[Autopilot], bool]


def _params(*values: float) -> tuple[float, float, float, float, float, float, float]:
    padded = (*values, *([0.0] * (7 - len(values))))
    return (padded[0], padded[1], padded[2], padded[3], padded[4], padded[5], padded[6])


def plan(ap: Autopilot, mode: bool, arm: bool, altitude: float) -> list[Step] | None:
    """The steps for autopilot ``ap`` (None: no sequence known for it)."""
    custom = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    arm_step = Step(
        "arm",
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
        _params(1.0),
        lambda a: a.armed,
    )
    if ap.flavor == "px4":
        mode_step = Step(
            "offboard",
            mavlink.MAV_CMD_DO_SET_MODE,
            _params(custom, float(PX4_OFFBOARD), 0.0),
            lambda a: px4_main_mode(a.custom_mode) == PX4_OFFBOARD,
        )
        return [s for s, wanted in ((mode_step, mode), (arm_step, arm)) if wanted]
    if ap.flavor == "ardupilot":
        guided = guided_mode(ap.vehicle_type)
        mode_step = Step(
            "guided",
            mavlink.MAV_CMD_DO_SET_MODE,
            _params(custom, float(guided)),
            lambda a: a.custom_mode == guided,
        )
        takeoff = Step(
            "takeoff",
            mavlink.MAV_CMD_NAV_TAKEOFF,
            _params(0, 0, 0, 0, 0, 0, altitude),
            lambda a: False,
        )
        chosen = ((mode_step, mode), (arm_step, arm), (takeoff, mode and arm))
        return [s for s, wanted in chosen if wanted]
    return None


class OffboardSequence:
    """The sequence as a state machine (module docstring); ``say`` takes its lines.

    States: ``off`` (not asked), ``waiting`` (for the link or the stream), ``asking``
    (a command sent, its answer awaited), ``done``, ``refused``.
    """

    def __init__(
        self,
        mode: bool,
        arm: bool,
        say: Callable[[str], None],
        *,
        stream_before: float = 1.0,
        ack_timeout: float = 1.0,
        attempts: int = 3,
    ) -> None:
        self.mode, self.arm, self.say = mode, arm, say
        self.stream_before, self.ack_timeout, self.attempts = stream_before, ack_timeout, attempts
        self.state = "waiting" if mode or arm else "off"
        self.counts: Counter[str] = Counter()
        self.why = ""
        self.steps: list[Step] | None = None
        #: every step of the plan (``steps`` loses each once done)
        self.planned: list[Step] = []
        self.autopilot: Autopilot | None = None
        self.link_up = False
        self.stream_since: float | None = None
        self.last_setpoint: float | None = None
        self.altitude = 0.0
        self.sent: Command | None = None
        self.sent_at = 0.0
        self.tries = 0
        self.retry_at: float | None = None
        #: names of the steps done, in order (with the time of each)
        self.done: list[tuple[str, float]] = []

    # -- what the bridge sees ---------------------------------------------------------
    def heartbeat(self, ap: Autopilot, now: float) -> None:
        """The autopilot's heartbeat: its flavor and mode; a vehicle that left is said."""
        before, self.autopilot = self.autopilot, ap
        if self.state == "done" and before is not None:
            left = [s.name for s in self.planned if s.name != "takeoff" and not s.done(ap)]
            held = [s.name for s in self.planned if s.name != "takeoff" and s.done(before)]
            if left and set(left) & set(held):
                self.counts["left_offboard"] += 1
                self.say(
                    f"the vehicle left {', '.join(left)} (its pilot or a failsafe): not taken back"
                )

    def link(self, up: bool, now: float) -> None:
        """The link went up or down; a lost link abandons the command under way."""
        if up == self.link_up:
            return
        self.link_up = up
        self.stream_since = self.last_setpoint = None  # the stream counts from now on
        if not up and self.state == "asking":
            assert self.sent is not None
            self.say(f"link lost while asking {self.sent.name}: it is asked again once back")
            self.state, self.sent, self.retry_at = "waiting", None, None

    def setpoint(self, now: float, altitude: float) -> None:
        """A setpoint went out at ``now`` (``altitude``: its height above the origin)."""
        if self.last_setpoint is None or now - self.last_setpoint > STREAM_GAP:
            self.stream_since = now
        self.last_setpoint, self.altitude = now, altitude

    def ack(self, command: int, result: int, now: float) -> None:
        """A ``COMMAND_ACK``: the answer to the command under way, or ignored."""
        sent = self.sent
        if self.state != "asking" or sent is None or command != sent.command:
            self.counts["unexpected_ack"] += 1
            return
        if result == mavlink.MAV_RESULT_ACCEPTED:
            self.done.append((sent.name, now))
            self.say(f"{sent.name}: accepted")
            self.state, self.sent = "waiting", None
            assert self.steps is not None
            self.steps.pop(0)
            if not self.steps:
                self.state = "done"
                self.say("offboard sequence done")
        elif result == mavlink.MAV_RESULT_IN_PROGRESS:
            self.sent_at = now  # it is working on it: wait on
        elif result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED:  # ask again a little later
            self.counts["temporarily_rejected"] += 1
            self.state, self.sent, self.retry_at = "waiting", None, now + self.ack_timeout
        else:  # denied, failed, unsupported, cancelled: final
            self._refuse(f"{sent.name} refused by the autopilot (MAV_RESULT {result})")

    def _refuse(self, why: str) -> None:
        self.state, self.sent, self.why = "refused", None, why
        self.counts["refused"] += 1
        self.say(why + ": the sequence stops; nothing more is asked")

    # -- what to send -------------------------------------------------------------
    def streaming(self, now: float) -> bool:
        """Whether setpoints have streamed, without a gap, for ``stream_before`` s."""
        return (
            self.stream_since is not None
            and self.last_setpoint is not None
            and now - self.last_setpoint <= STREAM_GAP
            and now - self.stream_since >= self.stream_before
        )

    def tick(self, now: float) -> list[Command]:
        """The commands to send now (at most one)."""
        if self.state == "asking":
            return self._resend(now)
        if self.state != "waiting" or not self.link_up or self.autopilot is None:
            return []
        if self.retry_at is not None and now < self.retry_at:
            return []
        if not self.streaming(now):
            return []
        if self.steps is None:
            self.steps = plan(self.autopilot, self.mode, self.arm, self.altitude)
            if self.steps is None:
                self._refuse(f"no offboard sequence known for autopilot {self.autopilot.autopilot}")
                return []
            self.planned = list(self.steps)
        while self.steps and self.steps[0].done(self.autopilot):
            self.done.append((self.steps.pop(0).name, now))
        if not self.steps:
            self.state = "done"
            return []
        step = self.steps[0]
        params = step.params
        if step.name == "takeoff":
            params = _params(0, 0, 0, 0, 0, 0, self.altitude)
        self.sent = Command(step.name, step.command, params)
        self.state, self.sent_at, self.tries, self.retry_at = "asking", now, 1, None
        self.counts[f"sent_{step.name}"] += 1
        return [self.sent]

    def _resend(self, now: float) -> list[Command]:
        sent = self.sent
        assert sent is not None
        if now - self.sent_at < self.ack_timeout:
            return []
        if self.tries >= self.attempts:
            self._refuse(f"{sent.name}: no answer after {self.tries} tries")
            return []
        self.tries += 1
        self.sent = Command(sent.name, sent.command, sent.params, sent.confirmation + 1)
        self.sent_at = now
        self.counts[f"sent_{sent.name}"] += 1
        return [self.sent]

    def values(self) -> dict[str, object]:
        """The sequence's state for ``/diagnostics``."""
        values: dict[str, object] = {
            "offboard": self.state,
            "offboard_done": " ".join(name for name, _ in self.done),
        }
        if self.why:
            values["offboard_refused"] = self.why
        values.update({f"offboard:{k}": n for k, n in sorted(self.counts.items())})
        return values
