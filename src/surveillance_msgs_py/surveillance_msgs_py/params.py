"""Parameter descriptors every node of the suite declares its parameters with.

Each parameter has a type, a description and, for numbers, a range; all are read-only
(a node reads them once, at start).
"""

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from surveillance_msgs_py.grid import FRAME

#: The largest value of an int32 parameter range.
MAX_INT = 2**31 - 1


def int_param(description: str, low: int, high: int = MAX_INT) -> ParameterDescriptor:
    """A read-only integer parameter in ``[low, high]``."""
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_INTEGER,
        description=description,
        read_only=True,
        integer_range=[IntegerRange(from_value=low, to_value=high, step=1)],
    )


def float_param(description: str, low: float, high: float) -> ParameterDescriptor:
    """A read-only floating-point parameter in ``[low, high]``."""
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_DOUBLE,
        description=description,
        read_only=True,
        floating_point_range=[FloatingPointRange(from_value=low, to_value=high, step=0.0)],
    )


def str_param(description: str) -> ParameterDescriptor:
    """A read-only string parameter."""
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, description=description, read_only=True
    )


def str_array_param(description: str) -> ParameterDescriptor:
    """A read-only list-of-strings parameter."""
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING_ARRAY, description=description, read_only=True
    )


def int_array_param(description: str) -> ParameterDescriptor:
    """A read-only list-of-integers parameter."""
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_INTEGER_ARRAY, description=description, read_only=True
    )


def frame_param(node: Node) -> str:
    """Declare and read ``frame_id``: the frame of every message the node sends and expects.

    The default is ``map``; each drone has its own when several share a TF tree.
    """
    node.declare_parameter(
        "frame_id",
        FRAME,
        str_param("Frame of every pose, detection and grid (default 'map')."),
    )
    frame = str(node.get_parameter("frame_id").value)
    if not frame or frame.startswith("/") or any(c.isspace() for c in frame):
        raise ParameterException(f"{frame!r} is not a frame name", "frame_id")
    return frame
