"""The offboard sequences of PX4 and ArduPilot in process, in every order the link may give.

:class:`~surveillance_synth.runtime.offboard.OffboardSequence` is fed the link's state,
heartbeats, setpoints and answers at made-up times; what it asks is checked command by
command. No socket, no rclpy.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from surveillance_synth.runtime.mavlink_link import Autopilot
from surveillance_synth.runtime.offboard import (
    COPTER_GUIDED,
    PLANE_ROVER_GUIDED,
    PX4_OFFBOARD,
    Command,
    OffboardSequence,
    guided_mode,
)

ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
SET_MODE, ARM, TAKEOFF = (
    mavlink.MAV_CMD_DO_SET_MODE,
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
    mavlink.MAV_CMD_NAV_TAKEOFF,
)
ACCEPTED, DENIED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED


def px4(main_mode: int = 3, armed: bool = False) -> Autopilot:
    return Autopilot(mavlink.MAV_AUTOPILOT_PX4, 2, ARMED if armed else 0, main_mode << 16, 3)


def ardupilot(mode: int = 5, armed: bool = False, vehicle: int = 2) -> Autopilot:
    ap = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    return Autopilot(ap, vehicle, ARMED if armed else 0, mode, 3)


class Said(list[str]):
    def __call__(self, line: str) -> None:
        self.append(line)


def stream(seq: OffboardSequence, start: float, end: float, rate: float = 10.0) -> list[Command]:
    """Setpoints from ``start`` to ``end`` at ``rate``, ticking after each; what was asked."""
    asked: list[Command] = []
    for i in range(round((end - start) * rate) + 1):
        t = start + i / rate
        seq.setpoint(t, 2.0)
        asked += seq.tick(t)
    return asked


def ready(mode: bool = True, arm: bool = True, ap: Autopilot | None = None) -> OffboardSequence:
    seq = OffboardSequence(mode, arm, Said(), stream_before=1.0, ack_timeout=1.0, attempts=3)
    seq.heartbeat(ap or px4(), 0.0)
    seq.link(True, 0.0)
    return seq


def test_not_asked_it_never_asks_anything() -> None:
    seq = ready(mode=False, arm=False)
    assert seq.state == "off"
    assert stream(seq, 0.0, 30.0) == []
    seq.heartbeat(px4(PX4_OFFBOARD), 31.0)
    assert seq.tick(31.0) == [] and seq.values()["offboard"] == "off"


def test_px4_setpoints_first_then_offboard_then_arming() -> None:
    seq = ready()
    asked = stream(seq, 0.0, 0.9)
    assert asked == []  # less than a second of stream: nothing yet
    asked = stream(seq, 1.0, 1.0)
    assert [(c.command, c.params[:2]) for c in asked] == [
        (SET_MODE, (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_OFFBOARD))
    ]
    assert stream(seq, 1.1, 1.5) == []  # waiting for the answer; arming is not asked yet
    seq.ack(SET_MODE, ACCEPTED, 1.5)
    asked = stream(seq, 1.6, 1.6)
    assert [(c.command, c.params[0]) for c in asked] == [(ARM, 1.0)]
    seq.ack(ARM, ACCEPTED, 1.7)
    assert seq.state == "done" and [n for n, _ in seq.done] == ["offboard", "arm"]
    assert stream(seq, 1.8, 20.0) == []  # done: never asked again


def test_a_heartbeat_before_the_link_and_a_stream_before_the_heartbeat() -> None:
    seq = OffboardSequence(True, True, Said(), stream_before=1.0)
    assert stream(seq, 0.0, 3.0) == []  # no link, no autopilot known
    seq.link(True, 3.1)
    assert stream(seq, 3.1, 5.0) == []  # still no heartbeat: which autopilot?
    seq.heartbeat(px4(), 5.05)
    # the link went up at 3.1: the stream since counts
    assert [c.command for c in stream(seq, 5.1, 5.1)] == [SET_MODE]


def test_a_stream_with_a_gap_starts_counting_again() -> None:
    seq = ready()
    assert stream(seq, 0.0, 0.8) == []
    assert stream(seq, 1.5, 2.4) == []  # 0.7 s gap: a new stream, 0.9 s old
    assert [c.command for c in stream(seq, 2.5, 2.5)] == [SET_MODE]


def test_a_mode_switch_refused_by_the_autopilot_ends_the_sequence_unarmed() -> None:
    seq = ready()
    assert [c.command for c in stream(seq, 0.0, 1.0)] == [SET_MODE]
    seq.ack(SET_MODE, DENIED, 1.2)
    assert seq.state == "refused" and "offboard refused" in seq.why
    assert stream(seq, 1.3, 30.0) == []  # never arms after a refused mode
    assert seq.values()["offboard"] == "refused" and "offboard:refused" in seq.values()


def test_temporarily_rejected_is_asked_again_after_a_while() -> None:
    seq = ready()
    assert len(stream(seq, 0.0, 1.0)) == 1
    seq.ack(SET_MODE, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, 1.05)
    assert stream(seq, 1.1, 2.0) == []
    again = stream(seq, 2.1, 2.1)
    assert [c.command for c in again] == [SET_MODE] and again[0].confirmation == 0
    assert seq.counts["temporarily_rejected"] == 1


def test_no_answer_is_sent_again_confirmed_then_given_up() -> None:
    seq = ready()
    first = stream(seq, 0.0, 1.0)
    later = stream(seq, 1.1, 4.5)
    assert [c.confirmation for c in first + later] == [0, 1, 2]
    assert seq.state == "refused" and "no answer after 3 tries" in seq.why


def test_an_answer_to_another_command_is_not_taken() -> None:
    seq = ready()
    stream(seq, 0.0, 1.0)
    seq.ack(ARM, ACCEPTED, 1.1)
    assert seq.state == "asking" and seq.counts["unexpected_ack"] == 1


def test_a_link_lost_midway_asks_again_after_a_new_stream() -> None:
    seq = ready()
    assert len(stream(seq, 0.0, 1.0)) == 1
    seq.link(False, 1.2)
    assert seq.state == "waiting"
    assert stream(seq, 1.3, 4.0) == []  # setpoints into a dead link
    seq.ack(SET_MODE, ACCEPTED, 4.0)  # an answer that comes too late is not taken
    assert seq.counts["unexpected_ack"] == 1
    seq.link(True, 4.1)
    assert stream(seq, 4.1, 5.0) == []
    assert [c.command for c in stream(seq, 5.1, 5.1)] == [SET_MODE]


def test_a_step_the_heartbeat_shows_done_is_not_asked() -> None:
    seq = ready(ap=px4(PX4_OFFBOARD))
    assert [c.command for c in stream(seq, 0.0, 1.0)] == [ARM]
    seq.heartbeat(px4(PX4_OFFBOARD, armed=True), 1.1)
    seq.ack(ARM, ACCEPTED, 1.1)
    assert seq.state == "done"


def test_arm_alone_and_mode_alone() -> None:
    seq = ready(mode=False, arm=True)
    assert [c.command for c in stream(seq, 0.0, 1.0)] == [ARM]
    seq = ready(mode=True, arm=False)
    assert [c.command for c in stream(seq, 0.0, 1.0)] == [SET_MODE]
    seq.ack(SET_MODE, ACCEPTED, 1.1)
    assert seq.state == "done"


def test_ardupilot_guided_then_arming_then_takeoff_to_the_setpoints_altitude() -> None:
    seq = ready(ap=ardupilot())
    asked = stream(seq, 0.0, 1.0)
    assert [(c.command, c.params[1]) for c in asked] == [(SET_MODE, COPTER_GUIDED)]
    seq.ack(SET_MODE, ACCEPTED, 1.1)
    assert [c.command for c in stream(seq, 1.1, 1.1)] == [ARM]
    seq.ack(ARM, ACCEPTED, 1.2)
    takeoff = stream(seq, 1.2, 1.2)
    assert [(c.command, c.params[6]) for c in takeoff] == [(TAKEOFF, 2.0)]
    seq.ack(TAKEOFF, ACCEPTED, 1.3)
    assert seq.state == "done" and [n for n, _ in seq.done] == ["guided", "arm", "takeoff"]
    assert guided_mode(mavlink.MAV_TYPE_FIXED_WING) == PLANE_ROVER_GUIDED


def test_a_vehicle_that_leaves_offboard_is_said_and_not_taken_back() -> None:
    said = Said()
    seq = OffboardSequence(True, False, said, stream_before=1.0)
    seq.heartbeat(px4(), 0.0)
    seq.link(True, 0.0)
    stream(seq, 0.0, 1.0)
    seq.ack(SET_MODE, ACCEPTED, 1.1)
    seq.heartbeat(px4(PX4_OFFBOARD), 1.2)
    seq.heartbeat(px4(4), 5.0)  # the pilot took it back (or a failsafe)
    assert seq.counts["left_offboard"] == 1 and "not taken back" in said[-1]
    assert stream(seq, 5.0, 20.0) == []


def test_an_autopilot_of_no_known_flavor_is_not_commanded() -> None:
    seq = ready(ap=Autopilot(mavlink.MAV_AUTOPILOT_GENERIC, 2, 0, 0, 3))
    assert stream(seq, 0.0, 5.0) == []
    assert seq.state == "refused" and "no offboard sequence known" in seq.why
