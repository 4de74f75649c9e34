"""What a user hands the suite, loaded: the one place the CLI and every node load files.

A game (``surveillance-game/1``), a grid world (``surveillance-world/1``) or a
map_server map with an overlay (:mod:`surveillance_synth.formats.nav2_map`, imported only
for a map), an initial partition (a JSON file or a partition the world names), a
strategy, a counterexample. Each loader reads through
:mod:`surveillance_synth.formats.files` (bounded, strict) and raises an
:class:`~surveillance_synth.formats.errors.InputError` with one line naming the file and
field.
"""

from __future__ import annotations

import dataclasses
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.formats.errors import GameError, InputError
from surveillance_synth.formats.world_file import World, WorldError, is_world_file, load_world
from surveillance_synth.model.game import SurveillanceGame, load_game, load_json_file
from surveillance_synth.solve.strategy import load_strategy

if TYPE_CHECKING:
    from surveillance_synth.refinement.budget import Budget
    from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample

__all__ = [
    "MapOptions",
    "load_any",
    "load_counterexample",
    "load_partition",
    "load_strategy",
    "load_world",
]


@dataclass(frozen=True)
class MapOptions:
    """How a map_server map becomes a world (``--overlay``, ``--cell``, ...).

    ``overlay`` None: the file given is a game or a world, not a map.
    """

    overlay: Path | None = None
    cell: float = 1.0
    block_fraction: float = 0.0
    unknown_free: bool = False


def load_world_or_map(path: Path | str, options: MapOptions | None = None) -> World:
    """A world file, or a map_server map YAML made a world with ``options.overlay``."""
    if options is not None and options.overlay is not None:
        from surveillance_synth.formats.nav2_map import import_map  # noqa: PLC0415 (a map)

        world, _ = import_map(
            path,
            options.overlay,
            options.cell,
            block_fraction=options.block_fraction,
            unknown_free=options.unknown_free,
        )
        return world
    try:
        return load_world(path)
    except WorldError:
        if _looks_like_map(Path(path)):
            raise WorldError(
                f"{path}: a map_server map, not a world: give its overlay (--overlay, or the "
                "node parameter 'overlay'), or make a world with import-map"
            ) from None
        raise


def only_drones(world: World, names: list[str], path: Path | str) -> World:
    """A team world with only the drones ``names`` (in the team's order)."""
    team = world.team
    if team is None:
        raise InputError(f"--drones: {path} is not a team world (it has no team field)")
    known = team.names()
    for name in names:
        if name not in known:
            raise InputError(f"--drones: {name!r} is not a drone of {path} ({', '.join(known)})")
    drones = tuple(d for d in team.drones if d.name in names)
    return dataclasses.replace(world, team=dataclasses.replace(team, drones=drones))


def _looks_like_map(path: Path) -> bool:
    try:
        if not stat.S_ISREG(path.stat().st_mode):
            return False  # a FIFO or a device is never opened here
        with path.open("rb") as stream:
            head = stream.read(4096).decode("utf-8", errors="replace")
    except OSError:
        return False
    return any(line.startswith("image:") for line in head.splitlines())


def load_any(
    path: Path, options: MapOptions | None = None, budget: Budget | None = None
) -> tuple[SurveillanceGame, World | None]:
    """A game file, a world file or a map with its overlay; and the world, if one.

    The world gives its partitions and spec. ``budget`` (a run's time and memory limits,
    its clock started before the load) is checked between the phases of the load and
    as a team's product grows: a limit raises
    :class:`~surveillance_synth.refinement.budget.BudgetSpent` naming the phase.
    """
    if budget is not None:
        budget.status.path = "load"
        budget.enter("reading")
    if (options is not None and options.overlay is not None) or is_world_file(path):
        world = load_world_or_map(path, options)
        check = None
        if budget is not None:
            budget.enter("the team product" if world.team is not None else "the game")
            check = budget.check
        try:
            return world.to_game(check), world
        except GameError as exc:  # a team world's game: its drones, labels, size
            raise InputError(f"{path}: {exc}") from None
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


def load_counterexample(path: Path | str, game: SurveillanceGame) -> ConcreteCounterexample:
    """A counterexample file (``solve --json`` output) of ``game``, checked to play in it.

    :func:`surveillance_synth.refinement.concrete_counterexample.load_counterexample`,
    imported when a counterexample is loaded (a solve never does).
    """
    from surveillance_synth.refinement import concrete_counterexample  # noqa: PLC0415

    return concrete_counterexample.load_counterexample(path, game)
