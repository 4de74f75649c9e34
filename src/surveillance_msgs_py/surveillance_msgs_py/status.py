"""Status messages: ``diagnostic_msgs/DiagnosticStatus`` with string key-values.

A node's status is a flat mapping of names to values; the converters below keep the
order of the keys and turn every value into its ``str``. Reading back gives strings:
callers parse the values they know.
"""

from collections.abc import Mapping

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

#: Levels as ints (rclpy exposes ``DiagnosticStatus`` levels as one-byte ``bytes``).
OK = 0
WARN = 1
ERROR = 2


def to_status(
    name: str,
    values: Mapping[str, object],
    *,
    level: int = OK,
    message: str = "",
    hardware_id: str = "",
) -> DiagnosticStatus:
    """Build a ``DiagnosticStatus`` named ``name`` carrying ``values`` as key-values."""
    msg = DiagnosticStatus()
    msg.level = bytes([level])
    msg.name = name
    msg.message = message
    msg.hardware_id = hardware_id
    msg.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    return msg


def from_status(msg: DiagnosticStatus) -> dict[str, str]:
    """The key-values of a ``DiagnosticStatus`` as a dict, in message order."""
    return {kv.key: kv.value for kv in msg.values}


def status_level(msg: DiagnosticStatus) -> int:
    """The level of a ``DiagnosticStatus`` as an int (rclpy exposes it as ``bytes``)."""
    level = msg.level
    return level[0] if isinstance(level, bytes | bytearray) else int(level)
