"""Parameter descriptors every node of the suite declares its parameters with.

Each parameter has a type, a description and, for numbers, a range; all are read-only
(a node reads them once, at start). A node declares its table of
:class:`~surveillance_msgs_py.param_table.Param` with :func:`declare_params`.
"""

from collections.abc import Iterable
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from surveillance_msgs_py.grid import FRAME
from surveillance_msgs_py.param_table import FRAME_ID, MAX_INT, Param


def int_param(description: str, low: int, high: int = MAX_INT) -> ParameterDescriptor:
    """A read-only integer parameter in ``[low, high]``."""
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_INTEGER,
        description=description,
        read_only=True,
        integer_range=[IntegerRange(from_value=low, to_value=high, step=1)],
    )


def float_param(description: str, low: float, high: float) -> ParameterDescriptor:
    """A read-only floating-point parameter in ``[low, high]``.

    Typed dynamically, so an integer (``rate_hz:=5``) is taken as the number it is;
    :func:`declare_params` checks the type and range itself then (rclpy checks a range
    only for a value of the declared type).
    """
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_DOUBLE,
        description=description,
        read_only=True,
        dynamic_typing=True,
        floating_point_range=[FloatingPointRange(from_value=low, to_value=high, step=0.0)],
    )


def _number(name: str, value: Any, low: float, high: float) -> float:
    """A floating-point parameter's value as a float in ``[low, high]``, else a one-line error."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterException(f"expected a number, got {value!r}", name)
    number = float(value)
    if not low <= number <= high:
        raise ParameterException(f"{number:g} is outside [{low:g}, {high:g}]", name)
    return number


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
    node.declare_parameter(FRAME_ID.name, FRAME, str_param(FRAME_ID.description))
    frame = str(node.get_parameter("frame_id").value)
    if not frame or frame.startswith("/") or any(c.isspace() for c in frame):
        raise ParameterException(f"{frame!r} is not a frame name", "frame_id")
    return frame


def descriptor(param: Param) -> ParameterDescriptor:
    """The read-only descriptor of ``param``: its type from the default, its range."""
    value = param.default
    if isinstance(value, bool):
        return ParameterDescriptor(
            type=ParameterType.PARAMETER_BOOL, description=param.description, read_only=True
        )
    if isinstance(value, int):
        low = int(param.low if param.low is not None else -MAX_INT - 1)
        high = int(param.high if param.high is not None else MAX_INT)
        return int_param(param.description, low, high)
    if isinstance(value, float):
        assert param.low is not None and param.high is not None, param.name
        return float_param(param.description, param.low, param.high)
    if isinstance(value, str):
        return str_param(param.description)
    if value and isinstance(value[0], int):
        return int_array_param(param.description)
    return str_array_param(param.description)


def declare_params(node: Node, table: Iterable[Param]) -> dict[str, Any]:
    """Declare every parameter of ``table`` on ``node``; their values, by name."""
    values: dict[str, Any] = {}
    for param in table:
        node.declare_parameter(param.name, param.default, descriptor(param))
        value = node.get_parameter(param.name).value
        if isinstance(param.default, float):
            assert param.low is not None and param.high is not None, param.name
            value = _number(param.name, value, param.low, param.high)
        values[param.name] = param.check(value)
    return values
