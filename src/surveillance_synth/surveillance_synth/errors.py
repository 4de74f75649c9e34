"""Errors for user mistakes: each carries one line that names the problem."""


class InputError(ValueError):
    """Bad input (a file, a spec, a partition): the message is one line for the user."""


class GameError(InputError):
    """A ``surveillance-game/1`` file violates CONTRACT §1."""


class SpecError(InputError):
    """A specification violates the syntax of CONTRACT §2."""


class PartitionError(InputError):
    """An abstraction partition is not a partition of the target's locations."""


class StrategyError(InputError):
    """A ``surveillance-strategy/1`` file is malformed (CONTRACT §4)."""
