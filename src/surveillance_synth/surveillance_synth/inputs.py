"""What a user hands the suite, loaded: the one place the CLI and every node load files.

A game (``surveillance-game/1``) or a grid world (``surveillance-world/1``), an initial
partition (a JSON file or a partition the world names), a strategy, a counterexample.
Each loader reads through :mod:`.files` (bounded, strict) and raises an
:class:`~surveillance_synth.errors.InputError` with one line naming the file and field.
"""

from __future__ import annotations

from pathlib import Path

from surveillance_synth.abstraction import Partition
from surveillance_synth.concrete_counterexample import load_counterexample
from surveillance_synth.errors import InputError
from surveillance_synth.game import SurveillanceGame, load_game, load_json_file
from surveillance_synth.strategy import load_strategy
from surveillance_synth.world import World, is_world_file, load_world

__all__ = [
    "load_any",
    "load_counterexample",
    "load_partition",
    "load_strategy",
    "load_world",
]


def load_any(path: Path) -> tuple[SurveillanceGame, World | None]:
    """A game file or a world file (and the world, for its partitions and spec)."""
    if is_world_file(path):
        world = load_world(path)
        return world.to_game(), world
    return load_game(path), None


def load_partition(arg: str, game: SurveillanceGame, world: World | None) -> Partition:
    """The initial partition ``arg``: a partition named in the world, or a JSON file."""
    path = Path(arg)
    if world is not None and arg in world.partitions and not path.exists():
        return world.partitions[arg]
    if world is not None and not path.exists():
        known = ", ".join(sorted(world.partitions)) or "none"
        raise InputError(
            f"--partition: {arg!r} is neither a file nor a partition of the world ({known})"
        )
    data = load_json_file(path, "partition file")
    try:
        return Partition.from_lists(data, game.n_target)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
