"""Status converters round-trip through CDR serialisation, without a running graph."""

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.serialization import deserialize_message, serialize_message

from surveillance_msgs_py.status import WARN, from_status, status_level, to_status


def test_status_round_trips_through_cdr() -> None:
    values = {"step": 7, "belief": 3, "spec_held": True, "note": "seen:19"}
    msg = to_status("executor_node", values, level=WARN, message="resynchronised")
    back = deserialize_message(serialize_message(msg), DiagnosticStatus)
    assert back.name == "executor_node"
    assert back.message == "resynchronised"
    assert status_level(back) == WARN
    assert from_status(back) == {k: str(v) for k, v in values.items()}
    assert list(from_status(back)) == list(values)
