"""Node parameters as data (ROS-free): a node's parameters are a table of :class:`Param`.

:func:`surveillance_msgs_py.params.declare_params` declares a table on a node, read-only,
with the type the default has and, for numbers, the range; the values come back as a
dict, each checked (:meth:`Param.check`). The table is plain data, so the ROS-free code
that uses the values (the world a node loads, :mod:`surveillance_synth.runtime.
world_params`) defines its own parameters, and a node's ``--help`` prints its table
(:func:`help_text`) without starting anything.
"""

from __future__ import annotations

import textwrap
from collections.abc import Iterable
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
    #: the values a string parameter may take (None: any)
    choices: tuple[str, ...] | None = None

    @property
    def type_name(self) -> str:
        """The parameter's ROS type, as ``--help`` prints it."""
        value = self.default
        if isinstance(value, bool):
            return "bool"
        if isinstance(value, int):
            return "int"
        if isinstance(value, float):
            return "double"
        if isinstance(value, str):
            return "string"
        return "int[]" if value and isinstance(value[0], int) else "string[]"

    def check(self, value: Value) -> Value:
        """``value`` if one of :attr:`choices` (any, without them); else :class:`ParamError`."""
        if self.choices is not None and value not in self.choices:
            raise ParamError(
                f"{self.name}: expected one of {', '.join(self.choices)}, got {value!r}"
            )
        return value

    def describe(self) -> str:
        """The type, default, range or choices of the parameter, in one line."""
        default = self.default
        if isinstance(default, list) and default in ([""], [0]):
            shown = "[]"
        else:
            shown = repr(default) if isinstance(default, str) else str(default)
        extra = ""
        if self.choices is not None:
            extra = f", one of {', '.join(self.choices)}"
        elif self.low is not None:
            high = MAX_INT if self.high is None else self.high
            if isinstance(default, int):
                extra = f", in [{int(self.low)}, {int(high)}]"
            else:
                extra = f", in [{self.low:g}, {high:g}]"
        return f"{self.type_name}, default {shown}{extra}"


#: ``frame_id``: every node's frame (declared and checked by ``params.frame_param``).
FRAME_ID = Param(
    "frame_id",
    "map",
    "Frame of every pose, detection and grid (each drone its own in one TF tree).",
)


class ParamError(ValueError):
    """A parameter value the node cannot take; the text names the parameter."""


def help_text(name: str, summary: str, table: Iterable[Param]) -> str:
    """A node's ``--help``: what it is, how to set parameters, and its table."""
    lines = [
        f"usage: {name} [--help] [--ros-args -p NAME:=VALUE ...]",
        "",
        summary.strip(),
        "",
        "parameters (read once, at start):",
    ]
    for param in table:
        lines.append(f"  {param.name} ({param.describe()})")
        indent = " " * 6
        lines += textwrap.wrap(
            param.description, 84, initial_indent=indent, subsequent_indent=indent
        )
    return "\n".join(lines) + "\n"
