"""Errors for user mistakes: each carries one line that names the problem."""

from surveillance_synth.errors import SurveillanceError


class InputError(SurveillanceError, ValueError):
    """Bad input (a file, a spec, a partition): the message is one line for the user."""


class GameError(InputError):
    """A ``surveillance-game/1`` file violates CONTRACT §1."""


class SpecError(InputError):
    """A specification violates the syntax of CONTRACT §2."""


class PartitionError(InputError):
    """An abstraction partition is not a partition of the target's locations."""


class StrategyError(InputError):
    """A ``surveillance-strategy/1`` file is malformed (CONTRACT §4)."""


def shown(value: object, most: int = 40) -> str:
    """``repr(value)`` cut to ``most`` characters, for a one-line message about hostile input."""
    try:
        text = repr(value)
    except ValueError:  # an integer too long to print
        text = f"<{type(value).__name__}>"
    return text if len(text) <= most else text[: most - 3] + "..."


def one_line(text: str) -> str:
    """``text`` as one printable line: line breaks and control characters escaped."""
    return "".join(
        ch if ch.isprintable() or ch == " " else ch.encode("unicode_escape").decode("ascii")
        for ch in text
    )


def exception_line(exc: BaseException) -> str:
    """A library's exception as one line: white space folded, the rest :func:`one_line`.

    An exception with no message is named by its type.
    """
    return one_line(" ".join(str(exc).split())) or type(exc).__name__
