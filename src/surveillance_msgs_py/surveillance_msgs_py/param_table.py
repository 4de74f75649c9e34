"""Node parameters as data (ROS-free): a node's parameters are a table of :class:`Param`.

:func:`surveillance_msgs_py.params.declare_params` declares a table on a node, read-only,
with the type the default has and, for numbers, the range; the values come back as a
dict. The table is plain data, so the ROS-free code that uses the values (the world a
node loads, :mod:`surveillance_synth.runtime.world_params`) defines its own parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The largest value of an int32 parameter range.
MAX_INT = 2**31 - 1

Value = bool | int | float | str | list[str] | list[int]


@dataclass(frozen=True)
class Param:
    """One read-only parameter: its name, default (which gives its type), help and range.

    ``low``/``high`` bound an integer or floating-point parameter (``high`` defaults to
    :data:`MAX_INT` for integers); a list default of ``[""]`` or ``[0]`` declares a string
    or integer array whose default is that one placeholder, as rclpy needs a typed value.
    """

    name: str
    default: Value
    description: str
    low: float | None = None
    high: float | None = None
